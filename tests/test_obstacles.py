"""Obstacle fields (DESIGN §5) and clearance between plant steps."""
import numpy as np
import pytest

from quadgen.obstacles import ObstacleField, segment_clearance, shooting_field, static_field
from quadgen.types import Obstacle, obstacle_rows


def test_static_field_matches_design():
    obs = static_field(3)
    assert len(obs) == 40
    c = np.array([o.center for o in obs])
    r = np.array([o.radius for o in obs])
    assert np.all(c >= [-2.5, 0.0, 0.0]) and np.all(c <= [2.5, 10.0, 5.0])
    assert np.all((r >= 0.25) & (r <= 1.0))
    start = np.array([0.0, 0.0, 1.5])
    assert np.all(np.linalg.norm(c - start, axis=1) > r + 0.3)
    assert all(isinstance(o, Obstacle) for o in obs)


def test_static_field_seeded():
    a, b, c = obstacle_rows(static_field(7)), obstacle_rows(static_field(7)), obstacle_rows(static_field(8))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_static_field_resamples_near_start():
    # a tiny box around the start: most draws are rejected, all kept ones are clear
    obs = static_field(0, n=20, box=((-1.5, 1.5), (-1.5, 1.5), (0.0, 3.0)), radius=(0.25, 0.5),
                       start=(0.0, 0.0, 1.5), margin=0.5)
    for o in obs:
        assert np.linalg.norm(o.center - [0.0, 0.0, 1.5]) > o.radius + 0.5


def test_static_field_options():
    obs = static_field(1, n=5, radius=(0.5, 0.5))
    assert len(obs) == 5 and all(o.radius == 0.5 for o in obs)
    with pytest.raises(ValueError):
        static_field(1, radius=(1.0, 0.5))


def test_field_from_obstacles_rows():
    obs = static_field(2)
    f = ObstacleField.from_obstacles(obs)
    assert np.allclose(f.rows(0.0), obstacle_rows(obs))
    assert np.allclose(f.rows(5.0), obstacle_rows(obs))  # static: no motion
    assert np.all(np.isfinite(f.clearance(0.0, [0.0, 0.0, 1.5])))


def test_shooting_field_waves_and_walls():
    f = shooting_field(0)
    assert len(f) == 12
    assert np.array_equal(f.t_launch, np.repeat(np.arange(0.0, 12.0, 2.0), 2))
    lo = np.array([-3.5, 1.5, 0.5]); hi = np.array([3.5, 8.5, 2.5])
    on_wall = np.isclose(f.centers[:, :2], lo[:2]) | np.isclose(f.centers[:, :2], hi[:2])
    assert np.all(on_wall.any(axis=1))
    assert np.all((f.radii >= 0.25) & (f.radii <= 0.5))
    # not yet launched obstacles do not exist
    assert f.active(1.0).sum() == 2 and len(f.rows(1.0)) == 2
    assert np.all(np.isinf(f.clearance(1.0, [0, 6, 1.5])[2:]))
    assert np.array_equal(shooting_field(0).centers, f.centers)
    assert not np.array_equal(shooting_field(1).centers, f.centers)


def test_shooting_field_aims_at_vehicle_at_launch():
    f = shooting_field(4, speed=1.5)
    x = np.array([0.0, 6.0, 1.5])
    launched = f.launch(0.0, x)
    assert list(launched) == [0, 1]
    for i in launched:
        v = f.velocities[i]
        assert np.isclose(np.linalg.norm(v), 1.5)
        d = x - f.centers[i]
        assert np.allclose(v / 1.5, d / np.linalg.norm(d))
    # flying straight: at the time it would reach x, the centre is at x
    i = 0
    T = np.linalg.norm(x - f.centers[i]) / 1.5
    assert np.allclose(f.positions(T)[i], x)
    assert len(f.launch(0.5, x)) == 0  # no double launch
    f.reset()
    assert f.aim.all()


def test_launch_cancelled_when_spawning_on_vehicle():
    f = shooting_field(0, n_waves=1, per_wave=1)
    f.launch(0.0, f.centers[0])
    assert f.skipped[0] and f.active(1.0).sum() == 0


def test_segment_clearance_exact_minimum():
    # vehicle crossing in front of a static sphere: min at the midpoint
    c = np.array([[1.0, 1.0, 0.0]])
    m = segment_clearance(np.zeros(3), np.array([2.0, 0, 0]), c, c, np.array([0.5]))
    assert np.isclose(m[0], 0.5)
    # both moving: compare with dense sampling
    rng = np.random.default_rng(0)
    for _ in range(50):
        x0, x1 = rng.normal(size=3), rng.normal(size=3)
        c0, c1 = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
        r = rng.uniform(0.1, 0.5, 4)
        tau = np.linspace(0, 1, 20001)[:, None, None]
        x = x0 + tau * (x1 - x0)
        cc = c0 + tau * (c1 - c0)
        dense = (np.linalg.norm(x - cc, axis=-1) - r).min(axis=0)
        exact = segment_clearance(x0, x1, c0, c1, r)
        assert np.all(exact <= dense + 1e-12)
        assert np.allclose(exact, dense, atol=1e-6)


def test_segment_clearance_batched():
    K, N = 5, 3
    rng = np.random.default_rng(1)
    x0, x1 = rng.normal(size=(K, 3)), rng.normal(size=(K, 3))
    c0, c1 = rng.normal(size=(K, N, 3)), rng.normal(size=(K, N, 3))
    r = np.full(N, 0.2)
    out = segment_clearance(x0, x1, c0, c1, r)
    assert out.shape == (K, N)
    for k in range(K):
        assert np.allclose(out[k], segment_clearance(x0[k], x1[k], c0[k], c1[k], r))


def test_vectorised_positions_and_active():
    f = shooting_field(2)
    f.launch(0.0, [0.0, 6.0, 1.5])
    f.launch(2.0, [0.5, 5.5, 1.5])
    ts = np.array([0.0, 1.0, 2.0, 3.5])
    P, A = f.positions_at(ts), f.active_at(ts)
    for k, t in enumerate(ts):
        assert np.allclose(P[k], f.positions(t))
        assert np.array_equal(A[k], f.active(t))
    g = ObstacleField.from_obstacles([Obstacle(center=[0, 0, 0], radius=0.5, velocity=[1.0, 0, 0])])
    assert np.allclose(g.positions_at([2.0])[0, 0], [2.0, 0, 0]) and g.active_at([0.0]).all()
