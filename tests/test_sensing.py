"""Range-limited sensor (paper A.3): centre distance, surface distance, both representations."""
import numpy as np
import pytest

from quadgen import Obstacle
from quadgen.params import Params
from quadgen.sensing import RangeSensor, sensed_mask
from quadgen.types import obstacle_rows


def _obstacles():
    return [Obstacle(center=[2.0, 0, 0], radius=0.5),     # centre exactly at range: sensed
            Obstacle(center=[0, 2.3, 0], radius=0.5),     # centre 2.3, surface 1.8
            Obstacle(center=[0, 0, -3.0], radius=0.5),    # surface 2.5: never
            Obstacle(center=[0.5, 0.5, 0.5], radius=0.2)]


def test_center_mode_list_and_array_agree():
    s = RangeSensor(Params.paper())
    obs = _obstacles()
    seen = s(np.zeros(3), obs)
    assert [o is obs[i] for i, o in zip(s.indices, seen)] == [True, True]
    assert s.indices.tolist() == [0, 3]
    rows = obstacle_rows(obs)
    seen_rows = s(np.zeros(3), rows)
    np.testing.assert_array_equal(seen_rows, rows[[0, 3]])
    assert seen_rows.flags.c_contiguous and seen_rows.dtype == np.float64


def test_surface_mode():
    s = RangeSensor(range=2.0, mode="surface")
    s(np.zeros(3), _obstacles())
    assert s.indices.tolist() == [0, 1, 3]


def test_params_surface_mode():
    p = Params.paper().with_overrides({"sensing": {"mode": "surface", "range": 1.0}})
    s = RangeSensor(p)
    assert s.range == 1.0 and s.mode == "surface"


def test_empty_inputs():
    s = RangeSensor()
    assert s(np.zeros(3), []) == []
    out = s(np.zeros(3), np.zeros((0, 12)))
    assert out.shape == (0, 12)


def test_bad_inputs():
    with pytest.raises(ValueError):
        RangeSensor(range=-1.0)
    with pytest.raises(ValueError):
        RangeSensor(mode="radar")
    with pytest.raises(ValueError):
        sensed_mask(np.zeros(3), np.zeros((2, 11)), 2.0)
    with pytest.raises(TypeError):
        RangeSensor()(np.zeros(3), [np.zeros(12)])
