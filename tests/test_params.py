"""Params: defaults, validation messages, dict/TOML round trips, overrides, the σ rule and report."""
import math

import numpy as np
import pytest

from quadgen.params import Params, ParamsError, sigma_report, sigma_rows


def test_paper_vehicle():
    p = Params.paper()
    assert p.vehicle.m == 0.52
    np.testing.assert_allclose(np.diag(p.vehicle.J), [2.32e-3, 2.32e-3, 7.60e-3])
    assert p.vehicle.F_max == 50.0
    np.testing.assert_allclose(p.vehicle.M_max, 0.038)
    assert p.sensing.range == 2.0 and p.sensing.mode == "center"
    # paper Remark 5: eta2 >> eta1
    assert p.attitude.eta2 >= 5 * p.position.eta1


def test_dict_round_trip():
    p = Params.paper()
    d = p.to_dict()
    assert Params.from_dict(d) == p
    assert set(d) == {"vehicle", "sensing", "position", "attitude", "barrier", "solver"}
    # plain python values only (TOML-serialisable)
    for table in d.values():
        for v in table.values():
            assert isinstance(v, (int, float, str, bool, list))


def test_toml_round_trip(tmp_path):
    p = Params.paper().with_overrides({"position": {"k1": 3.0}, "vehicle": {"J": [[2e-3, 1e-4, 0], [1e-4, 2e-3, 0], [0, 0, 7e-3]]}})
    path = tmp_path / "p.toml"
    p.to_toml(path)
    q = Params.from_toml(path)
    assert q == p
    np.testing.assert_allclose(q.vehicle.J[0, 1], 1e-4)


def test_partial_dict_takes_defaults():
    p = Params.from_dict({"barrier": {"beta": 1.5}})
    assert p.barrier.beta == 1.5
    assert p.position == Params.paper().position


def test_with_overrides_is_new_and_validated():
    p = Params.paper()
    q = p.with_overrides({"attitude": {"clf": "eq15", "eps2": 1e-3}, "solver": {"max_obstacles": 20}})
    assert q is not p and q.attitude.clf == "eq15" and q.solver.max_obstacles == 20
    assert p.attitude.clf == "eq3"  # original untouched
    assert p.with_overrides(None) is p
    with pytest.raises(ParamsError, match=r"\[barrier\] beta"):
        p.with_overrides({"barrier": {"beta": 0.9}})


@pytest.mark.parametrize("overrides, pattern", [
    ({"position": {"eps1": 2.0}}, r"\[position\] eps1: .*eps1² < k1 m"),
    ({"barrier": {"beta": 1.0}}, r"\[barrier\] beta: must be > 1"),
    ({"barrier": {"kappa": 1.0}}, r"\[barrier\] kappa: .*σ bound \(8\)"),
    ({"vehicle": {"J": [1e-3, -1e-3, 1e-3]}}, r"\[vehicle\] J: must be positive definite"),
    ({"vehicle": {"J": [[1e-3, 1e-4, 0], [0, 1e-3, 0], [0, 0, 1e-3]]}}, r"\[vehicle\] J: must be symmetric"),
    ({"vehicle": {"m": -1.0}}, r"\[vehicle\] m: must be > 0"),
    ({"vehicle": {"F_max": 4.0}}, r"\[vehicle\] F_max: must exceed the hover thrust"),
    ({"vehicle": {"M_max": [0.01, 0.0, 0.01]}}, r"\[vehicle\] M_max"),
    ({"attitude": {"eta2": 1.0}}, r"\[attitude\] eta2: .*Remark 5"),
    ({"position": {"eta1": 10.0}, "attitude": {"eta2": 30.0}}, r"\[position\] eta1: .*2 eps1/m"),
    ({"attitude": {"clf": "eq99"}}, r"\[attitude\] clf: must be one of"),
    ({"attitude": {"clf": "eq15", "eps2": 0.1}}, r"\[attitude\] eps2: eq. \(15\)"),
    ({"attitude": {"eps2": 0.5}}, r"\[attitude\] eps2: the eq. \(3\) CLF"),
    ({"solver": {"max_obstacles": 2.5}}, r"\[solver\] max_obstacles: must be an integer"),
    ({"solver": {"polish": "yes"}}, r"\[solver\] polish: must be true or false"),
    ({"sensing": {"mode": "lidar"}}, r"\[sensing\] mode"),
    ({"sensing": {"range": float("nan")}}, r"\[sensing\] range: must be finite"),
    ({"position": {"max_tilt_deg": 95.0}}, r"\[position\] max_tilt_deg"),
    ({"position": {"cbf": "cbf2"}}, r"\[position\] cbf: must be one of"),
    ({"position": {"cbf_beta": 1.0}}, r"\[position\] cbf_beta: must be > 1"),
    ({"position": {"cbf_alpha1": 0.0}}, r"\[position\] cbf_alpha1: must be > 0"),
    ({"position": {"cbf_alpha2": -1.0}}, r"\[position\] cbf_alpha2: must be > 0"),
    ({"position": {"v_max": -1.0}}, r"\[position\] v_max: must be >= 0"),
    ({"position": {"v_alpha": 0.0}}, r"\[position\] v_alpha: must be > 0"),
    ({"position": {"thrust_projection": "yes"}}, r"\[position\] thrust_projection: must be true or false"),
    ({"position": {"cbf_margin": -0.5}}, r"\[position\] cbf_margin: must be >= 0"),
    ({"position": {"observer_tau": -0.1}}, r"\[position\] observer_tau: must be >= 0"),
    ({"position": {"observer_max": 0.0}}, r"\[position\] observer_max: must be > 0"),
])
def test_validation_messages(overrides, pattern):
    with pytest.raises(ParamsError, match=pattern):
        Params.paper().with_overrides(overrides)


def test_unknown_keys_are_named():
    with pytest.raises(ParamsError, match=r"\[position\] unknown key 'kp'"):
        Params.paper().with_overrides({"position": {"kp": 1.0}})
    with pytest.raises(ParamsError, match=r"unknown table 'gains'"):
        Params.paper().with_overrides({"gains": {}})
    with pytest.raises(ParamsError, match=r"unknown table"):
        Params.from_dict({"gains": {}})
    with pytest.raises(ParamsError, match=r"\[solver\] unknown key"):
        Params.from_dict({"solver": {"tolerance": 1}})


def test_bad_toml(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[position\nk1 = 1")
    with pytest.raises(ParamsError, match="not valid TOML"):
        Params.from_toml(path)


def test_params_error_is_value_error():
    assert issubclass(ParamsError, ValueError)


# ---------------------------------------------------------------- σ rule and report
def test_scaled_sigma_rule_satisfies_bound_8_for_every_radius():
    p = Params.paper()
    radii = np.geomspace(1e-3, 1e3, 61)
    rows = p.sigma_rows(radii ** 2)
    bound = (p.barrier.beta - 1.0) * radii ** 2
    assert np.all(rows[:, 0] * math.pi / 2 < bound)          # sup|σ| = a1 π/2 < (β−1) b
    np.testing.assert_allclose(rows[:, 0] * math.pi / 2, p.barrier.kappa * bound)
    np.testing.assert_allclose(rows[:, 1], p.barrier.a2 / radii)  # a2 scaled with 1/radius
    rep = sigma_report(p, radii)
    assert rep.strictly_decreasing.all() and rep.bounded.all()


def test_fixed_sigma_rule_is_clamped_and_reported():
    p = Params.paper().with_overrides({"barrier": {"sigma_rule": "fixed", "a1": 0.05, "a2_scaling": "none"}})
    b = np.array([0.25 ** 2, 1.0])
    rows, clamped = sigma_rows(p.barrier, b)
    assert clamped.tolist() == [True, False]
    assert rows[0, 0] * math.pi / 2 < (p.barrier.beta - 1) * b[0]
    assert rows[1, 0] == 0.05
    rep = sigma_report(p, np.sqrt(b))
    assert rep.bounded.tolist() == [False, True]  # (8) violated for the small radius
    assert not rep.all_hold()
    assert "NO" in str(rep)


def test_sigma_report_condition_9_against_brute_force():
    p = Params.paper().with_overrides({"barrier": {"sigma_rule": "fixed", "a1": 0.3, "a2": 20.0,
                                                   "a2_scaling": "none", "a3": 0.0, "beta": 3.0}})
    radii = np.array([0.05, 0.1, 0.5])
    rep = sigma_report(p, radii)
    for r, ok in zip(radii, rep.local_quadratic):
        s = -np.sqrt(3.0 * r * r) * np.linspace(1e-6, 1 - 1e-6, 100001)
        dsig = -0.3 * 20.0 / (1 + (20.0 * s) ** 2)
        assert ok == bool(np.all(2 * s - dsig > 0))
    assert rep.local_quadratic[0] and not rep.local_quadratic[-1]


def test_sigma_report_rejects_bad_radii():
    with pytest.raises(ParamsError):
        sigma_report(Params.paper(), [0.5, -1.0])
