"""The two QPs of the sequential controller, checked independently.

* position QP: the OSQP workspace against the closed form;
* the CBF-free torque solution against a generic bound-constrained minimiser;
* orientation QP at random states and obstacle sets: every constraint holds within tolerance,
  CBF rows ≥ −1e-6 whenever the status is 'optimal', the slack is zero whenever the hard problem
  is feasible (decided independently by scipy linprog), 'relaxed' only when it is not, and the
  returned point is optimal (its cost is not above a scipy SLSQP solution of the same problem).
"""
import numpy as np
import pytest
from scipy.optimize import linprog, minimize

import quadgen
from quadgen import kernels
from quadgen.controller import ROW_TOL, SequentialController
from quadgen.orientation_qp import clf_box_solution
from quadgen.params import Params
from quadgen.position_qp import ClosedFormPositionQP, OsqpPositionQP
from quadgen.types import Reference, State


def _rot(rng, max_angle):
    a = rng.normal(size=3)
    a /= np.linalg.norm(a)
    th = rng.uniform(0, max_angle)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def random_case(rng, n_obs=None, max_tilt=1.0):
    x = rng.uniform([-2, 0, 0.5], [2, 10, 4])
    state = State(x=x, v=rng.normal(0, 1.0, 3), R=_rot(rng, max_tilt), Omega=rng.normal(0, 1.0, 3))
    ref = Reference(x=x + rng.normal(0, 0.5, 3), v=rng.normal(0, 0.5, 3), a=rng.normal(0, 0.5, 3),
                    yaw=rng.uniform(-np.pi, np.pi))
    n = rng.integers(1, 13) if n_obs is None else n_obs
    rows = np.zeros((n, 12))
    for j in range(n):
        r = rng.uniform(0.2, 1.0)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        rows[j, 0:3] = x + d * rng.uniform(r + 0.05, 2.0)
        if rng.random() < 0.5:
            rows[j, 3:6] = rng.normal(0, 1.0, 3)
        rows[j, 9] = r * r
    return state, ref, rows


def _terms(p, state, rows):
    veh, bar = p.vehicle, p.barrier
    return kernels.cbf_terms_batch(state.x, state.v, state.R, state.Omega, rows, p.sigma_rows(rows[:, 9]),
                                   m=veh.m, J=np.diag(veh.J).copy(), g=veh.g, beta=bar.beta, gamma=bar.gamma)


def _hard_margin(p, ctl, cb):
    """max t such that every normalised CBF row ≥ t has a solution in the input box (linprog)."""
    veh = p.vehicle
    Fs, Ms = ctl._oqp.Fs, veh.M_max
    rhs = -(cb.Gamma3 + p.barrier.gamma_B * cb.h ** 3)
    g = np.column_stack([cb.Gamma1 * Fs, cb.Gamma2 * Ms])
    rn = np.linalg.norm(g, axis=1)
    A = g / rn[:, None]
    b = rhs / rn
    k = len(b)
    res = linprog(np.r_[np.zeros(4), -1.0], A_ub=np.column_stack([-A, np.ones(k)]), b_ub=-b,
                  bounds=[(0, veh.F_max / Fs)] + [(-1, 1)] * 3 + [(None, 10.0)], method="highs")
    assert res.status == 0
    return -res.fun


def _cost(p, F, M, delta, F_c):
    a = p.attitude
    return 0.5 * a.lambda1 * (F - F_c) ** 2 + 0.5 * M @ M + 0.5 * a.lambda2 * delta ** 2


def _slsqp(p, ctl, state, ref, rows, cmd, cb):
    """Independent solve of the hard orientation QP (physical units) with SLSQP."""
    veh, a = p.vehicle, p.attitude
    F_c, at = cmd.info["F_c"], kernels.attitude_clf_eq3(
        state.R, state.Omega, cmd.info["R_c"], cmd.info["Omega_c"], cmd.info["Omega_c_dot"],
        J=np.diag(veh.J).copy(), kR=a.kR, eps2=a.eps2)
    c = at.LfV + a.eta2 * at.V
    rhs = -(cb.Gamma3 + p.barrier.gamma_B * cb.h ** 3)
    sc = np.r_[10.0, 1 / veh.M_max, 1e2]  # variable scaling for SLSQP
    z0 = np.r_[cmd.F, cmd.M, cmd.info["delta"]] * sc

    def f(z):
        F, M, d = z[0] / sc[0], z[1:4] / sc[1:4], z[4] / sc[4]
        return 1e4 * _cost(p, F, M, d, F_c)

    cons = [{"type": "ineq", "fun": lambda z: z[4] / sc[4] - (c + at.LgV @ (z[1:4] / sc[1:4]))},
            {"type": "ineq", "fun": lambda z: cb.Gamma1 * z[0] / sc[0] + cb.Gamma2 @ (z[1:4] / sc[1:4]) - rhs}]
    bounds = [(0, veh.F_max * sc[0])] + [(-1, 1)] * 3 + [(None, None)]
    best = None
    for start in (z0, np.r_[F_c * sc[0], 0, 0, 0, max(c, 0) * sc[4]]):
        r = minimize(f, start, method="SLSQP", bounds=bounds, constraints=cons,
                     options=dict(ftol=1e-14, maxiter=500))
        if r.success and all(np.all(cn["fun"](r.x) > -1e-7) for cn in cons):
            if best is None or r.fun < best.fun:
                best = r
    return best, c, at


# ---------------------------------------------------------------- position QP
def test_position_qp_osqp_matches_closed_form():
    rng = np.random.default_rng(3)
    p = Params.paper()
    for Q in (np.eye(3), np.diag([1.0, 2.0, 0.5]), np.array([[2.0, 0.3, 0], [0.3, 1.0, 0.1], [0, 0.1, 1.5]])):
        cf = ClosedFormPositionQP(p.vehicle.m, Q, p.position.eta1)
        oq = OsqpPositionQP(p.vehicle.m, Q, p.position.eta1)
        n_active = 0
        for _ in range(300):
            x, v, xd, vd, ad = (rng.normal(0, 1, 3) for _ in range(5))
            pc = kernels.position_clf(x, v, xd, vd, ad, m=p.vehicle.m, k1=p.position.k1, eps1=p.position.eps1)
            f1, act1, ok1 = cf.solve(pc.V, pc.LfV, pc.LgV, ad)
            f2, act2, ok2 = oq.solve(pc.V, pc.LfV, pc.LgV, ad)
            assert act1 == act2 and ok1 and ok2
            n_active += act1
            np.testing.assert_allclose(f2, f1, atol=1e-6 * (1 + np.abs(f1).max()))
            # the constraint V' + eta1 V <= 0 holds at the closed form
            assert pc.LgV @ f1 + pc.LfV + p.position.eta1 * pc.V <= 1e-9 * (1 + abs(pc.V))
        assert 50 < n_active < 300  # both branches exercised


def test_position_qp_osqp_option_flies_like_closed_form():
    rng = np.random.default_rng(4)
    # random states are not a trajectory: the disturbance observer would read their velocity
    # jumps as a (saturated) disturbance and feed each solver's slightly different last thrust back
    p = Params.paper().with_overrides({"position": {"observer_tau": 0.0}})
    c1 = SequentialController(p)
    c2 = SequentialController(p.with_overrides({"position": {"solver": "osqp"}}))
    for i in range(50):
        state, ref, rows = random_case(rng)
        a, b = c1.step(i * 1e-3, state, ref, rows), c2.step(i * 1e-3, state, ref, rows)
        np.testing.assert_allclose(a.info["f_star"], b.info["f_star"], atol=1e-5)


# ---------------------------------------------------------------- CBF-free torque solution
def test_clf_box_solution_is_optimal():
    rng = np.random.default_rng(5)
    Mm = np.array([0.038, 0.03, 0.05])
    for i in range(200):
        g = rng.normal(size=3) * 10 ** rng.uniform(-2, 3, 3)
        if i % 7 == 0:
            g[rng.integers(3)] = 0.0
        c = 10 ** rng.uniform(-4, 1) * (1 if i % 5 else -1)
        lam = 10 ** rng.uniform(0, 5)
        M, d = clf_box_solution(c, g, Mm, lam)
        assert np.all(np.abs(M) <= Mm)
        f = lambda m: 0.5 * m @ m + 0.5 * lam * max(0.0, c + g @ m) ** 2  # noqa: E731
        ref = min((minimize(f, x0, bounds=list(zip(-Mm, Mm)), method="L-BFGS-B",
                            options=dict(ftol=1e-15, gtol=1e-14)) for x0 in (np.zeros(3), M)),
                  key=lambda r: r.fun)
        assert f(M) <= ref.fun + 1e-12 * (1 + abs(ref.fun))
        assert d == pytest.approx(max(0.0, c + g @ M), abs=1e-12 * (abs(c) + np.abs(g) @ Mm))


# ---------------------------------------------------------------- orientation QP
@pytest.fixture(scope="module")
def random_results():
    """(params, controller, state, ref, rows, cmd) at 400 random states with 1..12 obstacles."""
    rng = np.random.default_rng(11)
    p = Params.paper()
    ctl = SequentialController(p)
    out = []
    for i in range(400):
        state, ref, rows = random_case(rng, max_tilt=1.2 if i % 2 else 0.4)
        ctl.reset()
        cmd = ctl.step(0.0, state, ref, rows)
        out.append((state, ref, rows, cmd))
    return p, ctl, out


def test_bounds_and_finiteness(random_results):
    p, _, out = random_results
    for _, _, _, cmd in out:
        assert np.isfinite(cmd.F) and np.all(np.isfinite(cmd.M))
        assert 0.0 <= cmd.F <= p.vehicle.F_max
        assert np.all(np.abs(cmd.M) <= p.vehicle.M_max)
        assert cmd.status in ("optimal", "relaxed", "fallback")


def test_cbf_rows_hold_when_optimal(random_results):
    p, _, out = random_results
    n_opt = 0
    for state, _, rows, cmd in out:
        cb = _terms(p, state, rows)
        row = cb.Gamma1 * cmd.F + cb.Gamma2 @ cmd.M + cb.Gamma3 + p.barrier.gamma_B * cb.h ** 3
        np.testing.assert_allclose(cmd.info["h"], cb.h, rtol=1e-12, atol=1e-12)
        if cmd.status == "optimal":
            n_opt += 1
            assert row.min() >= -ROW_TOL, row
            assert np.all(cmd.info["slack"] == 0.0)
        else:
            np.testing.assert_allclose(cmd.info["slack"], np.where(-row > ROW_TOL, -row, 0.0), rtol=1e-9, atol=1e-9)
    assert n_opt > 100


def test_clf_row_holds(random_results):
    """δ reported is the relaxation the returned torque needs: V_R' + η2 V_R ≤ δ, δ ≥ 0."""
    p, _, out = random_results
    eta2 = p.attitude.eta2
    for _, _, _, cmd in out:
        i = cmd.info
        assert i["delta"] >= 0.0
        assert i["V_R_dot"] + eta2 * i["V_R"] <= i["delta"] + 1e-12 * (1 + i["delta"])


def test_slack_zero_iff_hard_problem_feasible(random_results):
    """Feasibility decided by linprog on the same (normalised) rows; the QP adds a 1e-3 margin
    (solver.backoff), so 'feasible' here means a margin above it."""
    p, ctl, out = random_results
    backoff = p.solver.backoff
    seen = {"feasible": 0, "infeasible": 0}
    for state, _, rows, cmd in out:
        if cmd.status == "fallback":
            continue
        margin = _hard_margin(p, ctl, _terms(p, state, rows))
        if margin > 2 * backoff:
            seen["feasible"] += 1
            assert cmd.status == "optimal", (margin, cmd.info["slack"])
            assert np.all(cmd.info["slack"] == 0.0)
        elif margin < -1e-3:
            seen["infeasible"] += 1
            assert cmd.status == "relaxed"
            assert cmd.info["slack"].max() > 0.0
    assert seen["feasible"] > 100 and seen["infeasible"] > 5, seen


def test_solution_is_optimal_against_slsqp(random_results):
    p, ctl, out = random_results
    checked = 0
    for state, ref, rows, cmd in out[:300]:
        if cmd.status != "optimal":
            continue
        cb = _terms(p, state, rows)
        best, _, _ = _slsqp(p, ctl, state, ref, rows, cmd, cb)
        if best is None:
            continue
        checked += 1
        ours = _cost(p, cmd.F, cmd.M, cmd.info["delta"], cmd.info["F_c"])
        theirs = best.fun / 1e4
        assert ours <= theirs * (1 + 1e-3) + 1e-9, (ours, theirs)
    assert checked > 40


def test_shortcut_agrees_with_osqp():
    """The closed-form shortcut (no active CBF row) and the OSQP path give the same command.

    An orientation-level property: the position barriers are off so that the random states
    (|v| up to ~3 m/s, above v_max) reach the orientation QP with the tracking command. (With
    them on, seed 12 finds a state where OSQP's F is 0.58 N below the exact optimum at status
    'solved': the λ1 = 1e-3 weight on (F − F_c)² is weak against the ADMM tolerance — left as is.)"""
    rng = np.random.default_rng(12)
    p = Params.paper().with_overrides({"position": {"cbf": "none"}})
    a = SequentialController(p)
    b = SequentialController(p.with_overrides({"solver": {"inactive_shortcut": False}}))
    used = 0
    for _ in range(200):
        state, ref, rows = random_case(rng)
        a.reset(), b.reset()
        ca, cbm = a.step(0.0, state, ref, rows), b.step(0.0, state, ref, rows)
        if ca.info["solver_status"] != "closed_form":
            continue
        used += 1
        assert cbm.status == "optimal"
        assert ca.F == pytest.approx(cbm.F, rel=1e-3, abs=1e-3)
        np.testing.assert_allclose(ca.M, cbm.M, atol=2e-4 * 0.038)
    assert used > 20


def test_one_persistent_workspace(monkeypatch):
    import osqp

    calls = []
    orig = osqp.OSQP.setup
    monkeypatch.setattr(osqp.OSQP, "setup", lambda self, *a, **k: (calls.append(1), orig(self, *a, **k))[1])
    p = Params.paper().with_overrides({"solver": {"inactive_shortcut": False}})
    ctl = SequentialController(p)
    assert len(calls) == 1
    ws = ctl._oqp._osqp
    nnz = ctl._oqp.nnz
    rng = np.random.default_rng(13)
    iters = []
    for i in range(200):
        state, ref, rows = random_case(rng, n_obs=rng.integers(0, 13))
        cmd = ctl.step(i * 1e-3, state, ref, rows)
        iters.append(cmd.info["iterations"])
    assert len(calls) == 1 and ctl._oqp._osqp is ws and ctl._oqp.nnz == nnz
    assert min(iters) > 0  # every tick went through OSQP


@pytest.mark.parametrize("overrides", [{}, {"solver": {"inactive_shortcut": False}},
                                       {"position": {"solver": "osqp"}, "solver": {"polish": True}}])
def test_no_solver_output(capfd, overrides):
    """OSQP's C code prints nothing: not at setup, not while solving (with or without obstacles,
    active constraints or none, feasible or not)."""
    rng = np.random.default_rng(14)
    ctl = SequentialController(Params.paper().with_overrides(overrides))
    for i in range(150):
        state, ref, rows = random_case(rng, n_obs=int(rng.integers(0, 13)) if i % 3 else 0)
        ctl.step(i * 1e-3, state, ref, rows)
    out = capfd.readouterr()
    assert out.out == "" and out.err == ""


def test_info_contents():
    rng = np.random.default_rng(15)
    ctl = quadgen.SequentialController(quadgen.Params.paper())
    state, ref, rows = random_case(rng, n_obs=5)
    cmd = ctl.step(0.0, state, ref, rows)
    for key in ("F_c", "R_c", "Omega_c", "V_x", "V_R", "delta", "h", "slack", "kept", "dropped",
                "iterations", "solve_time", "solver_status", "e_R", "e_Omega", "rows"):
        assert key in cmd.info, key
    assert cmd.info["h"].shape == (5,) and cmd.info["slack"].shape == (5,)
    assert cmd.info["R_c"].shape == (3, 3) and cmd.info["dropped"] == 0
    assert isinstance(cmd.F, float) and cmd.M.shape == (3,)


def test_eq15_form_and_other_omega_modes_run():
    rng = np.random.default_rng(16)
    for ov in ({"attitude": {"clf": "eq15", "eps2": 1e-3}}, {"attitude": {"omega_c": "zero"}},
               {"attitude": {"omega_c": "flatness"}}):
        ctl = SequentialController(Params.paper().with_overrides(ov))
        for i in range(20):
            state, ref, rows = random_case(rng)
            cmd = ctl.step(i * 1e-3, state, ref, rows)
            assert np.isfinite(cmd.F) and np.all(np.isfinite(cmd.M))


def test_status_mix(random_results):
    _, _, out = random_results
    st = [cmd.status for *_, cmd in out]
    assert st.count("fallback") <= 0.02 * len(st), {s: st.count(s) for s in set(st)}
