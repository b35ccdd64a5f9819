"""Public kernel API: the generated CBF / CLF / dynamics kernels, compiled or through CasADi.

Two backends evaluate the same symbolic functions (``symbolic/registry.py``):

* ``"compiled"`` (default): the C extension ``quadgen._kernels`` over ``generated/``;
  arguments are validated in C (float64, C-contiguous, exact shapes, finite values, R in SO(3),
  J symmetric positive definite, radius^2 > 0) and errors name the argument.
* ``"casadi"``: ``casadi.Function`` objects built from ``symbolic/`` at first use, for
  debugging and comparison (needs ``pip install quadgen[symbolic]``).

The module-level functions are the backend chosen by the environment variable
``QUADGEN_BACKEND`` (default ``compiled``); ``get_backend(name)`` returns either explicitly.

Signatures (R body-to-world (3, 3); J and K2 a (3, 3) matrix or its (3,) diagonal)::

    cbf_terms(x, v, R, Omega, xo, vo, ao, b, bdot, bddot, *, m, J, g, beta, gamma, a1, a2, a3)
        -> CbfTerms(s, g_hat, g_hat_dot, h, Gamma1, Gamma2 (3,), Gamma3)     eqs. (6), (10), (12)
    cbf_terms_batch(x, v, R, Omega, obstacles (N, 12), sigma (N, 3), *, m, J, g, beta, gamma)
        -> CbfTerms of arrays (N,), Gamma2 (N, 3); obstacle rows [xo, vo, ao, b, bdot, bddot],
           sigma rows [a1, a2, a3] of sigma(s) = -a1 atan(a2 s + a3)
    position_clf(x, v, xd, vd, ad, *, m, k1, eps1) -> PositionClf(V, LfV, LgV (3,))    eq. (14)
    position_cbf_batch(x, v, obstacles (N, 12), *, m, beta, alpha1, alpha2)
        -> PositionCbf(h, h_dot, A (N, 3), c): exponential CBF of m v' = f on
           h0 = |x - x_o|^2 - beta b, row A . f + c >= 0 (symbolic/position_barrier.py)
    speed_cbf(v, *, m, v_max, alpha) -> SpeedCbf(h, A (3,), c): h_v = v_max^2 - |v|^2
    attitude_clf_eq15(R, Omega, R_c, Omega_c, Omega_c_dot, *, J, K2, eps2)           eq. (15)
    attitude_clf_eq3(R, Omega, R_c, Omega_c, Omega_c_dot, *, J, kR, eps2)            eq. (3)
        -> AttitudeClf(V, LfV, LgV (3,), e_R (3,), e_Omega (3,)),  V' = LfV + LgV . M
    attitude_command(f_star, yaw, *, m, g) -> AttitudeCommand(F_c, R_c (3, 3))        §5
    dynamics_rhs(X, F, M, *, m, J, g) -> X_dot (18,)                                  eq. (5)
    rk4_step(X, F, M, dt, *, m, J, g, out=None) -> X_next (18,)   one RK4 step, R re-orthonormalised

Flat state ``X = [x, v, R.reshape(9) (row-major), Omega]``.
"""
import os
import types

import numpy as np

from . import _kernels as _c

CbfTerms = _c.CbfTerms
PositionClf = _c.PositionClf
AttitudeClf = _c.AttitudeClf
AttitudeCommand = _c.AttitudeCommand
PositionCbf = _c.PositionCbf
SpeedCbf = _c.SpeedCbf

NAMES = (
    "cbf_terms", "cbf_terms_batch", "position_clf", "position_cbf_batch", "speed_cbf", "attitude_clf_eq15", "attitude_clf_eq3",
    "attitude_command", "dynamics_rhs", "rk4_step",
)
BACKENDS = ("compiled", "casadi")


def pack_state(x, v, R, Omega):
    """Flat 18-vector X = [x, v, R row-major, Omega] as float64."""
    return np.concatenate([np.ravel(x), np.ravel(v), np.ravel(R), np.ravel(Omega)]).astype(float)


def unpack_state(X):
    """(x, v, R (3, 3), Omega) views of a flat state."""
    X = np.asarray(X, dtype=float)
    return X[0:3], X[3:6], X[6:15].reshape(3, 3), X[15:18]


def _compiled():
    return types.SimpleNamespace(name="compiled", **{n: getattr(_c, n) for n in NAMES})


_BACKEND_CACHE = {}


def get_backend(name="compiled"):
    """Namespace with the kernel functions of backend ``name`` ('compiled' or 'casadi')."""
    if name not in BACKENDS:
        raise ValueError(f"unknown kernel backend {name!r}; choose one of {BACKENDS}")
    if name not in _BACKEND_CACHE:
        if name == "compiled":
            _BACKEND_CACHE[name] = _compiled()
        else:
            from . import casadi_backend

            _BACKEND_CACHE[name] = casadi_backend.backend()
    return _BACKEND_CACHE[name]


def _select():
    name = os.environ.get("QUADGEN_BACKEND", "compiled")
    return get_backend(name)


_active = _select()
cbf_terms = _active.cbf_terms
cbf_terms_batch = _active.cbf_terms_batch
position_clf = _active.position_clf
position_cbf_batch = _active.position_cbf_batch
speed_cbf = _active.speed_cbf
attitude_clf_eq15 = _active.attitude_clf_eq15
attitude_clf_eq3 = _active.attitude_clf_eq3
attitude_command = _active.attitude_command
dynamics_rhs = _active.dynamics_rhs
rk4_step = _active.rk4_step
