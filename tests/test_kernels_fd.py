"""Every kernel against central finite differences of its own outputs along the true flow.

The flow is the extended system (eq. 5 with fixed F, M; x_o' = v_o, v_o' = a_o, b' = b_dot,
b_dot' = b_ddot; R_c' = R_c hat(Omega_c), Omega_c' = Omega_c_dot), integrated by
quadgen.verify. Done-when numbers: relative error <= 1e-6 at the best step and the error
falling as h^2 (fitted slope 2 +- 0.2) over a range of h.
"""
import types

import numpy as np
import pytest

from quadgen import closed_form as cf
from quadgen import verify


@pytest.fixture(scope="module")
def fd_rows(compiled):
    c = verify.random_cases(400, seed=3, n_obstacles=5)
    return {(r.kernel, r.check): r for r in verify.fd_checks(c, compiled)}


EXPECTED = [
    ("cbf_terms_batch", "FD ds/dt = s' (eq. 10)"),
    ("cbf_terms_batch", "FD dg_hat/dt = g_hat_dot"),
    ("cbf_terms_batch", "FD dh/dt = G1 F + G2.M + G3"),
    ("cbf_terms_batch", "FD dh/dt (F = 0, M = 0) = G3"),
    ("cbf_terms", "FD dg_hat/dt = g_hat_dot"),
    ("cbf_terms", "FD dh/dt = G1 F + G2.M + G3"),
    ("position_clf", "FD dV/dt = LfV + LgV.f"),
    ("position_cbf_batch", "FD dh0/dt = h_dot"),
    ("position_cbf_batch", "FD dpsi1/dt = A.f + c - alpha2 psi1"),
    ("speed_cbf", "FD dh_v/dt = A.f"),
    ("attitude_clf_eq15", "FD dV/dt = LfV + LgV.M"),
    ("attitude_clf_eq3", "FD dV/dt = LfV + LgV.M"),
    ("dynamics_rhs", "FD dX/dt = X_dot"),
]


@pytest.mark.parametrize("key", EXPECTED, ids=lambda k: f"{k[0]}:{k[1]}")
def test_fd_agreement_and_h2_slope(fd_rows, key):
    r = fd_rows[key]
    assert r.max_rel <= 1e-6, r
    assert 1.8 <= r.slope <= 2.2, r
    assert r.passed


def test_rk4_local_error_is_fifth_order(fd_rows):
    r = fd_rows[("rk4_step", "local error vs fine flow (order in dt)")]
    assert 4.5 <= r.slope <= 5.6, r
    assert r.max_rel <= 1e-6, r
    assert fd_rows[("rk4_step", "|R^T R - I| after dt=0.01")].max_rel <= 1e-12


def test_h2_visible_on_a_single_state(compiled):
    """One state, spelled out: the error of (h(t+h) - h(t-h)) / 2h shrinks 4x per halving of h."""
    c = verify.random_cases(10, seed=4, n_obstacles=5)
    c = verify._subset(c, 1)
    k0 = verify._eval_cbf_batch(compiled, c, verify.state_flat(c), c.obstacles)
    hdot = k0["Gamma1"][0] * c.F[0] + k0["Gamma2"][0] @ c.M[0] + k0["Gamma3"][0]
    hs = 1e-3 * 2.0 ** -np.arange(6)
    err = []
    for h in hs:
        hp = verify._eval_cbf_batch(compiled, c, verify.flow_quad(c, h), verify.flow_obstacles(c, h))["h"][0]
        hm = verify._eval_cbf_batch(compiled, c, verify.flow_quad(c, -h), verify.flow_obstacles(c, -h))["h"][0]
        err.append(np.abs((hp - hm) / (2 * h) - hdot) / np.abs(hdot))
    err = np.array(err)                      # (h, obstacle)
    ratios = err[:-1] / err[1:]
    assert np.all((ratios > 3.6) & (ratios < 4.4)), ratios
    assert err[-1].max() < 1e-6


# ---- the reference flow itself must be exact enough ------------------------------------------

def test_reference_flow_exact_rotation():
    """Torque-free isotropic body: Omega constant, R(t) = R0 exp(t hat(Omega)) (Rodrigues)."""
    c = verify.random_cases(50, seed=5)
    c.J[:] = np.eye(3) * 3e-3
    c.M[:] = 0.0
    c.F[:] = 0.0
    t = 0.05
    X = verify.flow_quad(c, t)
    nW = np.linalg.norm(c.Omega, axis=1)
    E = verify._axis_angle(np.where(nW[:, None] > 0, c.Omega, np.array([1.0, 0, 0])), nW * t)
    Rt = c.R @ E
    np.testing.assert_allclose(X[:, 6:15].reshape(-1, 3, 3), Rt, atol=1e-13)
    np.testing.assert_allclose(X[:, 15:18], c.Omega, atol=1e-15)
    # free fall with zero thrust: x(t) = x + v t - g t^2 / 2 e3
    np.testing.assert_allclose(X[:, 0:3], c.x + c.v * t - 0.5 * c.g[:, None] * t * t * verify.E3, atol=1e-13)


def test_reference_flow_exact_thrust_hover():
    """R = I, Omega = 0, F = m g: the state does not move except x += v t."""
    c = verify._subset(verify.random_cases(10, seed=6), 10)
    c.R[:] = np.eye(3)
    c.Omega[:] = 0.0
    c.M[:] = 0.0
    c.F = c.m * c.g
    X = verify.flow_quad(c, -0.03)
    np.testing.assert_allclose(X[:, 0:3], c.x - 0.03 * c.v, atol=1e-14)
    np.testing.assert_allclose(X[:, 3:6], c.v, atol=1e-14)


def test_reference_flow_stays_on_SO3():
    c = verify.random_cases(100, seed=7)
    for t in (0.02, -0.02):
        R = verify.flow_quad(c, t)[:, 6:15].reshape(-1, 3, 3)
        assert np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max() < 1e-12
        Rs = verify.flow_attitude(c, t)
        for A in (Rs[0], Rs[2]):
            assert np.abs(np.swapaxes(A, 1, 2) @ A - np.eye(3)).max() < 1e-12


def test_obstacle_flow_exact():
    c = verify.random_cases(5, seed=8)
    o = verify.flow_obstacles(c, 0.1)
    np.testing.assert_allclose(o[..., 0:3], c.obstacles[..., 0:3] + 0.1 * c.obstacles[..., 3:6]
                               + 0.005 * c.obstacles[..., 6:9])
    np.testing.assert_allclose(o[..., 9], c.obstacles[..., 9] + 0.1 * c.obstacles[..., 10]
                               + 0.005 * c.obstacles[..., 11])


# ---- the FD checks have teeth: wrong derivatives fail ----------------------------------------

def _broken_backend(compiled, mutate):
    """The compiled backend with cbf_terms_batch outputs passed through mutate(t, args, kwargs)."""
    def batch(*args, **kw):
        return mutate(compiled.cbf_terms_batch(*args, **kw), args, kw)
    ns = dict(vars(compiled))
    ns["cbf_terms_batch"] = batch
    return types.SimpleNamespace(**ns)


def _replace(t, **fields):
    d = {k: getattr(t, k) for k in ("s", "g_hat", "g_hat_dot", "h", "Gamma1", "Gamma2", "Gamma3")}
    d.update(fields)
    return types.SimpleNamespace(**d)


def _bug_paper_bdot(t, args, kw):
    """Paper eq. 12 as printed: -beta b_dot instead of -beta b_ddot in h_hat'."""
    obs = args[4]
    return _replace(t, Gamma3=t.Gamma3 + kw["beta"] * (obs[:, 11] - obs[:, 10]))


def _bug_transposed_R(t, args, kw):
    x, v, R, W, obs, sig = args
    ref = cf.cbf_terms_batch(x, v, R.T, W, obs, sig, **kw)
    return _replace(t, Gamma2=ref.Gamma2)


def _bug_no_sigma2(t, args, kw):
    """Gamma3 without the -sigma''(s) s'^2 term."""
    x, v, R, W, obs, sig = args
    ref = cf.cbf_terms_batch(x, v, R, W, obs, sig, **kw)
    u = sig[:, 1] * ref.s + sig[:, 2]
    ddsig = 2 * sig[:, 0] * sig[:, 1] ** 2 * u / (1 + u * u) ** 2
    return _replace(t, Gamma3=t.Gamma3 + ddsig * ref.s_dot ** 2)


def _bug_relative_1e5(t, args, kw):
    return _replace(t, Gamma1=t.Gamma1 * (1 + 1e-5))


@pytest.mark.parametrize("mutate", [_bug_paper_bdot, _bug_transposed_R, _bug_no_sigma2, _bug_relative_1e5])
def test_fd_catches_wrong_derivatives(compiled, mutate):
    c = verify.random_cases(60, seed=9)
    rows = verify.fd_checks(c, _broken_backend(compiled, mutate), single=False)
    r = [r for r in rows if r.kernel == "cbf_terms_batch" and r.check == "FD dh/dt = G1 F + G2.M + G3"][0]
    assert not r.passed and r.max_rel > 1e-6, r
