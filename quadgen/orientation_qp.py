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

__all__ = ["OrientationQP", "silence_c_stdout"]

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
        self.rho1_max = float(sol.slack_linear_max)
        self.rho_factor = 10.0
        self.slack_tol = 10.0 * float(sol.eps_abs)
        self.rho2 = float(sol.slack_quadratic)
        self.backoff = float(sol.backoff)
        self.reach = float(np.sqrt((self.F_max / self.Fs) ** 2 + 3.0) + 1.0)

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
        self.reset()

    def reset(self):
        """Forget the warm start (next solve starts from zero)."""
        if self._raw is not None:
            self._raw.warm_start(np.zeros(self.n), np.zeros(self.m_rows))
        else:
            self._osqp.warm_start(x=np.zeros(self.n), y=np.zeros(self.m_rows))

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
        else:
            self._osqp.update(q=q, l=l, u=uu, Ax=Ax)
            res = self._osqp.solve(raise_error=False)
            info = res.info
            x = res.x
        iters = info.iter
        status = info.status
        # exact penalty: a slack in use at price ρ1 may only mean ρ1 is below the row's multiplier;
        # raise the price (a q update, no refactorisation) until the slack vanishes or ρ1_max
        if k and status in _SOLVED and float(x[5:5 + k].max()) > self.slack_tol:
            rho = self.rho1
            while rho < self.rho1_max:
                rho = min(rho * self.rho_factor, self.rho1_max)
                q[5:5 + k] = rho
                if raw is not None:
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
                status = info.status
                if status not in _SOLVED or float(x[5:5 + k].max()) <= self.slack_tol:
                    break
            q[5:5 + k] = self.rho1
        return x, status, iters

    def to_physical(self, u):
        """(F, M (3,), δ) of a scaled solution (not clipped)."""
        return self.Fs * u[0], self.Ms * u[1:4], self.ds * u[4]
