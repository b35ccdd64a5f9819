"""The position-level barriers (symbolic/position_barrier.py) in the position QP.

* ``project_halfspaces`` is the exact projection: against scipy SLSQP on random row sets;
* an obstacle dead ahead: f* brakes (f*·r̂ > 0 pushes away), the exponential-CBF row holds on the
  returned f*, and the paper-pure mode (``position.cbf = "none"``) keeps the tracking force;
* the speed barrier caps the commanded acceleration along v when |v| ≥ v_max;
* in closed loop, static seed 14 (a collision of the paper-pure scheme) is flown with clearance.
"""
import numpy as np
import pytest
from scipy.optimize import minimize

from quadgen import closed_form as cf
from quadgen import sim
from quadgen.controller import SequentialController
from quadgen.params import Params
from quadgen.position_qp import project_halfspaces, project_halfspaces_reference
from quadgen.types import Reference, State


@pytest.mark.parametrize("seed", range(40))
def test_projection_matches_slsqp(seed):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(1, 8)) if seed % 4 else int(rng.integers(17, 30))  # > 16: the NNLS path
    A = rng.normal(size=(k, 3))
    c = rng.normal(size=k) * 3.0
    f0 = rng.normal(size=3) * 3.0
    Qd = rng.uniform(0.5, 2.0, 3)
    Q = np.diag(Qd)
    f, ok = project_halfspaces(f0, np.diag(1.0 / Qd), A, c)
    fr, okr = project_halfspaces_reference(f0, np.diag(1.0 / Qd), A, c)
    assert ok == okr
    if ok:
        np.testing.assert_allclose(f, fr, atol=1e-7 * (1 + np.abs(f).max()))
    res = minimize(lambda z: 0.5 * (z - f0) @ Q @ (z - f0), f0, jac=lambda z: Q @ (z - f0),
                   constraints=[{"type": "ineq", "fun": lambda z: A @ z + c, "jac": lambda z: A}],
                   method="SLSQP", options=dict(ftol=1e-14, maxiter=500))
    if res.success and np.all(A @ res.x + c >= -1e-8):
        assert ok
        assert np.all(A @ f + c >= -1e-8)
        cost = 0.5 * (f - f0) @ Q @ (f - f0)
        assert cost <= res.fun + 1e-7 * (1 + abs(res.fun))
        np.testing.assert_allclose(f, res.x, atol=1e-5)


def test_projection_reports_infeasible_rows():
    A = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    c = np.array([-1.0, -1.0])  # f_x ≥ 1 and f_x ≤ −1
    for fn in (project_halfspaces, project_halfspaces_reference):
        f, ok = fn(np.zeros(3), np.eye(3), A, c)
        assert not ok and np.all(np.isfinite(f))


def test_projection_bad_inputs():
    z, I = np.zeros(3), np.eye(3)
    with pytest.raises(ValueError, match="'A'"):
        project_halfspaces(z, I, np.zeros((2, 2)), np.zeros(2))
    with pytest.raises(ValueError, match="'c'"):
        project_halfspaces(z, I, np.zeros((2, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="'Qinv'"):
        project_halfspaces(z, -I, np.zeros((1, 3)), np.zeros(1))
    with pytest.raises(ValueError, match="'f0'"):
        project_halfspaces(np.full(3, np.nan), I, np.zeros((1, 3)), np.zeros(1))
    from quadgen import _kernels

    with pytest.raises(ValueError, match="at most 64"):
        _kernels.project_halfspaces(z, I, np.zeros((65, 3)), np.zeros(65))
    f, ok = project_halfspaces(z, I, np.zeros((0, 3)), np.zeros(0))
    assert ok and np.all(f == 0.0)


def _head_on(params):
    ctl = SequentialController(params)
    st = State(x=np.array([0.0, 0.0, 1.5]), v=np.array([0.0, 1.0, 0.0]), R=np.eye(3), Omega=np.zeros(3))
    ref = Reference(x=np.array([0.0, 1.0, 1.5]), v=np.array([0.0, 1.0, 0.0]), a=np.zeros(3), yaw=0.0)
    rows = np.zeros((1, 12))
    rows[0, 0:3] = [0.0, 1.8, 1.5]  # 0.8 m from a sphere of radius 1 ahead, closing at 1 m/s
    rows[0, 9] = 1.0
    return ctl, ctl.step(0.0, st, ref, rows), st, rows


def test_position_barrier_brakes_before_the_obstacle():
    p = Params.paper()
    ctl, cmd, st, rows = _head_on(p)
    info = cmd.info
    assert info["position_cbf_active"] and info["position_cbf_feasible"]
    f = info["f_star"]
    assert f[1] < -0.5  # brakes (decelerates along −y, away from the sphere)
    pc = p.position
    terms = cf.position_cbf_batch(st.x, st.v, rows, m=p.vehicle.m, beta=pc.cbf_beta, alpha1=pc.cbf_alpha1,
                                  alpha2=pc.cbf_alpha2)
    assert float(terms.A[0] @ f + terms.c[0]) >= -1e-9  # the ψ2 row holds on the returned f*
    # the paper-pure scheme keeps the tracking force (no braking at the position level)
    _, cmd0, _, _ = _head_on(p.with_overrides({"position": {"cbf": "none"}}))
    assert not cmd0.info["position_cbf_active"]
    assert cmd0.info["f_star"][1] > f[1] + 0.5


def test_speed_barrier_caps_acceleration_along_velocity():
    p = Params.paper()
    ctl = SequentialController(p)
    vmax = p.position.v_max
    st = State(x=np.array([0.0, 0.0, 1.5]), v=np.array([0.0, 1.1 * vmax, 0.0]), R=np.eye(3), Omega=np.zeros(3))
    ref = Reference(x=np.array([0.0, 5.0, 1.5]), v=np.array([0.0, 3.0, 0.0]), a=np.zeros(3), yaw=0.0)
    cmd = ctl.step(0.0, st, ref, np.zeros((0, 12)))
    f = cmd.info["f_star"]
    hv = vmax ** 2 - st.v @ st.v
    assert -2.0 / p.vehicle.m * st.v @ f + p.position.v_alpha * hv >= -1e-9
    assert f[1] < 0.0  # slows down although the reference is 5 m ahead


def test_closed_loop_static_seed_14_paper_mode_collides_position_barrier_does_not():
    """Static seed 14: obstacle 35 (radius 0.9) dead ahead at flight height, first sensed 1.1 m
    from its surface. The paper-pure scheme (orientation-level barrier only) acts through thrust,
    goes 'relaxed' and flies in; with the position barrier f* brakes and steers in time."""
    from quadgen import scenario

    sc = scenario.load("static")
    paper = SequentialController(sc.params().with_overrides({"position": {"cbf": "none"}}))
    r0 = sim.run(sc, seed=14, controller=paper)
    assert r0.summary["collided"] and r0.summary["min_clearance_m"] < 0.0
    r1 = sim.run(sc, seed=14)
    assert not r1.summary["collided"]
    assert r1.summary["min_clearance_m"] > 0.1
    assert r1.summary["fallback_steps"] <= 5  # an OSQP max-iteration tick is possible (documented fallback)


@pytest.mark.parametrize("delta", [0.5, 1.0, 2.0])
def test_robust_margin_row(delta):
    """``position.cbf_margin`` δ: the returned f* satisfies A·f + c − m δ ‖A‖ ≥ 0, i.e. the ψ2
    row holds for every unmodelled acceleration ‖d‖ ≤ δ (checked at the worst d = −δ r/‖r‖), and
    brakes harder than without the margin."""
    p = Params.paper().with_overrides({"position": {"cbf_margin": delta}})
    _, cmd, st, rows = _head_on(p)
    f = cmd.info["f_star"]
    pc, m = p.position, p.vehicle.m
    terms = cf.position_cbf_batch(st.x, st.v, rows, m=m, beta=pc.cbf_beta, alpha1=pc.cbf_alpha1,
                                  alpha2=pc.cbf_alpha2)
    A, c = terms.A[0], terms.c[0]
    assert float(A @ f + c - m * delta * np.linalg.norm(A)) >= -1e-9
    r = st.x - rows[0, 0:3]
    d = -delta * r / np.linalg.norm(r)                   # pushes toward the sphere
    assert float(A @ (f + m * d) + c) >= -1e-9           # the row with the disturbed force
    _, cmd0, _, _ = _head_on(Params.paper())
    assert f[1] < cmd0.info["f_star"][1] - 0.1


def test_robust_margin_under_mass_mismatch():
    """Static seed 149 with the combined faults of issue 5 (true mass 10 % above the model, 5 cm
    obstacle noise, 10 ms latency): with δ = 0 the heavier vehicle sags 0.5 N below the model onto
    a sphere beneath it while every nominal row holds (measured clearance −0.006 m); with
    δ = 1 m/s² the rows absorb the sag and the run keeps > 5 cm clearance (measured 0.127 m)."""
    from quadgen import scenario

    sc = scenario.load("static").replace(faults={"mass_factor": 1.1, "position_noise_m": 0.05, "latency_s": 0.01})
    ctl = SequentialController(sc.params().with_overrides({"position": {"cbf_margin": 1.0}}))
    r = sim.run(sc, seed=149, controller=ctl)
    assert not r.summary["collided"] and r.summary["min_clearance_m"] > 0.05
