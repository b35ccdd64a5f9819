"""Position-level QP (paper §5, DESIGN §4) and the commanded thrust vector.

Virtual system m v' = f, CLF V_x of eq. (14) with V_x' = LgV·f + LfV (``kernels.position_clf``)::

    f* = argmin ½ (f − m a_d)ᵀ Q (f − m a_d)   s.t.   LgV·f + LfV + η1 V_x ≤ 0

One linear constraint, strictly convex cost: the closed form is

    c = LgV·(m a_d) + LfV + η1 V_x
    f* = m a_d                                  if c ≤ 0
    f* = m a_d − c Q⁻¹LgV / (LgVᵀ Q⁻¹ LgV)       otherwise

(when LgV = 0 and c > 0 the problem is infeasible; f* = m a_d is returned and flagged).
:class:`ClosedFormPositionQP` implements it, :class:`OsqpPositionQP` solves the same QP with a
persistent OSQP workspace (kept as an oracle and as the ``position.solver = "osqp"`` option).
Measured on this machine (200 random cases, best of 5): closed form 1.5 µs, OSQP 39 µs per
solve, largest difference 3e-10 (relative) — the closed form is the default.

:func:`thrust_vector_limit` applies the optional tilt limit to T = f* + m g e3.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["ClosedFormPositionQP", "OsqpPositionQP", "thrust_vector_limit", "make_position_qp", "project_halfspaces",
           "project_halfspaces_reference"]


class ClosedFormPositionQP:
    """Exact solution of the position QP (module docstring)."""

    def __init__(self, m, Q, eta1):
        self.m = float(m)
        self.eta1 = float(eta1)
        self.Qinv = np.linalg.inv(np.asarray(Q, dtype=float))
        self._diag = bool(np.count_nonzero(self.Qinv - np.diag(np.diag(self.Qinv))) == 0)
        self._qd = np.diag(self.Qinv).copy()

    def solve(self, V, LfV, LgV, a_d):
        """(f* (3,), active: bool, feasible: bool)."""
        m = self.m
        a0, a1, a2 = a_d.tolist()
        g0, g1, g2 = LgV.tolist()
        f0 = (m * a0, m * a1, m * a2)
        c = g0 * f0[0] + g1 * f0[1] + g2 * f0[2] + LfV + self.eta1 * V
        if c <= 0.0:
            return np.array(f0), False, True
        if self._diag:
            q0, q1, q2 = self._qd.tolist()
            w0, w1, w2 = q0 * g0, q1 * g1, q2 * g2
        else:
            w0, w1, w2 = (self.Qinv @ LgV).tolist()
        den = g0 * w0 + g1 * w1 + g2 * w2
        if not den > 1e-300:
            return np.array(f0), True, False
        k = c / den
        return np.array([f0[0] - k * w0, f0[1] - k * w1, f0[2] - k * w2]), True, True


class OsqpPositionQP:
    """The same QP through OSQP (3 variables, 1 row), one persistent workspace."""

    def __init__(self, m, Q, eta1, eps=1e-9):
        import osqp
        import scipy.sparse as sp

        self.m = float(m)
        self.eta1 = float(eta1)
        self.Q = np.asarray(Q, dtype=float)
        P = sp.csc_matrix(np.triu(self.Q))
        A = sp.csc_matrix(np.ones((1, 3)))
        self._solver = osqp.OSQP()
        self._solver.setup(P, np.zeros(3), A, np.array([-np.inf]), np.array([0.0]), verbose=False,
                           eps_abs=eps, eps_rel=eps, polishing=False, max_iter=4000)
        self._ones = np.ones(3)

    def solve(self, V, LfV, LgV, a_d):
        f0 = self.m * a_d
        # variable d = f − f0:  min ½ dᵀQd  s.t. LgV·d ≤ −(LgV·f0 + LfV + η1 V)
        c = float(LgV @ f0) + LfV + self.eta1 * V
        Ax = np.where(LgV == 0.0, 1e-300, LgV)  # keep the sparsity pattern
        self._solver.update(Ax=Ax, u=np.array([-c]))
        res = self._solver.solve(raise_error=False)
        ok = res.info.status in ("solved", "solved inaccurate") and np.all(np.isfinite(res.x))
        if not ok:
            return f0, c > 0.0, False
        return f0 + res.x, c > 0.0, True


def make_position_qp(params):
    p = params.position
    cls = ClosedFormPositionQP if p.solver == "closed_form" else OsqpPositionQP
    return cls(params.vehicle.m, p.Q, p.eta1)


def thrust_vector_limit(Tx, Ty, Tz, m, g, tan_max_tilt):
    """T = f* + m g e3 (as floats) with its angle from e3 limited to atan(``tan_max_tilt``)
    (``None``: no limit) and its vertical part ≥ 0.05 m g; returns (Tx, Ty, Tz, limited). The
    horizontal part is scaled down, the vertical part kept (raised to the floor if below)."""
    if tan_max_tilt is None:
        return Tx, Ty, Tz, False
    limited = False
    floor = 0.05 * m * g
    if Tz < floor:
        Tz = floor
        limited = True
    hn = math.hypot(Tx, Ty)
    hmax = Tz * tan_max_tilt
    if hn > hmax:
        k = hmax / hn
        Tx, Ty = Tx * k, Ty * k
        limited = True
    return Tx, Ty, Tz, limited


def project_halfspaces(f0, Qinv, A, c, tol=1e-9):
    """Exact solution of ``min ½ (f − f0)ᵀ Q (f − f0)  s.t.  A f + c ≥ 0`` (rows of A (k, 3), k ≤ 64),
    in C (``quadgen._kernels.project_halfspaces``: enumeration of active sets of 1–3 rows; the first
    KKT point is the unique optimum). Returns ``(f, feasible)``; rows without a common point give
    ``feasible = False`` and the candidate with the smallest worst violation. ~1 µs for one active
    row, ≤ 12 µs for 11 infeasible rows; above 16 rows the numpy least-distance path
    (:func:`project_halfspaces_reference`, also the test oracle) is used."""
    from . import _kernels

    if A.shape[0] > 16:  # enumeration is O(k³): the least-distance (NNLS) path scales better
        return project_halfspaces_reference(f0, Qinv, A, c, tol=tol)
    return _kernels.project_halfspaces(f0, Qinv, A, c, tol=tol)


def project_halfspaces_reference(f0, Qinv, A, c, tol=1e-9, max_iter=8):
    """Exact solution of ``min ½ (f − f0)ᵀ Q (f − f0)  s.t.  A f + c ≥ 0`` (rows of A (k, 3)).

    Fast path: a few passes of a primal-dual active set (add the most violated row, solve the
    projection onto the active rows A_S Q⁻¹ A_Sᵀ λ = −(A_S f0 + c_S), drop negative multipliers);
    its point is returned only if it satisfies the KKT conditions (every row holds, λ ≥ 0), in
    which case it is the unique optimum. Otherwise the problem is solved as a least-distance
    program (Lawson & Hanson, ch. 23) through scipy's NNLS, which also decides infeasibility.
    Returns ``(f, feasible)``; when the rows have no common point, ``f`` is the fast path's last
    iterate and ``feasible`` is False (the caller reports the position barrier as relaxed).
    """
    f = f0
    S = []
    for _ in range(max_iter):
        viol = A @ f + c
        j = int(np.argmin(viol))
        if viol[j] >= -tol:
            return f, True
        if j in S or len(S) >= 3:
            break
        S.append(j)
        ok = False
        while S:
            AS = A[S]
            W = AS @ Qinv
            G = W @ AS.T
            try:
                lam = np.linalg.solve(G, -(AS @ f0 + c[S]))
            except np.linalg.LinAlgError:
                break
            if not np.all(np.isfinite(lam)):
                break
            neg = int(np.argmin(lam))
            if lam[neg] < 0.0:
                S.pop(neg)
                continue
            f = f0 + lam @ W
            ok = True
            break
        if not ok:
            break
    return _ldp_projection(f0, Qinv, A, c, f, tol)


def _ldp_projection(f0, Qinv, A, c, f_last, tol):
    from scipy.optimize import nnls

    C = np.linalg.cholesky(Qinv)          # f = f0 + C z  ⇒  ½‖f − f0‖²_Q = ½‖z‖²
    G = A @ C
    h = -(A @ f0 + c)                      # rows G z ≥ h
    E = np.vstack((G.T, h))
    e = np.zeros(4)
    e[3] = 1.0
    u, _ = nnls(E, e, maxiter=50 * E.shape[1])
    r = E @ u - e
    if not abs(r[3]) > 1e-12:
        return f_last, False               # infeasible rows (Lawson & Hanson, Thm 23.4)
    z = -r[:3] / r[3]
    f = f0 + C @ z
    return f, bool((A @ f + c).min() >= -1e-7 * (1.0 + np.abs(c).max()))


