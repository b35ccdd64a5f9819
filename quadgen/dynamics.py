"""Integration of the quadrotor dynamics (paper eq. 5) with zero-order-hold control.

Plant integrator (the hot loop)
    :class:`Plant` advances the flat state ``X = [x, v, R row-major, Ω]`` over one control
    period with the inputs held constant (ZOH), in ``substeps`` classical RK4 steps of the
    generated ``rk4_step`` kernel (:mod:`quadgen.kernels`). After every RK4 step the kernel
    re-orthonormalises R with Newton–Schulz iterations ``R ← R (3I − RᵀR)/2``, so R stays on
    SO(3) to round-off (‖RᵀR − I‖ ~ 1e-15 after 10⁵ steps, see tests/test_dynamics.py) while the
    integrator keeps RK4's fourth order: the projection moves R by O(‖RᵀR − I‖) = O(dt⁵).

    Choice: RK4 + projection rather than a Lie-group integrator (RKMK / Crouch–Grossman): with a
    1 kHz control rate the local error is ~1e-13 m per step; the kernel is one C call of ~0.4 µs
    and needs no exponential map. Accuracy is checked against the adaptive reference below.

Reference integrator (tests, validation)
    :func:`integrate_reference` integrates the same closed loop with scipy's adaptive DOP853 at
    tight tolerances, restarting at every control tick (the ZOH input jumps there), with R
    integrated in R⁹ (no projection; its drift from SO(3) stays at the tolerance level).
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from . import kernels

GRAVITY = 9.81


def _as_J(J):
    J = np.asarray(J, dtype=float)
    if J.shape == (3,):
        J = np.diag(J)
    if J.shape != (3, 3):
        raise ValueError(f"J must be (3,) or (3, 3), got {J.shape}")
    return np.ascontiguousarray(J)


def flat_state(x, v=(0.0, 0.0, 0.0), R=None, Omega=(0.0, 0.0, 0.0)):
    """Flat (18,) state from its parts (R defaults to I)."""
    R = np.eye(3) if R is None else np.asarray(R, dtype=float)
    return kernels.pack_state(x, v, R, Omega)


def rhs_numpy(X, F, M, *, m, J, g=GRAVITY):
    """Independent numpy form of eq. (5) (for tests and the reference integrator)."""
    J = _as_J(J)
    v = X[3:6]
    R = X[6:15].reshape(3, 3)
    W = X[15:18]
    Wh = np.array([[0.0, -W[2], W[1]], [W[2], 0.0, -W[0]], [-W[1], W[0], 0.0]])
    out = np.empty(18)
    out[0:3] = v
    out[3:6] = F / m * R[:, 2] - np.array([0.0, 0.0, g])
    out[6:15] = (R @ Wh).reshape(9)
    out[15:18] = np.linalg.solve(J, np.asarray(M, dtype=float) - np.cross(W, J @ W))
    return out


class Plant:
    """Eq. (5) advanced by ZOH control periods of ``dt`` seconds in ``substeps`` RK4 steps.

    ``advance(X, F, M, positions=None)`` updates X in place (a float64 C-contiguous (18,)
    array) and, if ``positions`` ((substeps, 3) buffer) is given, writes the vehicle position
    after every sub-step into it, so clearance can be measured at every plant step.
    """

    def __init__(self, *, m, J, g=GRAVITY, dt=1e-3, substeps=1):
        if dt <= 0.0 or int(substeps) < 1:
            raise ValueError(f"need dt > 0 and substeps >= 1, got dt={dt}, substeps={substeps}")
        self.m = float(m)
        self.J = _as_J(J)
        self.g = float(g)
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.h = self.dt / self.substeps
        self._M = np.zeros(3)
        self._step = kernels.rk4_step

    def advance(self, X, F, M, positions=None):
        """One control period with (F, M) held; X updated in place and returned."""
        Mb = self._M
        Mb[0] = M[0]
        Mb[1] = M[1]
        Mb[2] = M[2]
        F = float(F)
        step, h, m, J, g = self._step, self.h, self.m, self.J, self.g
        if positions is None:
            for _ in range(self.substeps):
                step(X, F, Mb, h, m=m, J=J, g=g, out=X)
        else:
            for i in range(self.substeps):
                step(X, F, Mb, h, m=m, J=J, g=g, out=X)
                positions[i] = X[0:3]
        return X

    def rhs(self, X, F, M):
        """X' of eq. (5) (generated kernel)."""
        return kernels.dynamics_rhs(np.ascontiguousarray(X, dtype=float), float(F),
                                    np.ascontiguousarray(M, dtype=float), m=self.m, J=self.J, g=self.g)


def simulate_fixed(plant, X0, policy, n_ticks):
    """Closed loop with ``plant``: at tick k (t = k·dt) ``F, M = policy(t, X)``; returns the
    (n_ticks + 1, 18) states at the ticks."""
    X = np.array(X0, dtype=float)
    out = np.empty((n_ticks + 1, 18))
    out[0] = X
    for k in range(n_ticks):
        F, M = policy(k * plant.dt, X.copy())
        plant.advance(X, F, M)
        out[k + 1] = X
    return out


def integrate_reference(X0, policy, n_ticks, *, m, J, g=GRAVITY, dt=1e-3, rtol=1e-11, atol=1e-13,
                        method="DOP853"):
    """Adaptive-step reference of the same ZOH closed loop: ``F, M = policy(t_k, X(t_k))``
    then scipy ``solve_ivp`` over ``[t_k, t_k + dt]`` with the inputs held. Returns the
    (n_ticks + 1, 18) states at the ticks."""
    J = _as_J(J)
    X = np.array(X0, dtype=float)
    out = np.empty((n_ticks + 1, 18))
    out[0] = X
    for k in range(n_ticks):
        t = k * dt
        F, M = policy(t, X.copy())
        F = float(F)
        M = np.array(M, dtype=float)
        sol = solve_ivp(lambda _t, y: rhs_numpy(y, F, M, m=m, J=J, g=g), (0.0, dt), X,
                        method=method, rtol=rtol, atol=atol, first_step=dt)  # autonomous: local time
        if not sol.success:
            raise RuntimeError(f"reference integrator failed at t={t}: {sol.message}")
        X = sol.y[:, -1].copy()
        out[k + 1] = X
    return out


def orthogonality_error(X):
    """‖RᵀR − I‖_F of a flat state (or an (N, 18) array of them, returns (N,))."""
    X = np.asarray(X, dtype=float)
    R = X[..., 6:15].reshape(X.shape[:-1] + (3, 3))
    E = np.swapaxes(R, -1, -2) @ R - np.eye(3)
    return np.sqrt((E ** 2).sum(axis=(-1, -2)))


def energy(X, *, m, J, g=GRAVITY):
    """Total mechanical energy ½ m‖v‖² + m g z + ½ ΩᵀJΩ (conserved when F = 0, M = 0)."""
    J = _as_J(J)
    X = np.asarray(X, dtype=float)
    v = X[..., 3:6]
    W = X[..., 15:18]
    return 0.5 * m * (v * v).sum(-1) + m * g * X[..., 2] + 0.5 * np.einsum("...i,ij,...j->...", W, J, W)


def angular_momentum_world(X, *, J):
    """World-frame angular momentum R J Ω (conserved when M = 0)."""
    J = _as_J(J)
    X = np.asarray(X, dtype=float)
    R = X[..., 6:15].reshape(X.shape[:-1] + (3, 3))
    return np.einsum("...ij,...j->...i", R, X[..., 15:18] @ J.T)
