"""The sequential CBF-CLF-QP controller (paper §5 as interpreted in DESIGN §4).

One tick of :meth:`SequentialController.step`::

    disturbance estimate d̂  →  position QP (closed form)  →  f*  →  position barriers
    (projection if a row is violated)  →  T = f* + m g e3 (tilt-limited)  →  F_c = T·R e3, R_c
    Ω_c, Ω̇_c (attitude_reference.CommandRate)  →  attitude CLF V_R, LfV, LgV
    CBF terms of every reported obstacle (one batched kernel call)  →  keep ≤ max_obstacles
    orientation QP on the persistent OSQP workspace  →  F, M  →  clip  →  verify rows

Public API (fixed)::

    ctl = SequentialController(Params.paper())
    cmd = ctl.step(t, state, ref, obstacles)     # Command(F, M, status, info)
    ctl.reset()

``state``: a :class:`~quadgen.types.State` or the flat (18,) X = [x, v, R row-major, Ω].
``obstacles``: a list of :class:`~quadgen.types.Obstacle` or an (N, 12) float array of kernel
rows [xo, vo, ao, b = r², ḃ, b̈] (the fast path). ``step`` does not filter by range: the list is
what the sensor reports (see :mod:`quadgen.sensing`).

Status
------
``'optimal'``  every kept CBF row holds on the returned, clipped command:
               Γ1F + Γ2·M + Γ3 + γ_B ĥ^(2a+1) ≥ −1e-6 (checked here in physical units, not
               taken from the solver); ``info['slack']`` is all zeros.
``'relaxed'``  the hard problem has no solution inside the input bounds (paper Remark 4) and the
               exact-penalty slack is in use; ``info['slack']`` holds each row's violation
               max(0, −row) in physical units (ĥ̇ units, m²/s²); ``info['infeasible']`` is set
               when a Farkas certificate or OSQP proved the rows infeasible.
``'fallback'`` no QP solution could be used; ``info['fallback_reason']`` says why:
               * ``'invalid_state'`` — a non-finite state value, or R farther than
                 ``solver.R_project_tol`` from SO(3) (or a reflection): F = m g (hover), M = 0;
               * ``'solver'`` — OSQP did not converge (even after a cold restart) or returned a
                 non-finite point: its last iterate clipped to the bounds when finite,
                 otherwise the tracking-only command (F = clip(F_c), M = the exact CBF-free
                 torque of :func:`~quadgen.orientation_qp.clf_box_solution`).

Every returned command is finite, 0 ≤ F ≤ F_max and |M_i| ≤ M_max,i; ``cmd.M`` and the arrays
in ``info`` are fresh each tick. ``info`` holds F_c, R_c, Omega_c, Omega_c_dot, f_star, V_x, V_R,
V_R_dot, delta (the CLF relaxation the returned torque needs), e_R, e_Omega, h, rows, slack
(per kept obstacle), kept, dropped, touching, h_negative, iterations, solve_time, solver_status
(``'closed_form'`` when OSQP was not needed), position_cbf_active, position_cbf_feasible, and
h_position (per input obstacle) / h_speed when the position barriers are on.

Bad inputs (documented behaviour, tested in tests/test_controller_inputs.py)
---------------------------------------------------------------------------
* NaN/inf in the state: ``State`` itself refuses them (ValueError); a flat array or a mutated
  State reaching ``step`` gives ``'fallback'`` / ``'invalid_state'``.
* R not orthonormal: within 1e-6 used as is; up to ``solver.R_project_tol`` (max-abs of RᵀR − I)
  projected to the nearest rotation (``info['R_projected']`` = the error); beyond → fallback.
* Non-positive radius or non-finite obstacle data: ValueError (``Obstacle`` refuses them; on
  the array path ``step`` / the kernel raise, the message names the row or argument).
* More obstacles than ``solver.max_obstacles``: the ones with the smallest ĥ are kept;
  ``info['dropped']`` counts the others and ``info['kept']`` lists the kept input indices.
* An obstacle already touching or containing the vehicle, or ĥ < 0 on first detection: the row
  is kept; with a = 1 the odd power γ_B ĥ³ < 0 demands ĥ̇ > 0, pushing back into the safe set
  (``'relaxed'`` when the bounds do not allow it). ``info['touching']`` and
  ``info['h_negative']`` list such obstacles (indices into ``info['kept']``).

Design choices (numbers from this machine; see the issue-3 closing note)
------------------------------------------------------------------------
* Position QP: the closed form (exact). ``position.solver = "osqp"`` solves the same QP on a
  persistent workspace, agrees to 3e-10, and takes 39 µs against 1.5 µs; it is kept as the
  test oracle and an option.
* Position-level barriers (not in the paper; ``position.cbf = "none"`` is the paper's scheme).
  Per sensed obstacle an exponential CBF row of the virtual system m v' = f on
  h0 = ‖x − x_o‖² − β_p b (β_p = 1.3, roots −2.5, −2.5) and one speed row on v_max² − ‖v‖²
  (v_max = 1.6 m/s, rate 2), from ``kernels.position_cbf_batch`` / ``kernels.speed_cbf``. The
  tracking force of the position QP is kept when it satisfies every row (most ticks); otherwise it
  is replaced by its Q-projection onto the rows (:func:`~quadgen.position_qp.project_halfspaces`,
  exact, in C; with more than ``solver.max_obstacles`` obstacles the closest ones are kept), which
  relaxes the position CLF — tracking yields to
  safety — and ``info['position_cbf_active']`` is set (``info['position_cbf_feasible']`` False if
  the rows have no common point). Why: the orientation-level barrier alone acts on a newly
  sensed obstacle mostly through thrust (Γ1 F) — it cannot command the tilt needed to brake,
  because tilting is the position loop's job — and on static seeds 0–99 it went 'relaxed' and
  collided on 7 seeds ([14, 35, 63, 74, 90, 94, 95], worst −0.31 m). With f* braking/steering
  at the position level the static sweeps are collision-free (issue-5 note).
  The speed row bounds the entry speed (paper Remark 4): a head-on sphere of the largest radius
  (1 m) first seen at the sensing range r_s = 2 m starts with ψ1 = ḣ0 + α1 h0 ≥ 0 when
  2 r_s v ≤ α1 (r_s² − β_p b), i.e. v ≤ 2.5 (4 − 1.3)/4 = 1.69 m/s: hence v_max = 1.6. (Without
  a cap, catching up after a detour at 2.6 m/s met spheres with ĥ < 0 on first detection and
  collided.) The rate α_v = 2 (ḣ_v ≥ −α_v h_v): the plant follows f* only through the attitude
  loop (~0.3 s to tilt 30° under the 0.038 N m torque bound), so with α_v = 5 a catch-up surge
  after a release of the rows overshot the cap to 3 m/s (static seed 151, the one collision of
  static seeds 0–999 at α_v = 5: a sphere met with ĥ < 0, −0.83 m); at α_v = 2 the same seed
  peaks at 1.76 m/s with no relaxed tick. The first set (β_p = 1.5, roots −2, v_max = 1.2 — the bound for the orientation-level
  ĥ ≥ 0 at detection) left static seeds 1, 5, 7 1.2–1.4 m behind at 15 s, catching up at only
  0.45 m/s above the reference speed; the current set ends seeds 0–9 ≤ 0.71 m behind (seed 7;
  the others ≤ 0.18 m) and under the combined faults of issue 5 collided on 0 of static seeds
  0–99 (the first set: 1). Measured and rejected: a tangential "go around" bias of the projected
  force (fixed seed 1's head-on stall, but 5/100 collisions under faults), k1 = 10–12 (seeds 0–9
  < 0.3 m, but 2/100 nominal collisions).
* ``position.cbf_margin`` δ (m/s², default 0): the obstacle rows made robust to an unmodelled
  acceleration ‖d‖ ≤ δ of the virtual system (model mismatch, a sagging heavier vehicle). ψ2
  contains 2 r·(f/m + d), whose worst case is 2 r·f/m − 2‖r‖δ, so c_j becomes c_j − m δ ‖A_j‖
  (A_j = 2 r/m). Measured under the combined faults of issue 5 (10 % mass, 5 cm noise, 10 ms
  latency): δ = 1 removes both collisions of static seeds 0–199 (134, 149), but keeps the vehicle
  ~0.3 m from every sphere and leaves static seeds 1, 5, 7 1.2–3.6 m behind at 15 s — hence off by
  default.
* Disturbance observer (``position.observer_tau`` τ = 0.5 s, ``observer_max`` = 0.3 g; τ = 0
  switches it off): d̂ of m v' = F R e3 − m g e3 + m d (:meth:`SequentialController._observe`)
  enters the position level as m v' = f + m d̂ — the CLF QP (LfV + m LgV·d̂, cost from
  m (a_d − d̂)) and every position-barrier row (c + m A·d̂). ``info['d_hat']``. Why: under the
  combined faults (true mass 10 % above the model) the tracking loop, which has no integral
  action, sagged ~0.1 m and the heavier vehicle settled onto a sphere beneath it while every
  nominal row held (static seeds 134, 149 of 0–199 collided); with the observer both keep
  > 1.5 cm and nominal runs are unchanged to the millimetre (d̂ ≈ 0 without mismatch). τ: a mass
  error makes d proportional to the thrust vector, so d̂ is a lagged copy of the tilt; at
  τ = 0.1 s that delayed horizontal feedback grew into an oscillation while static seed 172 sat
  wedged between noisy spheres for 7 s, and it flew into one (−0.49 m); at τ = 0.5 s it stays put.
* Thrust: F_c = max(0, T·R e3), the commanded thrust vector projected on the current body axis
  (as in Lee, Leok & McClamroch's geometric controller; ``position.thrust_projection = false``
  gives DESIGN's F_c = ‖T‖). While the attitude is far from R_c (tens of degrees after an
  evasive manoeuvre under the 0.038 N m torque bound) ‖T‖ along the wrong axis accelerated the
  vehicle sideways; the projection keeps the delivered force T·b3 b3 from pointing away from T.
* Orientation QP: OSQP, one workspace, fixed sparsity for ``max_obstacles`` rows. When the exact
  CBF-free optimum (:func:`~quadgen.orientation_qp.clf_box_solution`) already satisfies every
  CBF row it is the QP's unique optimum and OSQP is skipped (``solver.inactive_shortcut``);
  OSQP runs on 17–29 % of the ticks of the static field (seeds 0, 1).
* Exact penalty: slack price 1e2 for speed and accuracy; a solve that still uses slack is either
  certified infeasible (Farkas, from the duals) or re-solved as the hard problem on the same
  workspace (slacks pinned to 0): the slack is zero whenever the hard problem is feasible.
* Ω_c: ``"difference"`` (filtered SO(3)-log difference of successive R_c). Measured on the §6.2
  circle without obstacles: final error 1 mm (flatness 1 mm, zero 3 mm); on static seeds 0–3
  all three give the same clearances (≥ 0.099 m) and final errors ≤ 2 cm; flatness costs ~2.5x
  the tick.
* Attitude CLF: eq. (3) form (kR Ψ + ½ e_Ωᵀ J e_Ω + ε2 e_R·e_Ω). Attitude steps of 10/30/60°:
  5 % settling 0.31–0.43 s, no overshoot; the best eq. (15) gains found (K2 = 3e-4, ε2 = 7.5e-4)
  do not settle within 2 s (40 % overshoot at 10°): eq. (15) weights e_R by J, and its positive
  definiteness bound ε2² < λmin(J) λmin(K2) caps the rate. In closed loop eq. (15) still flies the
  static seeds 0–3 safely but ends 5–6 cm off (eq. 3: ≤ 2 cm).
* Gains (the paper gives none): k1 = 4, ε1 = 1, η1 = 2.5 (with η1 < 2ε1/m so the min-norm force
  stays bounded), kR = 0.5, ε2 = 0.02, η2 = 25, λ1 = 1e-3, λ2 = 1e2; barrier β = 1.3, γ = 2,
  γ_B = 200, a = 1, σ: a1 = 0.95 (β−1) b 2/π, a2 = 0.5/r, a3 = 0; commanded tilt ≤ 60°.
"""
from __future__ import annotations

import math
import time

import numpy as np

from . import kernels
from .attitude_reference import CommandRate
from .orientation_qp import OrientationQP, clf_box_solution
from .params import Params, sigma_rows
from .position_qp import make_position_qp, project_halfspaces, thrust_vector_limit
from .types import Command, State, obstacle_rows

__all__ = ["SequentialController", "ROW_TOL"]

ROW_TOL = 1e-6  # a CBF row counts as holding when ≥ −ROW_TOL (physical units)
_I3 = np.eye(3)
_SOLVED = ("solved", "solved inaccurate")
_EMPTY = np.zeros(0)
_EMPTY3 = np.zeros((0, 3))
_EMPTY_I = np.zeros(0, dtype=int)
_perf = time.perf_counter


def _project_so3(R):
    U, _, Vt = np.linalg.svd(R)
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(U @ Vt))
    return np.ascontiguousarray(U @ D @ Vt)


class SequentialController:
    """Sequential CBF-CLF-QP controller; see the module docstring."""

    def __init__(self, params=None, *, backend=None):
        params = Params.paper() if params is None else params
        if not isinstance(params, Params):
            raise TypeError(f"params must be a quadgen.Params, got {type(params).__name__}")
        self.params = params
        k = kernels if backend is None else kernels.get_backend(backend)
        self._k_pos = k.position_clf
        self._k_cmd = k.attitude_command
        self._k_cbf = k.cbf_terms_batch
        veh, pos, att, bar, sol = params.vehicle, params.position, params.attitude, params.barrier, params.solver
        self.m = float(veh.m)
        self.g = float(veh.g)
        J = np.ascontiguousarray(veh.J, dtype=float)
        self.J = np.ascontiguousarray(np.diag(J)) if np.count_nonzero(J - np.diag(np.diag(J))) == 0 else J
        self.F_max = float(veh.F_max)
        self.M_max = np.asarray(veh.M_max, dtype=float).copy()
        self.k1, self.eps1 = float(pos.k1), float(pos.eps1)
        self.max_tilt = float(pos.max_tilt_deg)
        self._tan_tilt = math.tan(math.radians(self.max_tilt)) if self.max_tilt > 0.0 else None
        self.eta2 = float(att.eta2)
        self.eps2 = float(att.eps2)
        if att.clf == "eq15":
            self._k_att = k.attitude_clf_eq15
            self._att_kw = dict(J=self.J, K2=np.ascontiguousarray(att.K2, dtype=float), eps2=self.eps2)
        else:
            self._k_att = k.attitude_clf_eq3
            self._att_kw = dict(J=self.J, kR=float(att.kR), eps2=self.eps2)
        self.beta, self.gamma, self.gamma_B = float(bar.beta), float(bar.gamma), float(bar.gamma_B)
        self.power = 2.0 * float(bar.a) + 1.0
        self._cube = self.power == 3.0
        self.N_max = int(sol.max_obstacles)
        self.R_project_tol = float(sol.R_project_tol)
        self._barrier = bar
        self._lambda2 = float(att.lambda2)
        self._pos_qp = make_position_qp(params)
        self._pcbf = pos.cbf == "ecbf"
        self._pcbf_beta = float(pos.cbf_beta)
        self._pcbf_a1, self._pcbf_a2 = float(pos.cbf_alpha1), float(pos.cbf_alpha2)
        self._Qinv_pos = np.ascontiguousarray(np.linalg.inv(np.asarray(pos.Q, dtype=float)))
        self._v_max = float(pos.v_max)
        self._k_pcbf = k.position_cbf_batch
        self._k_vcbf = k.speed_cbf
        self._v_alpha = float(pos.v_alpha)
        self._thrust_proj = bool(pos.thrust_projection)
        self._pcbf_margin = float(pos.cbf_margin)
        self._dob_tau = float(pos.observer_tau)
        self._dob_max = float(pos.observer_max) * float(params.vehicle.g)
        self._oqp = OrientationQP(params)
        self._Fs = self._oqp.Fs
        self._Fs2 = self._Fs * self._Fs
        self._Ms2 = self.M_max * self.M_max
        self._sig_scaled = bar.sigma_rule == "scaled"
        self._sig_c1 = bar.kappa * (bar.beta - 1.0) * 2.0 / math.pi
        self._sig_a2_radius = bar.a2_scaling == "radius"
        self._sig_a2 = float(bar.a2)
        self._sig_a3 = float(bar.a3)
        self._backoff = float(sol.backoff)
        self._shortcut = bool(sol.inactive_shortcut)
        self._zero_dual = True
        self._rate = CommandRate(att.omega_c, att.omega_c_tau, g=self.g)
        self._hover = min(self.m * self.g, self.F_max)
        self.reset()

    # ------------------------------------------------------------------ public
    def reset(self):
        """Forget all history: Ω_c filter, OSQP warm start, tick counter."""
        self._rate.reset()
        self._oqp.reset()
        self._dob_last = None
        self._d_hat = np.zeros(3)
        self._stale = False
        self.ticks = 0

    def step(self, t, state, ref, obstacles=()):
        """One control tick; returns a :class:`~quadgen.types.Command` (see module docstring)."""
        t = float(t)
        self.ticks += 1
        if type(state) is State or isinstance(state, State):
            x, v, R, W = state.x, state.v, state.R, state.Omega
        else:
            X = state if (type(state) is np.ndarray and state.dtype == np.float64
                          and state.flags.c_contiguous) else np.ascontiguousarray(state, dtype=float)
            if X.shape != (18,):
                raise ValueError(f"state must be a quadgen.State or a flat (18,) array, got shape {X.shape}")
            x, v, R, W = X[0:3], X[3:6], X[6:15].reshape(3, 3), X[15:18]
        if type(obstacles) is np.ndarray:
            rows = obstacles if (obstacles.dtype == np.float64 and obstacles.flags.c_contiguous) else \
                np.ascontiguousarray(obstacles, dtype=float)
            if rows.ndim != 2 or rows.shape[1] != 12:
                raise ValueError(f"obstacle array must have shape (N, 12), got {rows.shape}")
        else:
            rows = obstacle_rows(list(obstacles))
        try:
            return self._tick(t, x, v, R, W, ref, rows, {})
        except ValueError:
            # the kernels validate finiteness and SO(3) membership; diagnose here (slow path)
            if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v)) and np.all(np.isfinite(R))
                    and np.all(np.isfinite(W))):
                return self._invalid("non-finite state")
            err = float(np.abs(R.T @ R - _I3).max())
            det = float(np.linalg.det(R))
            if err <= 1e-6 and det > 0.0:
                raise  # not the state: bad obstacle data or reference
            if err > self.R_project_tol or det <= 0.0:
                return self._invalid(f"R is not a rotation (max|RᵀR − I| = {err:.3g}, det R = {det:.3g})")
            return self._tick(t, x, v, _project_so3(R), W, ref, rows, {"R_projected": err})

    def _tick(self, t, x, v, R, W, ref, rows, info):
        m, g = self.m, self.g
        mg = m * g
        # ---------------- position level
        pc = self._k_pos(x, v, ref.x, ref.v, ref.a, m=m, k1=self.k1, eps1=self.eps1)
        d_hat = self._observe(t, v, R) if self._dob_tau > 0.0 else None
        if d_hat is None:
            f_star, pos_active, pos_feasible = self._pos_qp.solve(pc.V, pc.LfV, pc.LgV, ref.a)
        else:  # m v' = f + m d̂: V̇ = LgV·f + (LfV + m LgV·d̂), cost from m (a_d − d̂)
            f_star, pos_active, pos_feasible = self._pos_qp.solve(
                pc.V, pc.LfV + m * float(pc.LgV @ d_hat), pc.LgV, ref.a - d_hat)
            info["d_hat"] = d_hat
        n_in = rows.shape[0]
        pcbf_active = False
        pcbf_feasible = True
        if self._pcbf:
            # position-level barriers of m v' = f (symbolic/position_barrier.py): rows A f + c ≥ 0;
            # f* is kept when it satisfies them (the usual case), else projected onto them
            PA = Pc = None
            if n_in:
                pb = self._k_pcbf(x, v, rows, m=m, beta=self._pcbf_beta, alpha1=self._pcbf_a1,
                                  alpha2=self._pcbf_a2)
                PA, Pc = pb.A, pb.c
                if self._pcbf_margin > 0.0:  # robust to an unmodelled acceleration ‖d‖ ≤ δ (docstring)
                    Pc = Pc - (m * self._pcbf_margin) * np.sqrt(np.einsum("ij,ij->i", PA, PA))
                info["h_position"] = pb.h
                if n_in > self.N_max:  # like the orientation level: the max_obstacles closest rows
                    near = np.argpartition(pb.h, self.N_max - 1)[:self.N_max]
                    PA, Pc = PA[near], Pc[near]
            if self._v_max > 0.0:
                sb = self._k_vcbf(v, m=m, v_max=self._v_max, alpha=self._v_alpha)
                info["h_speed"] = sb.h
                if PA is None:
                    PA, Pc = sb.A.reshape(1, 3), np.array([sb.c])
                else:
                    PA, Pc = np.vstack((PA, sb.A)), np.append(Pc, sb.c)
            if PA is not None and d_hat is not None:  # rows on the force f + m d̂
                Pc = Pc + m * (PA @ d_hat)
            if PA is not None and float((PA @ f_star + Pc).min()) < 0.0:
                f_star, pcbf_feasible = project_halfspaces(f_star, self._Qinv_pos, np.ascontiguousarray(PA), Pc)
                pcbf_active = True
        fx, fy, fz = f_star.tolist()
        Tx, Ty, Tz, limited = thrust_vector_limit(fx, fy, fz + mg, m, g, self._tan_tilt)
        Tn2 = Tx * Tx + Ty * Ty + Tz * Tz
        if Tn2 < 1e-18:  # only without a tilt limit: no thrust direction, keep upright
            Tx, Ty, Tz, Tn2, limited = 0.0, 0.0, 1e-9, 1e-18, True
        yaw = ref.yaw
        p = Tx * math.cos(yaw) + Ty * math.sin(yaw)
        if Tn2 - p * p < 1e-12 * Tn2:  # b3c ∥ b1d (tilt 90° toward the heading): turn b1d by 90°
            yaw += 0.5 * math.pi
        if limited:
            f_star = np.array([Tx, Ty, Tz - mg])
        ac = self._k_cmd(f_star, yaw, m=m, g=g)
        F_c, R_c = ac.F_c, ac.R_c
        Wc, Wcd = self._rate.update(t, R_c, ref)
        # ---------------- attitude CLF (validates R, Ω)
        at = self._k_att(R, W, R_c, Wc, Wcd, **self._att_kw)
        if self._thrust_proj:  # F_c = max(0, T·R e3): module docstring; R is validated now
            F_c = max(0.0, Tx * R[0, 2] + Ty * R[1, 2] + Tz * R[2, 2])
        LgV = at.LgV
        clf_rhs = -(at.LfV + self.eta2 * at.V)
        # ---------------- barriers
        kept = None
        if n_in:
            b = rows[:, 9]
            if not float(b.min()) > 0.0:
                j = int(np.flatnonzero(~(b > 0.0))[0])
                raise ValueError(f"obstacle row {j}: radius² (column 9) must be finite and > 0, got {b[j]}")
            if self._sig_scaled:
                sig = np.empty((n_in, 3))
                np.multiply(b, self._sig_c1, out=sig[:, 0])
                if self._sig_a2_radius:
                    np.divide(self._sig_a2, np.sqrt(b), out=sig[:, 1])
                else:
                    sig[:, 1] = self._sig_a2
                sig[:, 2] = self._sig_a3
                clamped = None
            else:
                sig, clamped = sigma_rows(self._barrier, b)
            cb = self._k_cbf(x, v, R, W, rows, sig, m=m, J=self.J, g=g, beta=self.beta, gamma=self.gamma)
            h, G1, G2, G3, cb_g = cb.h, cb.Gamma1, cb.Gamma2, cb.Gamma3, cb.g_hat
            rk = rows
            if n_in > self.N_max:
                kept = np.argpartition(h, self.N_max - 1)[:self.N_max]
                kept.sort()
                h, G1, G2, G3, rk = h[kept], G1[kept], G2[kept], G3[kept], rows[kept]
                cb_g = cb_g[kept]
                if clamped is not None:
                    clamped = clamped[kept]
            hp = h * h * h if self._cube else np.sign(h) * np.abs(h) ** self.power
            rhs = -(G3 + self.gamma_B * hp)
            k = h.shape[0]
            if clamped is not None and clamped.any():
                info["sigma_clamped"] = np.flatnonzero(clamped)
        else:
            k = 0
            h = G1 = G3 = rhs = hp = _EMPTY
            G2 = _EMPTY3
        info["dropped"] = n_in - k
        # ---------------- orientation QP
        t0 = _perf()
        F0 = 0.0 if F_c < 0.0 else (self.F_max if F_c > self.F_max else F_c)
        M0, d0 = clf_box_solution(-clf_rhs, LgV, self.M_max, self._lambda2)
        use_qp = True
        row = None
        if k:
            row = G1 * F0 + G2 @ M0 - rhs  # CBF rows at the CBF-free optimum
        if self._shortcut:
            # the CBF-free optimum is the QP's unique optimum when it already satisfies every
            # CBF row (with the QP's own margin): then OSQP would only reproduce it
            if k == 0:
                use_qp = False
            else:
                rn = np.sqrt(G1 * G1 * self._Fs2 + (G2 * G2) @ self._Ms2)
                use_qp = bool((row < self._backoff * rn).any())
        status = "optimal"
        if use_qp:
            if self._stale:  # the last tick skipped OSQP: start from this tick's CBF-free optimum
                self._oqp.warm_start_at(F0, M0, d0, self._zero_dual)
                self._stale = False
            u, qstat, iters = self._oqp.solve(F_c, LgV, clf_rhs, G1, G2, rhs, k)
            if self._oqp.certified_infeasible:
                info["infeasible"] = True  # the hard CBF rows have no solution within the bounds
            F = self._Fs * float(u[0])
            if F == F and math.isfinite(F) and math.isfinite(float(u[1] + u[2] + u[3] + u[4])):
                F = 0.0 if F < 0.0 else (self.F_max if F > self.F_max else F)
                Mmax = self.M_max
                M = np.minimum(np.maximum(Mmax * u[1:4], -Mmax), Mmax)
                if qstat not in _SOLVED:
                    status = "fallback"
                    info["fallback_reason"] = "solver"
            else:  # no usable point: the tracking-only command
                status = "fallback"
                info["fallback_reason"] = "solver"
                F, M = F0, M0
        else:
            F, M, qstat, iters = F0, M0, "closed_form", 0
            self._stale = True
        solve_time = _perf() - t0
        # ---------------- verify rows in physical units
        if k:
            if use_qp:
                row = G1 * F + G2 @ M - rhs
            slack = -row
            if float(slack.max()) > ROW_TOL:
                if status == "optimal":
                    status = "relaxed"
                slack[slack <= ROW_TOL] = 0.0
            else:
                slack[:] = 0.0
            if float(cb_g.min()) < 0.0:  # touching ⇒ ĝ < 0 (by (8)); check only then
                d = x - rk[:, 0:3]
                touching = np.flatnonzero(np.einsum("ij,ij->i", d, d) <= rk[:, 9])
            else:
                touching = _EMPTY_I
            hneg = np.flatnonzero(h < 0.0) if float(h.min()) < 0.0 else _EMPTY_I
        else:
            slack = row = _EMPTY
            touching = hneg = _EMPTY_I
        V_R_dot = at.LfV + float(LgV @ M)
        # δ of the returned command: the CLF relaxation it actually needs (the QP's own δ equals
        # this at its optimum, up to the solver tolerance)
        delta = V_R_dot + self.eta2 * at.V
        if delta < 0.0:
            delta = 0.0
        info.update(
            F_c=F_c, R_c=R_c, Omega_c=Wc, Omega_c_dot=Wcd, f_star=f_star, tilt_limited=limited,
            position_constraint_active=pos_active, position_feasible=pos_feasible,
            position_cbf_active=pcbf_active, position_cbf_feasible=pcbf_feasible,
            V_x=pc.V, V_R=at.V, V_R_dot=V_R_dot, delta=delta, e_R=at.e_R, e_Omega=at.e_Omega,
            h=h, rows=row, slack=slack, kept=(np.arange(k) if kept is None else kept),
            touching=touching, h_negative=hneg, n_obstacles=n_in,
            iterations=iters, solve_time=solve_time, solver_status=qstat,
        )
        if self._dob_tau > 0.0:
            self._dob_last = (t, v.copy(), F, R[:, 2].copy())
        return Command(F=F, M=M, status=status, info=info)

    # ------------------------------------------------------------------ helpers
    def _observe(self, t, v, R):
        """Disturbance observer of the translational model m v' = F R e3 − m g e3 + m d
        (eq. 5 with an unmodelled acceleration d: mass mismatch, drag, wind): the residual of the
        measured acceleration (v − v_prev)/Δt against the model with the thrust F_prev applied
        over the last tick along the mean body axis, low-passed with time constant τ and limited
        to ‖d̂‖ ≤ d_max. Returns d̂ (3,); zero until two consecutive ticks ≤ 50 ms apart."""
        last = self._dob_last
        if last is not None:
            t0, v0, F0, b0 = last
            dt = t - t0
            if 0.0 < dt <= 0.05:
                b = 0.5 * (b0 + R[:, 2])
                a_model = (F0 / self.m) * b
                a_model[2] -= self.g
                resid = (v - v0) / dt - a_model
                k = dt / (self._dob_tau + dt)
                d = self._d_hat + k * (resid - self._d_hat)
                n = float(np.sqrt(d @ d))
                if not np.isfinite(n):
                    d = np.zeros(3)
                elif n > self._dob_max:
                    d *= self._dob_max / n
                self._d_hat = d
        return self._d_hat

    def _invalid(self, why):
        self._dob_last = None  # no valid measurement this tick: restart the residual
        info = dict(fallback_reason="invalid_state", error=why, h=np.zeros(0), slack=np.zeros(0),
                    kept=np.zeros(0, dtype=int), dropped=0, iterations=0, solve_time=0.0)
        return Command(F=self._hover, M=np.zeros(3), status="fallback", info=info)
