"""Ω_c and Ω̇_c of the commanded attitude R_c (the paper is silent; DESIGN §4 "choose").

R_c(t) = [b1c, b3c × b1c, b3c] is built each tick from the position-level QP's virtual force,
which is a (piecewise smooth) function of the state and the reference. The orientation CLF needs
its body rate Ω_c (R_c' = R_c hat(Ω_c)) and Ω̇_c. Three choices, selected by
``Params.attitude.omega_c``:

``"difference"`` (default)
    Ω_raw = log(R_c,prevᵀ R_c)^∨ / Δt, the exact body-frame rate of the SO(3) geodesic between
    successive commands, then a first-order low-pass with time constant τ
    (``attitude.omega_c_tau``, α = Δt / (τ + Δt)); Ω̇_c is the filtered difference of the
    filtered Ω_c. It sees everything that moves R_c, including the feedback part of f* and the
    avoidance manoeuvres, at the cost of a lag τ. It restarts from zero on the first tick, after
    :meth:`reset`, and when Δt ≤ 0 or Δt > ``max_dt`` (a pause or a time jump).

``"flatness"``
    Analytic feed-forward from the reference's differential flatness: R_d(t+τ) is built with the
    same formula as R_c from the reference's Taylor polynomial a + j τ + s τ²/2 and yaw
    ψ + ψ̇ τ + ψ̈ τ²/2, and Ω_d, Ω̇_d follow from the SO(3) logs at τ = ±h (exact to O(h²));
    they are rotated into the R_c frame (Ω_c = R_cᵀ R_d Ω_d). Ignores the feedback part of f*.

``"zero"``
    Ω_c = Ω̇_c = 0: the CLF then regulates R to each R_c as if it were constant.

Measured (controller docs, ``controller.py``): on the §6.2 circle without obstacles the final
error is 1 mm with "difference" or "flatness" and 3 mm with "zero"; through the static field all
three fly alike; "flatness" costs ~2.5x the tick. Default: "difference".
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["so3_log", "CommandRate"]


def so3_log(R):
    """ω with exp(hat(ω)) = R, |ω| ≤ π, for a (3, 3) rotation (numpy array or nested lists)."""
    return np.array(_log_flat(np.asarray(R, dtype=float).ravel().tolist()))


def _log_flat(r):
    """so3_log on a row-major 9-list of floats; returns a 3-list."""
    c = 0.5 * (r[0] + r[4] + r[8] - 1.0)
    c = -1.0 if c < -1.0 else (1.0 if c > 1.0 else c)
    wx, wy, wz = r[7] - r[5], r[2] - r[6], r[3] - r[1]
    if c > 0.999999:  # θ < ~1.4e-3: θ/(2 sin θ) = 1/2 + θ²/12 + O(θ⁴)
        k = 0.5 + (1.0 - c) / 6.0
        return [k * wx, k * wy, k * wz]
    th = math.acos(c)
    if c > -0.99:
        k = th / (2.0 * math.sin(th))
        return [k * wx, k * wy, k * wz]
    # near π: (R + Rᵀ)/2 = c I + (1 − c) n nᵀ gives the axis up to sign; the skew part the sign
    A = np.array(r).reshape(3, 3)
    B = (0.5 * (A + A.T) - c * np.eye(3)) / (1.0 - c)
    i = int(np.argmax(np.diag(B)))
    n = B[:, i] / math.sqrt(max(B[i, i], 1e-300))
    n = n / np.linalg.norm(n)
    if wx * n[0] + wy * n[1] + wz * n[2] < 0.0:
        n = -n
    return [th * n[0], th * n[1], th * n[2]]


def _rot_from_thrust(t, yaw):
    """R = [b1, b3 × b1, b3] with b3 = t/|t| and b1 the projection of [cos ψ, sin ψ, 0] (§5)."""
    b3 = t / np.linalg.norm(t)
    b1d = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    w = b1d - (b3 @ b1d) * b3
    b1 = w / np.linalg.norm(w)
    return np.column_stack([b1, np.cross(b3, b1), b3])


class CommandRate:
    """Stateful Ω_c, Ω̇_c estimator; one instance per controller (see the module docstring)."""

    def __init__(self, mode="difference", tau=0.02, g=9.81, max_dt=0.1, h=1e-3):
        if mode not in ("difference", "zero", "flatness"):
            raise ValueError(f"unknown omega_c mode {mode!r}")
        self.mode = mode
        self.tau = float(tau)
        self.g = float(g)
        self.max_dt = float(max_dt)
        self.h = float(h)
        self.reset()

    def reset(self):
        self._t = None
        self._R = None
        self._W = [0.0, 0.0, 0.0]
        self._Wd = [0.0, 0.0, 0.0]
        self._zero = np.zeros(3)

    def update(self, t, R_c, ref=None):
        """(Ω_c, Ω̇_c), each a new (3,) float64 array, for the command R_c issued at time t."""
        if self.mode == "zero":
            return np.zeros(3), np.zeros(3)
        if self.mode == "flatness":
            return self._flatness(R_c, ref)
        tp = self._t
        if tp is None or not (0.0 < t - tp <= self.max_dt):
            self._t, self._R = t, R_c.copy()
            self._W = [0.0, 0.0, 0.0]
            self._Wd = [0.0, 0.0, 0.0]
            return np.zeros(3), np.zeros(3)
        dt = t - tp
        raw = _log_flat((self._R.T @ R_c).ravel().tolist())
        alpha = dt / (self.tau + dt)
        W0, Wd0 = self._W, self._Wd
        W = [W0[i] + alpha * (raw[i] / dt - W0[i]) for i in range(3)]
        Wd = [Wd0[i] + alpha * ((W[i] - W0[i]) / dt - Wd0[i]) for i in range(3)]
        self._t, self._R, self._W, self._Wd = t, R_c.copy(), W, Wd
        return np.array(W), np.array(Wd)

    def _flatness(self, R_c, ref):
        if ref is None:
            return np.zeros(3), np.zeros(3)
        h, g = self.h, self.g
        a, j, s = ref.a, ref.jerk, ref.snap
        e3g = np.array([0.0, 0.0, g])
        Rs = []
        for tau in (-h, 0.0, h):
            t = a + j * tau + 0.5 * s * tau * tau + e3g
            if t @ t < 1e-12:
                return np.zeros(3), np.zeros(3)
            Rs.append(_rot_from_thrust(t, ref.yaw + ref.yaw_rate * tau + 0.5 * ref.yaw_acc * tau * tau))
        Rm, R0, Rp = Rs
        lp = so3_log(R0.T @ Rp)
        lm = so3_log(R0.T @ Rm)
        Wd_d = (lp - lm) / (2.0 * h)
        Wdot_d = (lp + lm) / (h * h)
        C = R_c.T @ R0
        return C @ Wd_d, C @ Wdot_d
