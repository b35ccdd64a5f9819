"""The compiled extension against the CasADi backend (the same symbolic functions evaluated by
casadi.Function): <= 1e-12 relative on random states, for every kernel."""
import numpy as np
import pytest

from quadgen import kernels, verify

TOL = 1e-12


@pytest.fixture(scope="module")
def cases():
    return verify.random_cases(150, seed=11, n_obstacles=5)


def test_backend_rows_all_kernels(casadi_backend, cases):
    rows = verify.backend_checks(cases)
    assert {r.kernel for r in rows} == set(kernels.NAMES)
    bad = [(r, r.note) for r in rows if not r.passed]
    assert not bad, bad


def test_cbf_terms_single(compiled, casadi_backend, cases):
    X = verify.state_flat(cases)
    a = verify._eval_cbf_single(compiled, cases, X, cases.obstacles, slots=[0, 2, 3])
    b = verify._eval_cbf_single(casadi_backend, cases, X, cases.obstacles, slots=[0, 2, 3])
    for k in a:
        assert verify.errors(a[k], b[k], 2)[1].max() <= TOL, k


def test_cbf_terms_batch(compiled, casadi_backend, cases):
    X = verify.state_flat(cases)
    a = verify._eval_cbf_batch(compiled, cases, X, cases.obstacles)
    b = verify._eval_cbf_batch(casadi_backend, cases, X, cases.obstacles)
    for k in a:
        assert verify.errors(a[k], b[k], 2)[1].max() <= TOL, k


def test_batch_shapes_agree(compiled, casadi_backend):
    z = np.zeros(3)
    kw = dict(m=0.52, J=np.array([2.32e-3, 2.32e-3, 7.6e-3]), g=9.81, beta=1.5, gamma=2.0)
    for n in (0, 1, 7):
        obs = np.tile([1.0, 2.0, 0.5, 0, 0, 0, 0, 0, 0, 0.25, 0, 0], (n, 1))
        sig = np.tile([0.2, 2.0, 0.0], (n, 1))
        a = compiled.cbf_terms_batch(z, z, np.eye(3), z, obs, sig, **kw)
        b = casadi_backend.cbf_terms_batch(z, z, np.eye(3), z, obs, sig, **kw)
        for k in ("s", "g_hat", "g_hat_dot", "h", "Gamma1", "Gamma3"):
            assert np.shape(getattr(a, k)) == np.shape(getattr(b, k)) == (n,)
        assert a.Gamma2.shape == b.Gamma2.shape == (n, 3)
        np.testing.assert_array_equal(a.h, b.h)


def test_result_types_match(compiled, casadi_backend, cases):
    i = 0
    R, W = cases.R[i], cases.Omega[i]
    pairs = [
        (compiled.position_clf, casadi_backend.position_clf,
         (cases.x[i], cases.v[i], cases.xd[i], cases.vd[i], cases.ad[i]), dict(m=0.5, k1=2.0, eps1=0.1)),
        (compiled.attitude_clf_eq3, casadi_backend.attitude_clf_eq3,
         (R, W, cases.R_c[i], cases.Omega_c[i], cases.Omega_c_dot[i]), dict(J=cases.J[i], kR=1.0, eps2=1e-3)),
        (compiled.attitude_command, casadi_backend.attitude_command, (cases.f_star[i], 0.3), dict(m=0.5, g=9.81)),
    ]
    for f, g, args, kw in pairs:
        a, b = f(*args, **kw), g(*args, **kw)
        assert type(a) is type(b)
        assert a._fields == b._fields if hasattr(a, "_fields") else True
        for x, y in zip(a, b):
            assert np.shape(x) == np.shape(y)
            np.testing.assert_allclose(x, y, rtol=TOL, atol=1e-300)


def test_unknown_backend():
    with pytest.raises(ValueError, match="backend"):
        kernels.get_backend("fortran")
