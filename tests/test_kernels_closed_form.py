"""Every compiled kernel against the hand-written numpy closed form (quadgen.closed_form).

The closed form is derived by hand from h_hat = gamma g_hat + g_hat_dot (DESIGN §3); the kernels
are Lie derivatives computed by CasADi, so agreement checks the derivation, the code generation,
the row-major packing and the C wrapper at once. Tolerance: 1e-10 relative on >= 1000 states.
"""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadgen import closed_form as cf
from quadgen import verify

CBF = ("s", "g_hat", "g_hat_dot", "h", "Gamma1", "Gamma2", "Gamma3")
TOL = 1e-10


def _rel(got, ref):
    return verify.errors(got, ref, case_ndim=2 if np.ndim(ref) >= 2 else 1)[1].max()


def test_all_kernels_match_closed_form_on_1000_states(cases_1000, compiled):
    rows = verify.closed_form_checks(cases_1000, compiled)
    assert {r.kernel for r in rows} >= {"cbf_terms", "cbf_terms_batch", "position_clf", "position_cbf_batch",
                                         "speed_cbf", "attitude_clf_eq15", "attitude_clf_eq3", "attitude_command", "dynamics_rhs", "rk4_step"}
    bad = [r for r in rows if not r.passed]
    assert not bad, bad
    for r in rows:
        assert r.max_rel <= TOL, r


def test_cbf_batch_every_field_on_5000_obstacles(cases_1000, compiled):
    c = cases_1000
    got = verify._eval_cbf_batch(compiled, c, verify.state_flat(c), c.obstacles)
    ref = cf.cbf_terms_batch(c.x, c.v, c.R, c.Omega, c.obstacles, c.sigma, m=c.m, J=c.J, g=c.g,
                             beta=c.beta, gamma=c.gamma)
    assert c.n * c.n_obstacles >= 5000
    for k in CBF:
        r = verify.errors(got[k], getattr(ref, k), 2)[1]
        assert r.max() <= TOL, (k, r.max())
        # plain relative error (no floor) wherever the value is not ~0 by construction
        g, e = np.asarray(got[k]), np.asarray(getattr(ref, k))
        big = np.linalg.norm(e.reshape(c.n, c.n_obstacles, -1), axis=-1) > 1e-6
        plain = (np.linalg.norm((g - e).reshape(c.n, c.n_obstacles, -1), axis=-1)[big]
                 / np.linalg.norm(e.reshape(c.n, c.n_obstacles, -1), axis=-1)[big])
        assert plain.max() <= 1e-9, (k, plain.max())


def test_cbf_single_matches_batch_bitwise(cases_200, compiled):
    c = cases_200
    X = verify.state_flat(c)
    a = verify._eval_cbf_batch(compiled, c, X, c.obstacles)
    b = verify._eval_cbf_single(compiled, c, X, c.obstacles)
    for k in CBF:
        np.testing.assert_array_equal(a[k], b[k])


def test_gamma_terms_are_the_paper_coefficients(compiled, rng, nonsym_rotation):
    """Gamma1 = (2s - sigma'(s))/m and Gamma2 = sigma'(s) ((R^T r)^T hat(e3) J^-1)^T, typed as in eq. 12."""
    R = nonsym_rotation
    J = np.array([[3e-3, 4e-4, -2e-4], [4e-4, 2.5e-3, 1e-4], [-2e-4, 1e-4, 7e-3]])
    for _ in range(50):
        x, v, W, xo, vo, ao = rng.normal(size=(6, 3))
        b, bd, bdd = 0.4, rng.normal(), rng.normal()
        a1, a2, a3, m = 0.2, 1.7, -0.3, 0.8
        t = compiled.cbf_terms(x, v, R, W, xo, vo, ao, b, bd, bdd, m=m, J=J, g=9.81, beta=1.6, gamma=2.0,
                               a1=a1, a2=a2, a3=a3)
        r = x - xo
        s = r @ R[:, 2]
        dsig = -a1 * a2 / (1 + (a2 * s + a3) ** 2)
        e3hat = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
        G2 = dsig * ((R.T @ r) @ e3hat @ np.linalg.inv(J))
        assert t.s == pytest.approx(s, rel=1e-13, abs=1e-13)
        assert t.Gamma1 == pytest.approx((2 * s - dsig) / m, rel=1e-12)
        np.testing.assert_allclose(t.Gamma2, G2, rtol=1e-11, atol=1e-12 * np.abs(G2).max())


def test_transposed_R_is_caught(compiled, nonsym_rotation):
    """With a non-symmetric R the kernel agrees with the closed form of R and not of R^T."""
    R = nonsym_rotation
    x, v, W = np.array([0.3, -1.0, 2.0]), np.array([1.0, 0.5, -0.2]), np.array([0.4, -0.7, 1.1])
    obs = np.array([[1.0, 0.5, 1.2, 0.3, -0.2, 0.1, 0.5, 0.1, -0.4, 0.36, 0.05, -0.1]])
    sig = np.array([[0.2, 2.0, 0.1]])
    kw = dict(m=0.52, J=np.array([2.32e-3, 2.32e-3, 7.6e-3]), g=9.81, beta=1.5, gamma=2.0)
    t = compiled.cbf_terms_batch(x, v, R, W, obs, sig, **kw)
    good = cf.cbf_terms_batch(x, v, R, W, obs, sig, **kw)
    bad = cf.cbf_terms_batch(x, v, R.T, W, obs, sig, **kw)
    for k in CBF:
        assert np.allclose(getattr(t, k), getattr(good, k), rtol=1e-12, atol=1e-14), k
    differs = [k for k in CBF if not np.allclose(getattr(t, k), getattr(bad, k), rtol=1e-3)]
    assert {"s", "g_hat", "Gamma1", "Gamma2", "Gamma3"} <= set(differs)


def test_hard_cases(compiled):
    """s = 0 exactly, r parallel to R e3 (Gamma2 = 0), Omega = 0, static obstacle of fixed size."""
    kw = dict(m=0.52, J=np.array([2.32e-3, 2.32e-3, 7.6e-3]), g=9.81, beta=1.5, gamma=2.0)
    sig = dict(a1=0.15, a2=2.0, a3=0.0)
    z = np.zeros(3)
    R = np.eye(3)
    # s = 0: r horizontal, R = I; sigma'(0) = -a1 a2
    t = compiled.cbf_terms(z, z, R, z, np.array([1.0, 0.0, 0.0]), z, z, 0.25, 0.0, 0.0, **kw, **sig)
    assert t.s == 0.0
    assert t.Gamma1 == pytest.approx(0.15 * 2.0 / 0.52, rel=1e-14)
    # hovering at rest: g_hat_dot = 0, h = gamma g_hat, and Gamma3 only sees gravity
    assert t.g_hat == pytest.approx(1.0 - 1.5 * 0.25 - 0.0, abs=1e-15)  # sigma(0) = -a1 atan(0) = 0
    assert t.g_hat_dot == 0.0 and t.h == pytest.approx(2.0 * t.g_hat, rel=1e-15)
    ref = cf.cbf_terms(z, z, R, z, np.array([1.0, 0.0, 0.0]), z, z, 0.25, 0.0, 0.0, **kw, **sig)
    assert t.Gamma3 == pytest.approx(float(ref.Gamma3), rel=1e-13, abs=1e-14)
    # r parallel to q = R e3: Gamma2 vanishes
    t = compiled.cbf_terms(np.array([0.0, 0.0, 2.0]), z, R, np.array([0.3, 0.1, 0.2]), z, z, z, 0.25, 0.0, 0.0,
                           **kw, **sig)
    assert np.abs(t.Gamma2).max() <= 1e-12 * 0.15 * 2.0 / 2.32e-3
    assert t.Gamma1 > 0


def test_position_clf_formula(compiled, rng):
    for _ in range(100):
        x, v, xd, vd, ad = rng.normal(size=(5, 3))
        m, k1, eps1 = 0.52, 4.0, 0.3
        p = compiled.position_clf(x, v, xd, vd, ad, m=m, k1=k1, eps1=eps1)
        ex, ev = x - xd, v - vd
        LgV = ev + eps1 / m * ex
        assert p.V == pytest.approx(0.5 * m * ev @ ev + 0.5 * k1 * ex @ ex + eps1 * ex @ ev, rel=1e-13)
        np.testing.assert_allclose(p.LgV, LgV, rtol=1e-13, atol=1e-15)
        assert p.LfV == pytest.approx(-m * ad @ LgV + k1 * ex @ ev + eps1 * ev @ ev, rel=1e-12, abs=1e-13)


def test_attitude_clfs_at_the_command(compiled, rng):
    """R = R_c, Omega = Omega_c: e_R = e_Omega = 0, V = 0, V' = 0 for any M (LgV = 0)."""
    R = verify.random_rotations(rng, 1)[0]
    W = rng.normal(size=3)
    J = np.array([2.32e-3, 2.32e-3, 7.6e-3])
    for a in (compiled.attitude_clf_eq15(R, W, R, W, rng.normal(size=3), J=J, K2=np.ones(3) * 0.01, eps2=1e-3),
              compiled.attitude_clf_eq3(R, W, R, W, rng.normal(size=3), J=J, kR=0.5, eps2=1e-3)):
        assert abs(a.V) < 1e-28 and np.abs(a.e_R).max() < 1e-15 and np.abs(a.e_Omega).max() < 1e-14
        assert np.abs(a.LgV).max() < 1e-12


# ---- property-based: random states drawn by hypothesis -----------------------------------------

_f = st.floats(-5, 5, allow_nan=False, allow_infinity=False)
_vec = st.tuples(_f, _f, _f).map(np.array)
_quat = st.tuples(_f, _f, _f, _f).filter(lambda q: sum(a * a for a in q) > 1e-2)


def _rot(qv):
    w, x, y, z = np.array(qv) / np.linalg.norm(qv)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(x=_vec, v=_vec, q=_quat, W=_vec, xo=_vec, vo=_vec, ao=_vec,
       rho=st.floats(0.1, 2.0), bd=st.floats(-1, 1), bdd=st.floats(-1, 1), beta=st.floats(1.01, 4.0),
       gamma=st.floats(0.0, 10.0), kappa=st.floats(0.05, 0.99), a2=st.floats(0.1, 10.0), a3=st.floats(-2, 2),
       m=st.floats(0.1, 5.0), d=st.tuples(*[st.floats(1e-4, 1e-1)] * 3))
def test_cbf_property(compiled, x, v, q, W, xo, vo, ao, rho, bd, bdd, beta, gamma, kappa, a2, a3, m, d):
    R = _rot(q)
    b = rho * rho
    a1 = kappa * (beta - 1) * b * 2 / np.pi
    J = np.array(d)
    t = compiled.cbf_terms(x, v, R, W, xo, vo, ao, b, bd, bdd, m=m, J=J, g=9.81, beta=beta, gamma=gamma,
                           a1=a1, a2=a2, a3=a3)
    ref = cf.cbf_terms(x, v, R, W, xo, vo, ao, b, bd, bdd, m=m, J=J, g=9.81, beta=beta, gamma=gamma,
                       a1=a1, a2=a2, a3=a3)
    # scale of each quantity: the magnitudes of the terms that enter it (values may cancel to ~0)
    # (v and vo enter separately, so round-off scales with |v| + |vo|, not |v - vo|)
    r, w, nW = np.linalg.norm(x - xo), np.linalg.norm(v) + np.linalg.norm(vo), np.linalg.norm(W)
    Wdot0 = np.linalg.norm(np.cross(W, J * W) / J)
    a0 = 9.81 + np.linalg.norm(ao)
    ds, dds = a1 * a2, a1 * a2 * a2            # bounds of |sigma'| and |sigma''|
    sdot = w + r * nW
    scale = {"s": r, "g_hat": r * r + beta * b + a1 * 2, "g_hat_dot": 2 * w * r + beta * abs(bd) + ds * sdot,
             "Gamma1": (2 * r + ds) / m, "Gamma2": ds * r / min(d)}
    scale["h"] = gamma * scale["g_hat"] + scale["g_hat_dot"]
    scale["Gamma3"] = (gamma * scale["g_hat_dot"] + 2 * a0 * r + 2 * w * w + beta * abs(bdd) + dds * sdot ** 2
                       + ds * (a0 + 2 * w * nW + r * (nW ** 2 + Wdot0)))
    for k in CBF:
        got, exp = np.atleast_1d(getattr(t, k)), np.atleast_1d(getattr(ref, k))
        err = np.linalg.norm(got - exp)
        # 1e-15 absolute: round-off where terms cancel exactly (e.g. v = vo, Omega = 0 gives 0 vs 5e-17)
        assert err <= 1e-10 * max(np.linalg.norm(exp), 1e-3 * scale[k]) + 1e-15, (k, got, exp, scale[k])
        assert err <= 1e-13 * scale[k] + 1e-15, (k, got, exp, scale[k])
