"""The CasADi backend: the symbolic functions of ``symbolic/registry.py`` evaluated by
``casadi.Function``, with the same signatures and result types as the compiled kernels.

For debugging and comparison only: it is roughly two orders of magnitude slower, and checks
shapes but not the physical domain (the compiled backend does that).
"""
import types

import numpy as np

from . import _kernels as _c


def _flat(a, n, name):
    a = np.asarray(a, dtype=float)
    if a.size != n:
        raise ValueError(f"argument {name!r} must have {n} entries, got shape {a.shape}")
    return a.reshape(n)


def _mat(a, name):
    """Row-major 9-vector of a (3, 3) matrix, or of diag(a) for a (3,) diagonal."""
    a = np.asarray(a, dtype=float)
    if a.shape == (3,):
        a = np.diag(a)
    return _flat(a, 9, name)


def _vec(dm):
    return np.asarray(dm, dtype=float).reshape(-1)


def backend():
    """A namespace of kernel functions evaluated through casadi.Function."""
    import casadi  # noqa: F401  (fail early with a clear ImportError if CasADi is missing)

    from symbolic.registry import kernels

    fn = dict(kernels())

    def cbf_terms(x, v, R, Omega, xo, vo, ao, b, bdot, bddot, *, m, J, g, beta, gamma, a1, a2, a3):
        X = np.concatenate([_flat(x, 3, "x"), _flat(v, 3, "v"), _mat(R, "R"), _flat(Omega, 3, "Omega")])
        obs = np.concatenate([_flat(xo, 3, "xo"), _flat(vo, 3, "vo"), _flat(ao, 3, "ao"), [b, bdot, bddot]])
        out = fn["cbf_terms"](X, obs, [a1, a2, a3], m, _mat(J, "J"), g, beta, gamma)
        return _c.CbfTerms(tuple(_vec(o) if k == 5 else float(o) for k, o in enumerate(out)))

    def cbf_terms_batch(x, v, R, Omega, obstacles, sigma, *, m, J, g, beta, gamma):
        X = np.concatenate([_flat(x, 3, "x"), _flat(v, 3, "v"), _mat(R, "R"), _flat(Omega, 3, "Omega")])
        obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 12)
        sigma = np.asarray(sigma, dtype=float).reshape(-1, 3)
        n = obstacles.shape[0]
        f = fn["cbf_terms"].map(max(n, 1))
        out = f(X, obstacles.T, sigma.T, m, _mat(J, "J"), g, beta, gamma) if n else None
        cols = [np.asarray(o, dtype=float) for o in out] if n else [np.zeros((3 if k == 5 else 1, 0)) for k in range(7)]
        return _c.CbfTerms(tuple(c.T.copy() if k == 5 else c.reshape(-1) for k, c in enumerate(cols)))

    def position_clf(x, v, xd, vd, ad, *, m, k1, eps1):
        out = fn["position_clf"](*[_flat(a, 3, n) for a, n in zip((x, v, xd, vd, ad), "x v xd vd ad".split())],
                                m, k1, eps1)
        return _c.PositionClf((float(out[0]), float(out[1]), _vec(out[2])))

    def position_cbf_batch(x, v, obstacles, *, m, beta, alpha1, alpha2):
        obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 12)
        n = obstacles.shape[0]
        if not n:
            return _c.PositionCbf((np.zeros(0), np.zeros(0), np.zeros((0, 3)), np.zeros(0)))
        f = fn["position_cbf"].map(n)
        out = [np.asarray(o, dtype=float) for o in
               f(_flat(x, 3, "x"), _flat(v, 3, "v"), obstacles.T, m, beta, alpha1, alpha2)]
        return _c.PositionCbf((out[0].reshape(-1), out[1].reshape(-1), out[2].T.copy(), out[3].reshape(-1)))

    def speed_cbf(v, *, m, v_max, alpha):
        out = fn["speed_cbf"](_flat(v, 3, "v"), m, v_max, alpha)
        return _c.SpeedCbf((float(out[0]), _vec(out[1]), float(out[2])))

    def _attitude(name, R, Omega, R_c, Omega_c, Omega_c_dot, J, gain, eps2):
        out = fn[name](_mat(R, "R"), _flat(Omega, 3, "Omega"), _mat(R_c, "R_c"), _flat(Omega_c, 3, "Omega_c"),
                      _flat(Omega_c_dot, 3, "Omega_c_dot"), _mat(J, "J"), gain, eps2)
        return _c.AttitudeClf((float(out[0]), float(out[1]), _vec(out[2]), _vec(out[3]), _vec(out[4])))

    def attitude_clf_eq15(R, Omega, R_c, Omega_c, Omega_c_dot, *, J, K2, eps2):
        return _attitude("attitude_clf_eq15", R, Omega, R_c, Omega_c, Omega_c_dot, J, _mat(K2, "K2"), eps2)

    def attitude_clf_eq3(R, Omega, R_c, Omega_c, Omega_c_dot, *, J, kR, eps2):
        return _attitude("attitude_clf_eq3", R, Omega, R_c, Omega_c, Omega_c_dot, J, kR, eps2)

    def attitude_command(f_star, yaw, *, m, g):
        out = fn["attitude_command"](_flat(f_star, 3, "f_star"), yaw, m, g)
        return _c.AttitudeCommand((float(out[0]), _vec(out[1]).reshape(3, 3)))

    def dynamics_rhs(X, F, M, *, m, J, g):
        return _vec(fn["dynamics_rhs"](_flat(X, 18, "X"), F, _flat(M, 3, "M"), m, _mat(J, "J"), g))

    def rk4_step(X, F, M, dt, *, m, J, g, out=None):
        res = _vec(fn["rk4_step"](_flat(X, 18, "X"), F, _flat(M, 3, "M"), dt, m, _mat(J, "J"), g))
        if out is not None:
            out[:] = res
            return out
        return res

    return types.SimpleNamespace(
        name="casadi", cbf_terms=cbf_terms, cbf_terms_batch=cbf_terms_batch, position_clf=position_clf,
        position_cbf_batch=position_cbf_batch, speed_cbf=speed_cbf,
        attitude_clf_eq15=attitude_clf_eq15, attitude_clf_eq3=attitude_clf_eq3,
        attitude_command=attitude_command, dynamics_rhs=dynamics_rhs, rk4_step=rk4_step,
    )
