"""Orientation-level QP (paper §5, DESIGN §4) on one persistent OSQP workspace.

Physical problem over (F, M, δ) with one slack ξ_j ≥ 0 per CBF row (exact penalty)::

    min  ½ λ1 (F − F_c)² + ½ ‖M‖² + ½ λ2 δ² + Σ_j (ρ1 ξ_j + ½ ρ2 ξ_j²)
    s.t. LgV·M + LfV + η2 V ≤ δ                                     (CLF, relaxed)
         Γ1_j F + Γ2_j·M + Γ3_j + γ_B ĥ_j^(2a+1) + ξ_j ≥ 0           (CBF j = 1..N)
         0 ≤ F ≤ F_max,  |M_i| ≤ M_max,i,  ξ_j ≥ 0

What OSQP sees (all of it fixed at construction except the values):

* scaled variables u = [F̃, M̃1..3, δ̃, ξ̃1..N_max]: M = M_max ⊙ M̃, F = F_s F̃ with
  F_s = M_max,1/√λ1, δ = δ_s δ̃ with δ_s = M_max,1/√λ2, so the cost divided by M_max,1² is
  ½‖ũ − ũ_c‖² on (F̃, M̃, δ̃) (plus the slack terms, in the units of the normalised rows);
* each CLF/CBF row divided by its coefficient norm, so rows are unit vectors and the slack ξ̃_j
  is a distance-like violation; ρ1 = ``solver.slack_linear`` far above any multiplier of such a
  row makes the penalty exact: ξ = 0 whenever the hard problem is feasible;
* fixed sparsity for N_max = ``solver.max_obstacles`` rows; an unused CBF row has
  l = −∞, u = +∞ (and its slack costs nothing at ξ = 0);
* values updated in place (``update_data_mat`` / ``update_data_vec`` on the workspace),
  warm started from the previous solution; OSQP printing off (``verbose=False``).

CBF rows are imposed with a margin ``solver.backoff`` (normalised units) so the ADMM residual
does not show as a violation; polishing (``solver.polish``) refines the active set.

:meth:`OrientationQP.solve` returns the scaled solution; the controller maps it back, clips to
the bounds and verifies every row in physical units (that verification, not the solver's own
claim, decides between 'optimal' and 'relaxed').
"""
from __future__ import annotations

import contextlib
import math
import os
import sys

import numpy as np

__all__ = ["OrientationQP", "silence_c_stdout", "clf_box_solution"]

OSQP_INF = 1e30
_SOLVED = ("solved", "solved inaccurate")
_ROW_TINY = 1e-12


@contextlib.contextmanager
def silence_c_stdout():
    """Redirect the process-level stdout (fd 1) to /dev/null: OSQP's C code prints with printf."""
    try:
        sys.stdout.flush()
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # no real fd (e.g. captured): nothing to silence
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def clf_box_solution(c, g, M_max, lambda2):
    """Exact solution of the orientation QP without CBF rows, torque part::

        min ½‖M‖² + ½ λ2 δ²   s.t.  g·M + c ≤ δ,  |M_i| ≤ M_max,i

    (c = LfV + η2 V, g = LgV). With δ = max(0, c + g·M) eliminated, the KKT conditions give
    M(μ) = clip(−μ g, ±M_max) with μ = λ2 (c + g·M(μ)) ≥ 0: a monotone piecewise-linear
    equation in μ, solved segment by segment between the saturation breakpoints M_max,i/|g_i|.
    Returns (M (3,) array, δ). The thrust part is separable: F = clip(F_c, 0, F_max).
    """
    if not c > 0.0:
        return np.zeros(3), 0.0
    g0, g1, g2 = g.tolist()
    m0, m1, m2 = M_max.tolist()
    a0, a1, a2 = abs(g0), abs(g1), abs(g2)
    S2 = a0 * a0 + a1 * a1 + a2 * a2            # Σ g_i² over unsaturated axes
    mu = lambda2 * c / (1.0 + lambda2 * S2)
    if mu * a0 <= m0 and mu * a1 <= m1 and mu * a2 <= m2:  # no axis saturates (the common case)
        M0, M1, M2 = -mu * g0, -mu * g1, -mu * g2
    else:
        # walk the segments between the breakpoints μ_i = M_max,i/|g_i| in increasing order
        bps = sorted((m / a if a > 0.0 else math.inf, a, m) for a, m in ((a0, m0), (a1, m1), (a2, m2)))
        sat = 0.0                                # Σ |g_i| M_max,i over saturated axes
        lo = 0.0
        for hi, a, m in bps:
            mu = lambda2 * (c - sat) / (1.0 + lambda2 * S2)
            if mu <= hi:
                break
            S2 -= a * a
            sat += a * m
            lo = hi
        else:
            mu = lo  # every axis saturated
        if mu < lo:
            mu = lo
        M0 = min(max(-mu * g0, -m0), m0)
        M1 = min(max(-mu * g1, -m1), m1)
        M2 = min(max(-mu * g2, -m2), m2)
    delta = c + g0 * M0 + g1 * M1 + g2 * M2
    return np.array([M0, M1, M2]), (delta if delta > 0.0 else 0.0)


class OrientationQP:
    """The orientation QP of one controller (see the module docstring)."""

    def __init__(self, params):
        import osqp
        import scipy.sparse as sp

        veh, att, sol = params.vehicle, params.attitude, params.solver
        N = sol.max_obstacles
        self.N = N
        self.n = n = 5 + N
        self.m_rows = mr = 1 + N + 4 + N
        Mmax = np.asarray(veh.M_max, dtype=float)
        self.Ms = Mmax.copy()
        self.Fs = float(Mmax[0] / np.sqrt(att.lambda1))
        self.ds = float(Mmax[0] / np.sqrt(att.lambda2))
        self.F_max = float(veh.F_max)
        self.rho1 = float(sol.slack_linear)
        self.rho_infeasible = float(sol.slack_linear_infeasible)
        self.slack_tol = 10.0 * float(sol.eps_abs)
        self.rho2 = float(sol.slack_quadratic)
        self.backoff = float(sol.backoff)
        self.reach = float(np.sqrt((self.F_max / self.Fs) ** 2 + 3.0) + 1.0)
        self._Fbox = self.F_max / self.Fs
        self.certified_infeasible = False
        self.hard_resolved = False

        # ---- P (diagonal, constant) and q
        Pd = np.empty(n)
        Pd[0] = 1.0
        Pd[1:4] = (Mmax / Mmax[0]) ** 2
        Pd[4] = 1.0
        Pd[5:] = self.rho2
        P = sp.csc_matrix((Pd, np.arange(n), np.arange(n + 1)), shape=(n, n))
        self.q = np.zeros(n)
        self.q[5:] = self.rho1

        # ---- A in CSC with a fixed pattern. Rows: 0 CLF | 1..N CBF | N+1 F | N+2..N+4 M | N+5.. ξ
        indptr = [0]
        indices = []
        # column F̃: CBF rows 1..N, bound row N+1
        indices += list(range(1, N + 1)) + [N + 1]
        indptr.append(len(indices))
        self._colM = []
        for i in range(3):  # columns M̃_i: CLF row 0, CBF rows, bound row N+2+i
            self._colM.append(len(indices))
            indices += [0] + list(range(1, N + 1)) + [N + 2 + i]
            indptr.append(len(indices))
        self._colD = len(indices)  # column δ̃: CLF row
        indices += [0]
        indptr.append(len(indices))
        self._colX = len(indices)
        for j in range(N):  # columns ξ̃_j: CBF row 1+j, bound row N+5+j
            indices += [1 + j, N + 5 + j]
            indptr.append(len(indices))
        self.nnz = len(indices)
        Ax = np.ones(self.nnz)  # placeholder values (unit rows): the pattern is what matters
        A = sp.csc_matrix((Ax, np.array(indices), np.array(indptr)), shape=(mr, n))
        self.Ax = Ax.copy()
        c0 = self._colM[0]
        self._Mblk = self.Ax[c0:c0 + 3 * (N + 2)].reshape(3, N + 2)          # view, rows = M̃_i
        assert self._colM[1] == c0 + N + 2 and self._colM[2] == c0 + 2 * (N + 2)
        self._k_prev = N

        self.l = np.full(mr, -OSQP_INF)
        self.u = np.full(mr, OSQP_INF)
        self.l[N + 1], self.u[N + 1] = 0.0, self.F_max / self.Fs
        self.l[N + 2:N + 5], self.u[N + 2:N + 5] = -1.0, 1.0
        self.l[N + 5:] = 0.0
        self.u[0] = 0.0

        self._osqp = osqp.OSQP()
        with silence_c_stdout():
            self._osqp.setup(P, self.q, A, self.l, self.u, verbose=False, eps_abs=sol.eps_abs,
                             eps_rel=sol.eps_rel, max_iter=sol.max_iter, polishing=sol.polish,
                             warm_starting=True, polish_refine_iter=3,
                             check_termination=sol.check_termination)
        self._raw = getattr(self._osqp, "_solver", None)
        if self._raw is None or not hasattr(self._raw, "update_data_mat"):
            self._raw = None  # use the public API only
        self.max_iter = int(sol.max_iter)
        self._warm_cap = min(int(sol.warm_max_iter), self.max_iter)
        if self._raw is not None:
            self._settings = self._raw.get_settings()
            self._set_max_iter(self._warm_cap)
        self.reset()

    def _set_max_iter(self, n):
        if self._settings.max_iter != n:
            self._settings.max_iter = n
            self._raw.update_settings(self._settings)

    def reset(self):
        """Forget the warm start (next solve starts from zero)."""
        if self._raw is not None:
            self._raw.warm_start(np.zeros(self.n), np.zeros(self.m_rows))
        else:
            self._osqp.warm_start(x=np.zeros(self.n), y=np.zeros(self.m_rows))

    def warm_start_at(self, F, M, delta, zero_dual=False):
        """Warm start the next solve at the physical point (F, M, δ) with zero slacks (used after
        ticks that skipped OSQP); the duals are kept unless ``zero_dual``."""
        x = np.zeros(self.n)
        x[0] = F / self.Fs
        x[1:4] = M / self.Ms
        x[4] = delta / self.ds
        y = np.zeros(self.m_rows) if zero_dual else None
        if self._raw is not None:
            self._raw.warm_start(x, y)
        else:
            self._osqp.warm_start(x=x, y=y)

    def solve(self, F_c, clf_LgV, clf_rhs, G1, G2, rhs, k):
        """Solve with the first ``k`` CBF rows active.

        ``clf_LgV`` (3,), ``clf_rhs`` = −(LfV + η2 V): the CLF row LgV·M − δ ≤ clf_rhs.
        ``G1`` (k,), ``G2`` (k, 3), ``rhs`` (k,) = −(Γ3 + γ_B ĥ^(2a+1)): CBF row
        G1 F + G2·M ≥ rhs. Returns (u (n,) scaled solution, OSQP status string, iterations).
        """
        N = self.N
        Ax, l, uu = self.Ax, self.l, self.u
        Ms, ds = self.Ms, self.ds
        # CLF row in scaled variables: (LgV ⊙ Ms)·M̃ − δ_s δ̃ ≤ clf_rhs, normalised
        c = clf_LgV * Ms
        inv0 = 1.0 / math.sqrt(float(c @ c) + ds * ds)
        Mblk = self._Mblk  # (3, N + 2) view of the M̃ columns: [CLF, CBF_1..N, bound]
        Mblk[:, 0] = c * inv0
        Ax[self._colD] = -ds * inv0
        r0 = clf_rhs * inv0
        uu[0] = 1e12 if r0 > 1e12 else (-1e12 if r0 < -1e12 else r0)
        if k:
            g1 = G1 * self.Fs
            g2 = G2 * Ms
            inv = (g1 * g1 + np.einsum("ij,ij->i", g2, g2) + _ROW_TINY) ** -0.5
            np.multiply(g1, inv, out=Ax[0:k])
            Mblk[:, 1:1 + k] = (g2 * inv[:, None]).T
            # a unit row's value over the box of (F̃, M̃) is below `reach`: clipping the bound to
            # ±reach changes nothing for a feasible row and keeps OSQP's data bounded otherwise
            lk = l[1:1 + k]
            np.multiply(rhs, inv, out=lk)
            np.maximum(lk, -self.reach, out=lk)
            np.minimum(lk, self.reach, out=lk)
            lk += self.backoff
        if k != self._k_prev:  # inactive rows: placeholder unit rows with free bounds
            if k < self._k_prev:
                Ax[k:N] = 1.0
                Mblk[:, 1 + k:1 + N] = 0.0
                l[1 + k:1 + N] = -OSQP_INF
            self._k_prev = k
        q = self.q
        q[0] = -F_c / self.Fs
        raw = self._raw
        if raw is not None:
            raw.update_data_vec(q, l, uu)
            raw.update_data_mat(None, None, Ax, None)
            raw.solve()
            info = raw.info
            x = raw.solution.x
            iters = info.iter
            status = info.status
            if status not in _SOLVED and self._warm_cap < self.max_iter:
                # a warm start from a very different previous problem can stall ADMM: restart
                # cold with the full iteration budget
                raw.warm_start(np.zeros(self.n), np.zeros(self.m_rows))
                self._set_max_iter(self.max_iter)
                raw.solve()
                self._set_max_iter(self._warm_cap)
                info = raw.info
                x = raw.solution.x
                iters += info.iter
                status = info.status
        else:
            self._osqp.update(q=q, l=l, u=uu, Ax=Ax)
            res = self._osqp.solve(raise_error=False)
            info = res.info
            x = res.x
            iters = info.iter
            status = info.status
        self.certified_infeasible = False
        self.hard_resolved = False
        # exact penalty: a slack in use at price ρ1 means either that the hard rows are infeasible
        # or that some multiplier exceeds ρ1. The first is settled by a Farkas certificate from the
        # duals; otherwise the hard problem itself is solved on the same workspace (slacks pinned
        # to zero and their price removed: vector updates only). If that is infeasible, the
        # penalised solution stands.
        if k and status in _SOLVED and float(x[5:5 + k].max()) > self.slack_tol:
            y = raw.solution.y if raw is not None else res.y
            if self._farkas(k, y):
                self.certified_infeasible = True
            else:
                x_pen, st_pen = np.array(x), status
                xs = slice(N + 5, N + 5 + k)
                uu[xs] = 0.0
                q[5:5 + k] = 0.0
                if raw is not None:
                    raw.update_data_vec(q, None, uu)
                    self._set_max_iter(self.max_iter)
                    raw.solve()
                    self._set_max_iter(self._warm_cap)
                    info = raw.info
                    x = raw.solution.x
                else:
                    self._osqp.update(q=q, u=uu)
                    res = self._osqp.solve(raise_error=False)
                    info = res.info
                    x = res.x
                iters += info.iter
                uu[xs] = OSQP_INF
                q[5:5 + k] = self.rho1
                if info.status in _SOLVED and np.all(np.isfinite(x)):
                    status = info.status
                    self.hard_resolved = True
                else:  # the hard problem is infeasible (or did not converge): keep the penalised point
                    x, status = x_pen, st_pen
                    self.certified_infeasible = info.status in ("primal infeasible", "primal infeasible inaccurate")
                    if raw is not None:
                        raw.warm_start(x_pen, None)
            if not self.hard_resolved and self.rho_infeasible > self.rho1:
                # no solution satisfies every CBF row: minimise the violation first (safety before
                # tracking) by re-solving at the higher price ρ1,infeasible, from the penalised point
                x_pen, st_pen = np.array(x), status
                q[5:5 + k] = self.rho_infeasible
                if raw is not None:  # warm from the penalised point, within the warm budget
                    raw.update_data_vec(q, None, None)
                    raw.solve()
                    info = raw.info
                    x = raw.solution.x
                else:
                    self._osqp.update(q=q)
                    res = self._osqp.solve(raise_error=False)
                    info = res.info
                    x = res.x
                iters += info.iter
                q[5:5 + k] = self.rho1
                if info.status in _SOLVED and np.all(np.isfinite(x)):
                    status = info.status
                else:
                    x, status = x_pen, st_pen
        return x, status, iters

    def _farkas(self, k, y):
        """True when the CBF duals prove {rows ≥ rhs, box} empty: with λ = max(−y_cbf, 0),
        max over the (F̃, M̃) box of (Σ λ_j a_j)·u < Σ λ_j rhs_j (rhs without the backoff)."""
        lam = -np.asarray(y[1:1 + k])
        np.maximum(lam, 0.0, out=lam)
        top = float(lam.max()) if k else 0.0
        if not top > 0.0:
            return False
        lam /= top
        w0 = float(lam @ self.Ax[0:k])
        wM = self._Mblk[:, 1:1 + k] @ lam
        box = (w0 * self._Fbox if w0 > 0.0 else 0.0) + float(np.abs(wM).sum())
        need = float(lam @ self.l[1:1 + k]) - self.backoff * float(lam.sum())
        return box < need - 1e-9 * (1.0 + abs(need))

    def to_physical(self, u):
        """(F, M (3,), δ) of a scaled solution (not clipped)."""
        return self.Fs * u[0], self.Ms * u[1:4], self.ds * u[4]
