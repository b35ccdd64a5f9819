"""``quadgen verify``: every kernel against finite differences along the true flow, the
independent numpy closed form (``quadgen.closed_form``) and the CasADi backend.

The checks are reusable (the tests call them with fewer states):

* :func:`random_cases` draws N random states with hard cases mixed in (s ~ 0, r parallel to
  R e3 so Gamma2 = 0, Omega = 0, hover, large rates, near and far obstacles, moving obstacles with
  a_o != 0, radius^2 b changing with b_dot, b_ddot != 0, R_c = R, near-antipodal R_c, ...).
* :func:`flow_quad` / :func:`flow_attitude` integrate the extended system (eq. 5 with fixed F, M;
  obstacles x_o' = v_o, v_o' = a_o, b' = b_dot, b_dot' = b_ddot; R_c' = R_c hat(Omega_c),
  Omega_c' = Omega_c_dot) with RK4 substeps of at most ``DT_MAX`` = 5e-5 s (its error in a
  central difference is <= 6e-10 absolute on the stiffest random case, |Omega| = 14 rad/s with
  a 1:8 inertia ratio, and ~1e-16 relative at the steps h <= DT_MAX where every case finds its
  best step); the obstacle, reference and virtual double integrator motions are exact.
* :func:`fd_checks` differentiates each kernel's own outputs along that flow by central
  differences over a grid of steps h and compares with the kernel's derivative outputs
  (ds/dt vs s', dg_hat/dt vs g_hat_dot, dh/dt vs Gamma1 F + Gamma2.M + Gamma3, dV/dt vs
  LfV + LgV.f or LfV + LgV.M, dX/dt vs dynamics_rhs); rk4_step against a fine integration.
* :func:`closed_form_checks`, :func:`property_checks`, :func:`backend_checks`.

Error measures. For each case, ``abs`` is the 2-norm of the difference and
``rel = abs / max(|ref|, 1e-3 median_cases |ref|)``: plain relative error, with a floor for
values that are (by construction, e.g. s = 0, Gamma2 = 0, e_R = 0) tiny against the typical size
of that quantity. Finite differences use a 1e-2 floor instead: their rounding error scales
with the size of the differentiated value over h, not with its derivative, so a derivative
that happens to be ~0 cannot be resolved relatively. For finite differences, every case is taken at its own best step h (the
"best h" column is the median of those); the table reports the worst case over all cases and
the slope of log(worst error over cases) against log h
fitted over the asymptotic truncation-dominated steps (h >= the best step, error >= 30x the
best and <= 1e-2): a
correct derivative gives slope 2 for central differences. For rk4_step the slope is the order of
the local error in dt (5 for a correct RK4).
"""
import math
import time
import types

import numpy as np

from . import closed_form as cf
from . import kernels as _kernels

E3 = np.array([0.0, 0.0, 1.0])
DT_MAX = 5e-5                         # reference RK4 substep
H_GRID = 5e-3 * 2.0 ** -np.arange(0, 17)   # central-difference steps, 5e-3 ... 7.6e-8
DT_GRID = 1e-2 * 2.0 ** -np.arange(0, 4)   # rk4_step order check, 1e-2 ... 1.25e-3
REL_FLOOR = 1e-3                     # closed form and backends
FD_REL_FLOOR = 1e-2                  # finite differences (see module doc)

FD_TOL = 1e-6
FD_SLOPE = (1.8, 2.2)
RK4_ORDER = (4.5, 5.6)
RK4_TOL = 1e-6                       # local error at the smallest dt, relative to |X|
CF_TOL = 1e-10
BACKEND_TOL = 1e-12
PROP_TOL = 1e-12

KINDS = ("near", "far", "s0", "parallel", "generic")


# ---- random states -----------------------------------------------------------------------------

def random_rotations(rng, n):
    """n rotations, uniform on SO(3) (unit quaternions from a Gaussian)."""
    qv = rng.normal(size=(n, 4))
    qv /= np.linalg.norm(qv, axis=1, keepdims=True)
    w, x, y, z = qv.T
    R = np.empty((n, 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - z * w)
    R[:, 0, 2] = 2 * (x * z + y * w)
    R[:, 1, 0] = 2 * (x * y + z * w)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - x * w)
    R[:, 2, 0] = 2 * (x * z - y * w)
    R[:, 2, 1] = 2 * (y * z + x * w)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def _axis_angle(axis, angle):
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    K = cf.hat(axis)
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def _random_spd(rng, n, lo, hi):
    """SPD matrices Q diag(d) Q^T, d in [lo, hi]; every other one diagonal; exactly symmetric."""
    d = rng.uniform(lo, hi, (n, 3))
    Q = random_rotations(rng, n)
    Q[::2] = np.eye(3)
    A = Q @ (d[:, :, None] * np.swapaxes(Q, 1, 2))
    return 0.5 * (A + np.swapaxes(A, 1, 2))


def _unit(rng, n):
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def random_cases(n, seed=0, n_obstacles=5):
    """N random states with every kernel's inputs; hard cases are mixed in deterministically.

    State flavours (index mod 10): 0 Omega = 0; 1 hover (R = I, Omega = 0); 2 large rates;
    3 paper vehicle (m = 0.52, J = diag(2.32, 2.32, 7.60) 1e-3), R_c = R; 4 random g and R_c close
    to a half turn away; 5 Omega_c = Omega_c_dot = 0; 6 f* = 0; 7 strongly tilted f*.
    Obstacle slot k has kind KINDS[k % 5]: near (|r| in [1, 1.6] sqrt(beta b)), far
    (|r| in [5, 20] m, beyond the 2 m sensing range), s0 (r orthogonal to R e3 up to 1e-9), parallel (r = +-|r| R e3, Gamma2 = 0),
    generic; three in four move (v_o, a_o != 0) and three in five change size (b_dot, b_ddot != 0).
    """
    rng = np.random.default_rng(seed)
    K = n_obstacles
    fl = np.arange(n) % 10
    c = types.SimpleNamespace(n=n, n_obstacles=K, seed=seed, flavour=fl)
    c.R = random_rotations(rng, n)
    c.x = rng.uniform(-5, 5, (n, 3))
    c.v = rng.normal(0, 2, (n, 3))
    c.Omega = rng.normal(0, 2, (n, 3))
    c.Omega[fl == 0] = 0.0
    c.R[fl == 1] = np.eye(3)
    c.Omega[fl == 1] = 0.0
    c.Omega[fl == 2] *= 2.5
    c.m = rng.uniform(0.3, 2.0, n)
    c.J = _random_spd(rng, n, 1e-3, 1e-2)
    c.m[fl == 3] = 0.52
    c.J[fl == 3] = np.diag([2.32e-3, 2.32e-3, 7.60e-3])
    c.g = np.full(n, 9.81)
    c.g[fl == 4] = rng.uniform(1.0, 20.0, np.count_nonzero(fl == 4))
    c.beta = rng.uniform(1.1, 3.0, n)
    c.gamma = rng.uniform(0.2, 5.0, n)
    c.F = rng.uniform(0.0, 30.0, n)
    c.M = rng.uniform(-0.038, 0.038, (n, 3))

    # obstacles (n, K, 12) and sigma parameters (n, K, 3)
    q = c.R[:, :, 2]
    obs = np.zeros((n, K, 12))
    sig = np.zeros((n, K, 3))
    for k in range(K):
        kind = KINDS[k % len(KINDS)]
        rho = rng.uniform(0.25, 1.0, n)
        b = rho * rho
        base = np.sqrt(c.beta * b)
        if kind == "near":
            r = _unit(rng, n) * (rng.uniform(1.0, 1.6, n) * base)[:, None]
        elif kind == "far":
            r = _unit(rng, n) * rng.uniform(5.0, 20.0, n)[:, None]
        elif kind == "s0":
            u = _unit(rng, n)
            u -= np.sum(u * q, 1)[:, None] * q
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            d = rng.uniform(1.0, 3.0, n) * base
            r = d[:, None] * (u + 1e-9 * rng.normal(size=n)[:, None] * q)
        elif kind == "parallel":
            sign = np.where(rng.uniform(size=n) < 0.5, -1.0, 1.0)
            r = (sign * rng.uniform(1.0, 3.0, n) * base)[:, None] * q
        else:
            r = _unit(rng, n) * rng.uniform(0.5, 8.0, n)[:, None]
        moving = rng.uniform(size=n) < 0.75
        growing = rng.uniform(size=n) < 0.6
        obs[:, k, 0:3] = c.x - r
        obs[:, k, 3:6] = moving[:, None] * rng.normal(0, 1.5, (n, 3))
        obs[:, k, 6:9] = moving[:, None] * rng.normal(0, 1.0, (n, 3))
        obs[:, k, 9] = b
        obs[:, k, 10] = growing * rng.uniform(-0.3, 0.3, n) * b
        obs[:, k, 11] = growing * rng.uniform(-1.0, 1.0, n) * b
        kappa = rng.uniform(0.3, 0.95, n)
        sig[:, k, 0] = kappa * (c.beta - 1.0) * b * 2.0 / np.pi
        sig[:, k, 1] = rng.uniform(0.5, 5.0, n)
        sig[:, k, 2] = rng.uniform(-1.0, 1.0, n)
    c.obstacles, c.sigma = obs, sig

    # position CLF on the virtual system m v' = f
    c.xd = c.x + rng.normal(0, 1, (n, 3))
    c.vd = rng.normal(0, 1, (n, 3))
    c.ad = rng.normal(0, 2, (n, 3))
    c.f = rng.normal(0, 3, (n, 3)) + (c.m * c.g)[:, None] * E3
    c.k1 = rng.uniform(0.5, 10.0, n)
    c.eps1 = rng.uniform(0.0, 0.9, n) * np.sqrt(c.k1 * c.m)

    # attitude CLFs
    c.R_c = random_rotations(rng, n)
    c.R_c[fl == 3] = c.R[fl == 3]
    i4 = fl == 4
    c.R_c[i4] = c.R[i4] @ _axis_angle(_unit(rng, np.count_nonzero(i4)),
                                      np.pi - rng.uniform(1e-3, 1e-1, np.count_nonzero(i4)))
    c.Omega_c = rng.normal(0, 1.5, (n, 3))
    c.Omega_c_dot = rng.normal(0, 2.0, (n, 3))
    c.Omega_c[fl == 5] = 0.0
    c.Omega_c_dot[fl == 5] = 0.0
    c.K2 = _random_spd(rng, n, 1e-3, 5e-2)
    c.kR = rng.uniform(0.05, 5.0, n)
    c.eps2 = rng.uniform(0.0, 0.1, n) * 1e-2

    # attitude command
    c.f_star = rng.normal(0, 3, (n, 3))
    c.f_star[:, 2] = np.maximum(c.f_star[:, 2], -0.8 * c.m * c.g)
    c.f_star[fl == 6] = 0.0
    i7 = fl == 7
    c.f_star[i7, :2] = rng.normal(0, 30, (np.count_nonzero(i7), 2))
    c.yaw = rng.uniform(-np.pi, np.pi, n)
    c.yaw[fl == 6] = 0.0

    # position-level barriers (separate stream: the draws above are unchanged)
    r2 = np.random.default_rng(seed + 7919)
    c.beta_p = r2.uniform(1.05, 3.0, n)
    c.alpha1 = r2.uniform(0.1, 10.0, n)
    c.alpha2 = r2.uniform(0.1, 10.0, n)
    c.v_max = r2.uniform(0.2, 5.0, n)
    c.alpha_v = r2.uniform(0.1, 20.0, n)
    return c


def cbf_params(c, i):
    return dict(m=float(c.m[i]), J=c.J[i], g=float(c.g[i]), beta=float(c.beta[i]), gamma=float(c.gamma[i]))


def state_flat(c):
    return np.concatenate([c.x, c.v, c.R.reshape(-1, 9), c.Omega], 1)


# ---- accurate flows ----------------------------------------------------------------------------

def _rk4(field, y, t, dt_max=DT_MAX):
    """Integrate y' = field(y) (vectorised over rows) from 0 to t (either sign) with RK4."""
    steps = max(1, int(math.ceil(abs(t) / dt_max)))
    dt = t / steps
    for _ in range(steps):
        k1 = field(y)
        k2 = field(y + 0.5 * dt * k1)
        k3 = field(y + 0.5 * dt * k2)
        k4 = field(y + dt * k3)
        y = y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return y


def _quad_field(F, M, m, J, Jinv, g):
    def field(y):
        v = y[:, 3:6]
        R = y[:, 6:15].reshape(-1, 3, 3)
        W = y[:, 15:18]
        vdot = (F / m)[:, None] * R[:, :, 2] - g[:, None] * E3
        Rdot = R @ cf.hat(W)
        Wdot = cf.mv(Jinv, M - np.cross(W, cf.mv(J, W)))
        return np.concatenate([v, vdot, Rdot.reshape(-1, 9), Wdot], 1)
    return field


def flow_quad(c, t, F=None, M=None, dt_max=DT_MAX):
    """Flat quadrotor states (n, 18) after time t of eq. (5) with fixed F, M (default c.F, c.M)."""
    F = c.F if F is None else F
    M = c.M if M is None else M
    field = _quad_field(F, M, c.m, c.J, np.linalg.inv(c.J), c.g)
    return _rk4(field, state_flat(c), t, dt_max)


def flow_obstacles(c, t):
    """Obstacle rows (n, K, 12) after time t (x_o, v_o, b, b_dot exact under constant a_o, b_ddot)."""
    o = c.obstacles.copy()
    vo, ao = c.obstacles[..., 3:6], c.obstacles[..., 6:9]
    o[..., 0:3] += vo * t + 0.5 * ao * t * t
    o[..., 3:6] += ao * t
    b, bd, bdd = c.obstacles[..., 9], c.obstacles[..., 10], c.obstacles[..., 11]
    o[..., 9] = b + bd * t + 0.5 * bdd * t * t
    o[..., 10] = bd + bdd * t
    return o


def flow_attitude(c, t, dt_max=DT_MAX):
    """(R, Omega, R_c, Omega_c) after time t: R' = R hat(Omega), J Omega' = M - Omega x J Omega,
    R_c' = R_c hat(Omega_c), Omega_c' = Omega_c_dot (M and Omega_c_dot fixed)."""
    J, Jinv, M, Wcd = c.J, np.linalg.inv(c.J), c.M, c.Omega_c_dot

    def field(y):
        R, W = y[:, 0:9].reshape(-1, 3, 3), y[:, 9:12]
        Rc, Wc = y[:, 12:21].reshape(-1, 3, 3), y[:, 21:24]
        return np.concatenate([(R @ cf.hat(W)).reshape(-1, 9), cf.mv(Jinv, M - np.cross(W, cf.mv(J, W))),
                               (Rc @ cf.hat(Wc)).reshape(-1, 9), Wcd], 1)

    y0 = np.concatenate([c.R.reshape(-1, 9), c.Omega, c.R_c.reshape(-1, 9), c.Omega_c], 1)
    y = _rk4(field, y0, t, dt_max)
    return y[:, 0:9].reshape(-1, 3, 3), y[:, 9:12], y[:, 12:21].reshape(-1, 3, 3), y[:, 21:24]


def flow_position(c, t):
    """(x, v, x_d, v_d) after time t of m v' = f, x_d'' = a_d (exact)."""
    acc = c.f / c.m[:, None]
    return (c.x + c.v * t + 0.5 * acc * t * t, c.v + acc * t,
            c.xd + c.vd * t + 0.5 * c.ad * t * t, c.vd + c.ad * t)


# ---- error measures ----------------------------------------------------------------------------

def _norms(a, case_ndim):
    a = np.asarray(a, dtype=float)
    a = a.reshape(a.shape[:case_ndim] + (-1,))
    return np.sqrt(np.sum(a * a, axis=-1))


def errors(value, ref, case_ndim=1, floor=REL_FLOOR):
    """Per-case (abs, rel) of value vs ref; rel floored at floor x median |ref| (module doc)."""
    ref = np.asarray(ref, dtype=float)
    ab = _norms(np.asarray(value, dtype=float) - ref, case_ndim)
    nr = _norms(ref, case_ndim)
    floor = floor * np.median(nr) if nr.size else 0.0
    den = np.maximum(nr, floor)
    den = np.where(den > 0, den, 1.0)
    return ab.ravel(), (ab / den).ravel()


class Check:
    """One row of the verify table."""

    def __init__(self, kernel, check, max_abs, max_rel, tol, slope=None, slope_range=None, step=None, note=""):
        self.kernel, self.check = kernel, check
        self.max_abs, self.max_rel, self.tol = float(max_abs), float(max_rel), tol
        self.slope, self.slope_range, self.step, self.note = slope, slope_range, step, note

    @property
    def passed(self):
        ok = np.isfinite(self.max_rel) and self.max_rel <= self.tol
        if self.slope_range is not None:
            lo, hi = self.slope_range
            ok = ok and self.slope is not None and np.isfinite(self.slope) and lo <= self.slope <= hi
        return bool(ok)

    def row(self):
        slope = "-" if self.slope is None else f"{self.slope:.2f}"
        step = "-" if self.step is None else f"{self.step:.1e}"
        return (self.kernel, self.check, f"{self.max_abs:.2e}", f"{self.max_rel:.2e}", slope, step,
                "PASS" if self.passed else "FAIL")

    def __repr__(self):
        return "Check(%s)" % ", ".join(self.row())


def fit_slope(hs, err, min_ratio=30.0, max_err=1e-2):
    """Slope of log err vs log h over the asymptotic, truncation-dominated steps: h >= the best
    step, err >= min_ratio x the best error (rounding negligible), err <= max_err (leading term)."""
    hs, err = np.asarray(hs, dtype=float), np.asarray(err, dtype=float)
    ib = int(np.argmin(err))
    sel = (hs >= hs[ib]) & (err >= min_ratio * err[ib]) & (err <= max_err) & (err > 0)
    if np.count_nonzero(sel) < 3:
        return float("nan")
    return float(np.polyfit(np.log(hs[sel]), np.log(err[sel]), 1)[0])


def fd_summary(kernel, check, hs, abs_by_h, rel_by_h, tol=FD_TOL, slope_range=FD_SLOPE):
    """Check row from per-step arrays of per-case errors (rows: h).

    Each case is judged at its own best step (no finite difference can come closer to a wrong
    derivative than the error itself, so this still exposes any discrepancy above the rounding
    floor); the row reports the worst case, the median best step and the slope of the worst-case
    error curve.
    """
    rel = np.array(rel_by_h)
    ab = np.array(abs_by_h)
    ib = np.argmin(rel, axis=0)
    cases = np.arange(rel.shape[1])
    worst = int(np.argmax(rel[ib, cases]))
    slope = fit_slope(hs, rel.max(axis=1))
    return Check(kernel, check, ab[ib, cases].max(), rel[ib[worst], worst], tol, slope, slope_range,
                 step=float(np.median(np.asarray(hs)[ib])))


# ---- kernel evaluation over all cases ----------------------------------------------------------

def _eval_cbf_batch(be, c, X, obstacles):
    """Kernel outputs (n, K) (Gamma2 (n, K, 3)) of cbf_terms_batch on states X (n, 18)."""
    n, K = c.n, c.n_obstacles
    out = {k: np.empty((n, K)) for k in ("s", "g_hat", "g_hat_dot", "h", "Gamma1", "Gamma3")}
    out["Gamma2"] = np.empty((n, K, 3))
    fn = be.cbf_terms_batch
    for i in range(n):
        Xi = X[i]
        t = fn(Xi[0:3].copy(), Xi[3:6].copy(), Xi[6:15].reshape(3, 3).copy(), Xi[15:18].copy(),
               np.ascontiguousarray(obstacles[i]), np.ascontiguousarray(c.sigma[i]), m=float(c.m[i]),
               J=c.J[i], g=float(c.g[i]), beta=float(c.beta[i]), gamma=float(c.gamma[i]))
        for k in out:
            out[k][i] = getattr(t, k)
    return out


def _eval_cbf_single(be, c, X, obstacles, slots=None):
    """Kernel outputs of cbf_terms, one call per (state, obstacle slot)."""
    n = c.n
    slots = range(c.n_obstacles) if slots is None else slots
    K = len(slots)
    out = {k: np.empty((n, K)) for k in ("s", "g_hat", "g_hat_dot", "h", "Gamma1", "Gamma3")}
    out["Gamma2"] = np.empty((n, K, 3))
    fn = be.cbf_terms
    for i in range(n):
        Xi = X[i]
        x, v, R, W = Xi[0:3].copy(), Xi[3:6].copy(), Xi[6:15].reshape(3, 3).copy(), Xi[15:18].copy()
        for j, k in enumerate(slots):
            o, s = obstacles[i, k], c.sigma[i, k]
            t = fn(x, v, R, W, o[0:3].copy(), o[3:6].copy(), o[6:9].copy(), float(o[9]), float(o[10]),
                   float(o[11]), m=float(c.m[i]), J=c.J[i], g=float(c.g[i]), beta=float(c.beta[i]),
                   gamma=float(c.gamma[i]), a1=float(s[0]), a2=float(s[1]), a3=float(s[2]))
            for key in out:
                out[key][i, j] = getattr(t, key)
    return out


def _eval_position(be, c, x, v, xd, vd):
    out = types.SimpleNamespace(V=np.empty(c.n), LfV=np.empty(c.n), LgV=np.empty((c.n, 3)))
    for i in range(c.n):
        p = be.position_clf(x[i], v[i], xd[i], vd[i], c.ad[i], m=float(c.m[i]), k1=float(c.k1[i]),
                            eps1=float(c.eps1[i]))
        out.V[i], out.LfV[i], out.LgV[i] = p.V, p.LfV, p.LgV
    return out


def _eval_position_cbf(be, c, x, v, obstacles):
    """position_cbf_batch outputs (n, K) (A (n, K, 3)) at positions/velocities x, v (n, 3)."""
    n, K = c.n, c.n_obstacles
    out = dict(h=np.empty((n, K)), h_dot=np.empty((n, K)), A=np.empty((n, K, 3)), c=np.empty((n, K)))
    for i in range(n):
        t = be.position_cbf_batch(np.ascontiguousarray(x[i]), np.ascontiguousarray(v[i]),
                                  np.ascontiguousarray(obstacles[i]), m=float(c.m[i]), beta=float(c.beta_p[i]),
                                  alpha1=float(c.alpha1[i]), alpha2=float(c.alpha2[i]))
        for k in out:
            out[k][i] = getattr(t, k)
    return out


def _eval_speed_cbf(be, c, v):
    out = dict(h=np.empty(c.n), A=np.empty((c.n, 3)), c=np.empty(c.n))
    for i in range(c.n):
        t = be.speed_cbf(np.ascontiguousarray(v[i]), m=float(c.m[i]), v_max=float(c.v_max[i]),
                         alpha=float(c.alpha_v[i]))
        out["h"][i], out["A"][i], out["c"][i] = t.h, t.A, t.c
    return out


def _flow_virtual(c, t):
    """(x, v, obstacles) after time t of m v' = f (f = c.f fixed) and the obstacle flow."""
    x, v, _, _ = flow_position(c, t)
    return x, v, flow_obstacles(c, t)


def _eval_attitude(be, name, c, R, W, Rc, Wc):
    n = c.n
    out = types.SimpleNamespace(V=np.empty(n), LfV=np.empty(n), LgV=np.empty((n, 3)),
                                e_R=np.empty((n, 3)), e_Omega=np.empty((n, 3)))
    fn = getattr(be, name)
    for i in range(n):
        gain = dict(K2=c.K2[i]) if name.endswith("eq15") else dict(kR=float(c.kR[i]))
        a = fn(np.ascontiguousarray(R[i]), np.ascontiguousarray(W[i]), np.ascontiguousarray(Rc[i]),
               np.ascontiguousarray(Wc[i]), c.Omega_c_dot[i], J=c.J[i], eps2=float(c.eps2[i]), **gain)
        out.V[i], out.LfV[i], out.LgV[i], out.e_R[i], out.e_Omega[i] = a.V, a.LfV, a.LgV, a.e_R, a.e_Omega
    return out


def _eval_rhs(be, c, X):
    return np.array([be.dynamics_rhs(np.ascontiguousarray(X[i]), float(c.F[i]), c.M[i], m=float(c.m[i]),
                                     J=c.J[i], g=float(c.g[i])) for i in range(c.n)])


def _eval_rk4(be, c, X, dt):
    return np.array([be.rk4_step(np.ascontiguousarray(X[i]), float(c.F[i]), c.M[i], float(dt),
                                 m=float(c.m[i]), J=c.J[i], g=float(c.g[i])) for i in range(c.n)])


def _eval_command(be, c):
    Fc, Rc = np.empty(c.n), np.empty((c.n, 3, 3))
    for i in range(c.n):
        a = be.attitude_command(c.f_star[i], float(c.yaw[i]), m=float(c.m[i]), g=float(c.g[i]))
        Fc[i], Rc[i] = a.F_c, a.R_c
    return Fc, Rc


# ---- finite differences along the flow ---------------------------------------------------------

def _central(value_at, hs):
    """Central differences (v(h) - v(-h)) / 2h for every h (values are dicts or arrays)."""
    out = []
    for h in hs:
        plus, minus = value_at(h), value_at(-h)
        if isinstance(plus, dict):
            out.append({k: (plus[k] - minus[k]) / (2 * h) for k in plus})
        else:
            out.append((plus - minus) / (2 * h))
    return out


def fd_checks(c, be=None, hs=H_GRID, dt_grid=DT_GRID, single=True):
    """Finite-difference rows for every kernel with a derivative output (see module doc)."""
    be = be or _kernels.get_backend("compiled")
    rows = []

    # -- CBF (batched and single entry points)
    X0 = state_flat(c)
    ref = cf.cbf_terms_batch(c.x, c.v, c.R, c.Omega, c.obstacles, c.sigma, m=c.m, J=c.J, g=c.g,
                             beta=c.beta, gamma=c.gamma)
    evals = [("cbf_terms_batch", _eval_cbf_batch)]
    if single:
        evals.append(("cbf_terms", _eval_cbf_single))
    for kname, ev in evals:
        k0 = ev(be, c, X0, c.obstacles)
        hdot = k0["Gamma1"] * c.F[:, None] + np.einsum("nki,ni->nk", k0["Gamma2"], c.M) + k0["Gamma3"]
        d = _central(lambda t: ev(be, c, flow_quad(c, t), flow_obstacles(c, t)), hs)
        for check, key, target in (("ds/dt = s' (eq. 10)", "s", ref.s_dot),
                                   ("dg_hat/dt = g_hat_dot", "g_hat", k0["g_hat_dot"]),
                                   ("dh/dt = G1 F + G2.M + G3", "h", hdot)):
            ers = [errors(di[key], target, 2, FD_REL_FLOOR) for di in d]
            rows.append(fd_summary(kname, "FD " + check, hs, [e[0] for e in ers], [e[1] for e in ers]))
        if kname == "cbf_terms_batch":  # the drift alone: F = 0, M = 0 isolates Gamma3
            zF, zM = np.zeros(c.n), np.zeros((c.n, 3))
            d = _central(lambda t: ev(be, c, flow_quad(c, t, zF, zM), flow_obstacles(c, t)), hs)
            ers = [errors(di["h"], k0["Gamma3"], 2, FD_REL_FLOOR) for di in d]
            rows.append(fd_summary(kname, "FD dh/dt (F = 0, M = 0) = G3", hs, [e[0] for e in ers],
                                   [e[1] for e in ers]))
        # g_hat_dot and h must also be consistent: h = gamma g_hat + g_hat_dot
        a, r = errors(k0["h"], c.gamma[:, None] * k0["g_hat"] + k0["g_hat_dot"], 2)
        rows.append(Check(kname, "h = gamma g_hat + g_hat_dot", a.max(), r.max(), CF_TOL))

    # -- position CLF along m v' = f, x_d'' = a_d
    p0 = _eval_position(be, c, c.x, c.v, c.xd, c.vd)
    vdot = p0.LfV + np.sum(p0.LgV * c.f, 1)
    d = _central(lambda t: _eval_position(be, c, *flow_position(c, t)).V, hs)
    ers = [errors(di, vdot, 1, FD_REL_FLOOR) for di in d]
    rows.append(fd_summary("position_clf", "FD dV/dt = LfV + LgV.f", hs, [e[0] for e in ers],
                           [e[1] for e in ers]))

    # -- position-level barriers along m v' = f and the obstacle flow
    q0 = _eval_position_cbf(be, c, c.x, c.v, c.obstacles)
    d = _central(lambda t: _eval_position_cbf(be, c, *_flow_virtual(c, t)), hs)
    ers = [errors(di["h"], q0["h_dot"], 2, FD_REL_FLOOR) for di in d]
    rows.append(fd_summary("position_cbf_batch", "FD dh0/dt = h_dot", hs, [e[0] for e in ers],
                           [e[1] for e in ers]))
    a1, a2 = c.alpha1[:, None], c.alpha2[:, None]
    psi1 = lambda o: o["h_dot"] + a1 * o["h"]  # noqa: E731
    target = np.einsum("nki,ni->nk", q0["A"], c.f) + q0["c"] - a2 * psi1(q0)
    ers = []
    for h in hs:
        pp = _eval_position_cbf(be, c, *_flow_virtual(c, h))
        pm = _eval_position_cbf(be, c, *_flow_virtual(c, -h))
        ers.append(errors((psi1(pp) - psi1(pm)) / (2 * h), target, 2, FD_REL_FLOOR))
    rows.append(fd_summary("position_cbf_batch", "FD dpsi1/dt = A.f + c - alpha2 psi1", hs,
                           [e[0] for e in ers], [e[1] for e in ers]))
    # speed barrier along m v' = f(t) with f(0) = f and a non-zero jerk (under a constant f, h_v
    # is quadratic in t and the central difference would be exact: no slope to see)
    s0 = _eval_speed_cbf(be, c, c.v)
    acc, jerk = c.f / c.m[:, None], np.roll(c.f, 1, axis=1) / c.m[:, None]
    d = _central(lambda t: _eval_speed_cbf(be, c, c.v + acc * t + 0.5 * jerk * t * t)["h"], hs)
    ers = [errors(di, np.sum(s0["A"] * c.f, 1), 1, FD_REL_FLOOR) for di in d]
    rows.append(fd_summary("speed_cbf", "FD dh_v/dt = A.f", hs, [e[0] for e in ers], [e[1] for e in ers]))

    # -- attitude CLFs along R, Omega (fixed M) and R_c, Omega_c
    for name in ("attitude_clf_eq15", "attitude_clf_eq3"):
        a0 = _eval_attitude(be, name, c, c.R, c.Omega, c.R_c, c.Omega_c)
        vdot = a0.LfV + np.sum(a0.LgV * c.M, 1)
        d = _central(lambda t: _eval_attitude(be, name, c, *flow_attitude(c, t)).V, hs)
        ers = [errors(di, vdot, 1, FD_REL_FLOOR) for di in d]
        rows.append(fd_summary(name, "FD dV/dt = LfV + LgV.M", hs, [e[0] for e in ers],
                               [e[1] for e in ers]))

    # -- dynamics_rhs vs the derivative of the flow
    rhs = _eval_rhs(be, c, X0)
    d = _central(lambda t: flow_quad(c, t), hs)
    ers = [errors(di, rhs, 1, FD_REL_FLOOR) for di in d]
    rows.append(fd_summary("dynamics_rhs", "FD dX/dt = X_dot", hs, [e[0] for e in ers], [e[1] for e in ers]))

    # -- rk4_step vs a fine reference integration: local error O(dt^5)
    abs_by, rel_by = [], []
    for dt in dt_grid:
        Xk = _eval_rk4(be, c, X0, dt)
        Xr = flow_quad(c, dt, dt_max=min(DT_MAX, dt / 64))
        a = np.linalg.norm(Xk - Xr, axis=1)
        abs_by.append(a)
        rel_by.append(a / np.linalg.norm(Xr, axis=1))
    worst = np.array([r.max() for r in rel_by])
    slope = float(np.polyfit(np.log(dt_grid), np.log(worst), 1)[0])
    Rn = _eval_rk4(be, c, X0, dt_grid[0])[:, 6:15].reshape(-1, 3, 3)   # the largest dt
    orth = np.abs(np.swapaxes(Rn, 1, 2) @ Rn - np.eye(3)).max()
    rows.append(Check("rk4_step", "local error vs fine flow (order in dt)", abs_by[-1].max(), worst[-1],
                      RK4_TOL, slope, RK4_ORDER, step=dt_grid[-1]))
    rows.append(Check("rk4_step", f"|R^T R - I| after dt={dt_grid[0]:g}", orth, orth, PROP_TOL))
    return rows


# ---- closed form, properties, backends ---------------------------------------------------------

def _compare_fields(kernel, check, got, ref, names, case_ndim, tol):
    """One row: worst over the named fields of (got[name] vs ref[name])."""
    worst_a, worst_r = 0.0, 0.0
    for nm in names:
        a, r = errors(got[nm], ref[nm], case_ndim)
        worst_a, worst_r = max(worst_a, a.max()), max(worst_r, r.max())
    return Check(kernel, check, worst_a, worst_r, tol)


CBF_FIELDS = ("s", "g_hat", "g_hat_dot", "h", "Gamma1", "Gamma2", "Gamma3")
ATT_FIELDS = ("V", "LfV", "LgV", "e_R", "e_Omega")
PCBF_FIELDS = ("h", "h_dot", "A", "c")


def closed_form_checks(c, be=None, single=True):
    """Every kernel against quadgen.closed_form on all cases."""
    be = be or _kernels.get_backend("compiled")
    rows = []
    X0 = state_flat(c)
    ref = cf.cbf_terms_batch(c.x, c.v, c.R, c.Omega, c.obstacles, c.sigma, m=c.m, J=c.J, g=c.g,
                             beta=c.beta, gamma=c.gamma)
    refd = {k: getattr(ref, k) for k in CBF_FIELDS}
    kb = _eval_cbf_batch(be, c, X0, c.obstacles)
    rows.append(_compare_fields("cbf_terms_batch", "closed form (DESIGN §3)", kb, refd, CBF_FIELDS, 2, CF_TOL))
    if single:
        ks = _eval_cbf_single(be, c, X0, c.obstacles)
        rows.append(_compare_fields("cbf_terms", "closed form (DESIGN §3)", ks, refd, CBF_FIELDS, 2, CF_TOL))
        rows.append(_compare_fields("cbf_terms", "== cbf_terms_batch row", ks, kb, CBF_FIELDS, 2, 0.0))

    p = _eval_position(be, c, c.x, c.v, c.xd, c.vd)
    pr = cf.position_clf(c.x, c.v, c.xd, c.vd, c.ad, m=c.m, k1=c.k1, eps1=c.eps1)
    rows.append(_compare_fields("position_clf", "closed form (DESIGN §4)", vars(p), vars(pr),
                                ("V", "LfV", "LgV"), 1, CF_TOL))

    q = _eval_position_cbf(be, c, c.x, c.v, c.obstacles)
    qr = cf.position_cbf_batch(c.x, c.v, c.obstacles, m=c.m, beta=c.beta_p, alpha1=c.alpha1, alpha2=c.alpha2)
    rows.append(_compare_fields("position_cbf_batch", "closed form", q, vars(qr), PCBF_FIELDS, 2, CF_TOL))
    q = _eval_speed_cbf(be, c, c.v)
    qr = cf.speed_cbf(c.v, m=c.m, v_max=c.v_max, alpha=c.alpha_v)
    rows.append(_compare_fields("speed_cbf", "closed form", q, vars(qr), ("h", "A", "c"), 1, CF_TOL))

    a = _eval_attitude(be, "attitude_clf_eq15", c, c.R, c.Omega, c.R_c, c.Omega_c)
    ar = cf.attitude_clf_eq15(c.R, c.Omega, c.R_c, c.Omega_c, c.Omega_c_dot, J=c.J, K2=c.K2, eps2=c.eps2)
    rows.append(_compare_fields("attitude_clf_eq15", "closed form", vars(a), vars(ar), ATT_FIELDS, 1, CF_TOL))
    a = _eval_attitude(be, "attitude_clf_eq3", c, c.R, c.Omega, c.R_c, c.Omega_c)
    ar = cf.attitude_clf_eq3(c.R, c.Omega, c.R_c, c.Omega_c, c.Omega_c_dot, J=c.J, kR=c.kR, eps2=c.eps2)
    rows.append(_compare_fields("attitude_clf_eq3", "closed form", vars(a), vars(ar), ATT_FIELDS, 1, CF_TOL))

    Fc, Rc = _eval_command(be, c)
    cr = cf.attitude_command(c.f_star, c.yaw, m=c.m, g=c.g)
    rows.append(_compare_fields("attitude_command", "closed form", dict(F_c=Fc, R_c=Rc), vars(cr),
                                ("F_c", "R_c"), 1, CF_TOL))

    rhs = _eval_rhs(be, c, X0)
    rr = cf.dynamics_rhs(X0, c.F, c.M, m=c.m, J=c.J, g=c.g)
    rows.append(_compare_fields("dynamics_rhs", "closed form (eq. 5)", dict(X=rhs), dict(X=rr), ("X",), 1, CF_TOL))

    dt = 1e-2
    Xk = _eval_rk4(be, c, X0, dt)
    Xr = cf.rk4_step(X0, c.F, c.M, dt, m=c.m, J=c.J, g=c.g)
    rows.append(_compare_fields("rk4_step", "numpy RK4 + 2 Newton-Schulz", dict(X=Xk), dict(X=Xr), ("X",), 1,
                                CF_TOL))
    return rows


def property_checks(c, be=None):
    """attitude_command: R_c in SO(3), R_c e3 = b3c = thrust/|thrust|, F_c = |thrust|, b1c in the
    (b1d, b3c) plane on b1d's side."""
    be = be or _kernels.get_backend("compiled")
    Fc, Rc = _eval_command(be, c)
    thrust = c.f_star + (c.m * c.g)[:, None] * E3
    orth = np.abs(np.swapaxes(Rc, 1, 2) @ Rc - np.eye(3)).reshape(c.n, -1).max(1)
    det = np.abs(np.linalg.det(Rc) - 1.0)
    b3 = np.linalg.norm(Rc[:, :, 2] - thrust / np.linalg.norm(thrust, axis=1, keepdims=True), axis=1)
    fc = np.abs(Fc - np.linalg.norm(thrust, axis=1)) / np.linalg.norm(thrust, axis=1)
    b1d = np.stack([np.cos(c.yaw), np.sin(c.yaw), np.zeros(c.n)], 1)
    plane = np.abs(np.sum(Rc[:, :, 1] * b1d, 1))     # b2c is orthogonal to b1d
    side = np.sum(Rc[:, :, 0] * b1d, 1)               # b1c leans toward b1d
    worst = max(orth.max(), det.max(), b3.max(), fc.max(), plane.max())
    rows = [Check("attitude_command", "R_c in SO(3), R_c e3 = b3c, F_c, b1c", worst, worst, PROP_TOL)]
    rows.append(Check("attitude_command", "b1c . b1d > 0", 0.0, 0.0 if np.all(side > 0) else 1.0, 0.0))
    return rows


def backend_checks(c, n=None):
    """Compiled vs CasADi backend on the first n cases (all kernels)."""
    comp = _kernels.get_backend("compiled")
    cas = _kernels.get_backend("casadi")
    if n is not None and n < c.n:
        c = _subset(c, n)
    rows = []
    X0 = state_flat(c)
    for kname, ev in (("cbf_terms_batch", _eval_cbf_batch), ("cbf_terms", _eval_cbf_single)):
        try:
            other = ev(cas, c, X0, c.obstacles)
        except Exception as exc:  # a broken backend is a failed check, not a crash of verify
            rows.append(Check(kname, "compiled vs casadi", np.inf, np.inf, BACKEND_TOL,
                              note=f"casadi backend raised {type(exc).__name__}: {exc}".splitlines()[0]))
            continue
        rows.append(_compare_fields(kname, "compiled vs casadi", ev(comp, c, X0, c.obstacles), other,
                                    CBF_FIELDS, 2, BACKEND_TOL))
    rows.append(_compare_fields("position_clf", "compiled vs casadi",
                                vars(_eval_position(comp, c, c.x, c.v, c.xd, c.vd)),
                                vars(_eval_position(cas, c, c.x, c.v, c.xd, c.vd)), ("V", "LfV", "LgV"), 1,
                                BACKEND_TOL))
    rows.append(_compare_fields("position_cbf_batch", "compiled vs casadi",
                                _eval_position_cbf(comp, c, c.x, c.v, c.obstacles),
                                _eval_position_cbf(cas, c, c.x, c.v, c.obstacles), PCBF_FIELDS, 2, BACKEND_TOL))
    rows.append(_compare_fields("speed_cbf", "compiled vs casadi", _eval_speed_cbf(comp, c, c.v),
                                _eval_speed_cbf(cas, c, c.v), ("h", "A", "c"), 1, BACKEND_TOL))
    for name in ("attitude_clf_eq15", "attitude_clf_eq3"):
        rows.append(_compare_fields(name, "compiled vs casadi",
                                    vars(_eval_attitude(comp, name, c, c.R, c.Omega, c.R_c, c.Omega_c)),
                                    vars(_eval_attitude(cas, name, c, c.R, c.Omega, c.R_c, c.Omega_c)),
                                    ATT_FIELDS, 1, BACKEND_TOL))
    (F1, R1), (F2, R2) = _eval_command(comp, c), _eval_command(cas, c)
    rows.append(_compare_fields("attitude_command", "compiled vs casadi", dict(F=F1, R=R1), dict(F=F2, R=R2),
                                ("F", "R"), 1, BACKEND_TOL))
    rows.append(_compare_fields("dynamics_rhs", "compiled vs casadi", dict(X=_eval_rhs(comp, c, X0)),
                                dict(X=_eval_rhs(cas, c, X0)), ("X",), 1, BACKEND_TOL))
    rows.append(_compare_fields("rk4_step", "compiled vs casadi", dict(X=_eval_rk4(comp, c, X0, 1e-2)),
                                dict(X=_eval_rk4(cas, c, X0, 1e-2)), ("X",), 1, BACKEND_TOL))
    return rows


def _subset(c, n):
    out = types.SimpleNamespace(**vars(c))
    for k, v in vars(c).items():
        if isinstance(v, np.ndarray) and v.shape[:1] == (c.n,):
            setattr(out, k, v[:n])
    out.n = n
    return out


# ---- command line ------------------------------------------------------------------------------

def format_table(rows):
    head = ("kernel", "check", "max abs err", "max rel err", "FD slope", "best h", "pass")
    body = [r.row() for r in rows]
    widths = [max(len(x[i]) for x in [head] + body) for i in range(len(head))]
    line = lambda cells: "  ".join(s.ljust(w) for s, w in zip(cells, widths)).rstrip()  # noqa: E731
    out = [line(head), line(["-" * w for w in widths])]
    out += [line(b) for b in body]
    return "\n".join(out)


def run_all(n_states=1000, seed=0, n_obstacles=5, casadi=True, casadi_states=None, single=True):
    """All checks; returns (rows, notes)."""
    notes = []
    c = random_cases(n_states, seed, n_obstacles)
    rows = fd_checks(c, single=single) + closed_form_checks(c, single=single) + property_checks(c)
    if casadi:
        try:
            import casadi  # noqa: F401
        except ImportError:
            notes.append("casadi not installed: compiled-vs-casadi agreement skipped")
        else:
            rows += backend_checks(c, casadi_states)
    return rows, notes


def add_arguments(parser):
    parser.add_argument("--states", type=int, default=1000, help="number of random states (default 1000)")
    parser.add_argument("--obstacles", type=int, default=5,
                        help="obstacles per state, cycling through near/far/s~0/r||q/generic (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--casadi-states", type=int, default=None,
                        help="states for the compiled-vs-casadi comparison (default: all)")
    parser.add_argument("--no-casadi", action="store_true", help="skip the compiled-vs-casadi comparison")


def run(args):
    if args.states < 1 or args.obstacles < 1:
        print("quadgen verify: --states and --obstacles must be >= 1")
        return 2
    t0 = time.perf_counter()
    rows, notes = run_all(args.states, args.seed, args.obstacles, casadi=not args.no_casadi,
                          casadi_states=args.casadi_states)
    dt = time.perf_counter() - t0
    print(f"quadgen verify: {args.states} random states x {args.obstacles} obstacles, seed {args.seed}")
    print(format_table(rows))
    failed = [r for r in rows if not r.passed]
    for r in failed:
        if r.note:
            notes.append(f"{r.kernel} / {r.check}: {r.note}")
    for n in notes:
        print("note:", n)
    print(f"{len(rows) - len(failed)}/{len(rows)} checks passed in {dt:.1f} s "
          f"(FD: rel <= {FD_TOL:g} at the best step, slope in {FD_SLOPE}; closed form <= {CF_TOL:g}; "
          f"compiled vs casadi <= {BACKEND_TOL:g})")
    return 1 if failed else 0
