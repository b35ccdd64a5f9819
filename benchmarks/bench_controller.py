"""Timing of SequentialController.step() with 0, 1, 10, 40 sensed obstacles.

Compared, in the same process and on the same input stream:

* ``step``        — the controller as shipped (persistent OSQP workspace, values updated in place,
                    warm start, closed-form shortcut when no CBF row is active);
* ``step/osqp``   — the same with the shortcut off (OSQP on every tick);
* ``rebuild``     — a baseline that assembles the same QPs with numpy/scipy every tick and calls
                    ``osqp.OSQP().setup`` afresh (same scaled formulation, same exact-penalty
                    logic: hard re-solve / high-price re-solve, each a fresh setup).

Input stream (:func:`input_stream`): a 1 kHz closed-loop flight along the §6.1 line (no obstacles
in the dynamics) and, at every tick, N spheres sensed around the vehicle (centre within the 2 m
range, surface 0.1–1.4 m away, radius 0.15–0.5 m), their pattern turning slowly, each closing
in at 0.6 m/s: some CBF rows are active, some QPs infeasible, as in a dense field.

    python benchmarks/bench_controller.py [--ticks 3000] [--rounds 3] [--quick]

Prints median / p99 per configuration (best of the interleaved rounds, the host being shared)
and the ratios rebuild / step.
"""
import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import osqp  # noqa: E402
import scipy.sparse as sp  # noqa: E402

from quadgen import kernels  # noqa: E402
from quadgen.controller import SequentialController  # noqa: E402
from quadgen.orientation_qp import OSQP_INF, OrientationQP, _SOLVED  # noqa: E402
from quadgen.params import Params  # noqa: E402
from quadgen.types import Reference  # noqa: E402


class RebuildOrientationQP(OrientationQP):
    """Same problem as OrientationQP, rebuilt with numpy and set up from scratch every call."""

    def _fresh(self, F_c, LgV, clf_rhs, G1, G2, rhs, k, rho, pin_slack):
        n = 5 + k
        Ms, Fs, ds = self.Ms, self.Fs, self.ds
        P = sp.diags(np.r_[1.0, (Ms / Ms[0]) ** 2, 1.0, np.full(k, self.rho2)], format="csc")
        q = np.r_[-F_c / Fs, 0.0, 0.0, 0.0, 0.0, np.full(k, 0.0 if pin_slack else rho)]
        m = 1 + k + 4 + k
        A = np.zeros((m, n))
        lo = np.full(m, -OSQP_INF)
        up = np.full(m, OSQP_INF)
        c = LgV * Ms
        nrm = np.sqrt(c @ c + ds * ds)
        A[0, 1:4] = c / nrm
        A[0, 4] = -ds / nrm
        up[0] = np.clip(clf_rhs / nrm, -1e12, 1e12)
        if k:
            g = np.column_stack([G1 * Fs, G2 * Ms])
            rn = np.sqrt((g * g).sum(1) + 1e-12)
            A[1:1 + k, 0:4] = g / rn[:, None]
            A[1:1 + k, 5:] = np.eye(k)
            lo[1:1 + k] = np.clip(rhs / rn, -self.reach, self.reach) + self.backoff
        A[1 + k:5 + k, 0:4] = np.eye(4)
        lo[1 + k], up[1 + k] = 0.0, self.F_max / Fs
        lo[2 + k:5 + k], up[2 + k:5 + k] = -1.0, 1.0
        if k:
            A[5 + k:, 5:] = np.eye(k)
            lo[5 + k:] = 0.0
            if pin_slack:
                up[5 + k:] = 0.0
        s = osqp.OSQP()
        s.setup(P, q, sp.csc_matrix(A), lo, up, verbose=False, eps_abs=self._eps, eps_rel=self._eps,
                max_iter=self.max_iter, polishing=True, check_termination=5)
        r = s.solve(raise_error=False)
        return np.r_[r.x[:5], np.zeros(self.N)] if r.x is not None else np.full(self.n, np.nan), r, s

    def solve(self, F_c, LgV, clf_rhs, G1, G2, rhs, k):
        x, r, s = self._fresh(F_c, LgV, clf_rhs, G1, G2, rhs, k, self.rho1, False)
        iters, status = r.info.iter, r.info.status
        self.certified_infeasible = self.hard_resolved = False
        if k and status in _SOLVED and float(r.x[5:5 + k].max()) > self.slack_tol:
            # same Farkas test as OrientationQP._farkas, on this fresh problem's data
            g = np.column_stack([G1 * self.Fs, G2 * self.Ms])
            rn = np.sqrt((g * g).sum(1) + 1e-12)
            A = g / rn[:, None]
            b = np.clip(rhs / rn, -self.reach, self.reach)
            lam = np.maximum(-r.y[1:1 + k], 0.0)
            w = lam @ A
            box = max(w[0], 0.0) * self._Fbox + np.abs(w[1:]).sum()
            if lam.max() > 0 and box < lam @ b - 1e-9 * (1 + abs(lam @ b)):
                self.certified_infeasible = True
            else:
                xh, rh, _ = self._fresh(F_c, LgV, clf_rhs, G1, G2, rhs, k, self.rho1, True)
                iters += rh.info.iter
                if rh.info.status in _SOLVED:
                    x, status, self.hard_resolved = xh, rh.info.status, True
            if not self.hard_resolved:
                xi, ri, _ = self._fresh(F_c, LgV, clf_rhs, G1, G2, rhs, k, self.rho_infeasible, False)
                iters += ri.info.iter
                if ri.info.status in _SOLVED:
                    x, status = xi, ri.info.status
        return x, status, iters


def make_rebuild_controller(params):
    p = params.with_overrides({"solver": {"inactive_shortcut": False}})
    ctl = SequentialController(p)
    oqp = RebuildOrientationQP(p)
    oqp._eps = p.solver.eps_abs
    ctl._oqp = oqp
    return ctl


def input_stream(n_obs, ticks, seed=0):
    """[(X, Reference, rows)] of a closed-loop line flight with n_obs spheres around the vehicle.

    The spheres sit at fixed distances (surface 0.1–1.4 m away, centre within the 2 m range),
    their pattern turning about the vertical at 0.5 rad/s around the vehicle, each moving toward
    it at 0.6 m/s: a smoothly changing, partly active and sometimes infeasible set of CBF rows.
    """
    p = Params.paper()
    ctl = SequentialController(p)
    J = np.diag(p.vehicle.J).copy()
    rng = np.random.default_rng(seed)
    rel = np.zeros((n_obs, 3))
    b = np.zeros(n_obs)
    for j in range(n_obs):
        r = rng.uniform(0.15, 0.5)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        rel[j] = d * min(rng.uniform(r + 0.1, r + 1.4), 2.0)
        b[j] = r * r
    X = np.zeros(18)
    X[0:3] = [0, 0, 1.5]
    X[6:15] = np.eye(3).ravel()
    out = []
    for k in range(ticks):
        t = k * 1e-3
        ref = Reference(x=[0, 0.75 * t, 1.5], v=[0, 0.75, 0], a=[0, 0, 0])
        c, s_ = np.cos(0.5 * t), np.sin(0.5 * t)
        Rz = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1.0]])
        d = rel @ Rz.T
        rows = np.zeros((n_obs, 12))
        rows[:, 0:3] = X[0:3] + d
        if n_obs:
            rows[:, 3:6] = X[3:6] - 0.6 * d / np.linalg.norm(d, axis=1)[:, None]
        rows[:, 9] = b
        out.append((X.copy(), ref, rows))
        cmd = ctl.step(t, X, ref, np.zeros((0, 12)))
        X = kernels.rk4_step(X, cmd.F, cmd.M, 1e-3, m=p.vehicle.m, J=J, g=p.vehicle.g)
    return out


def time_controller(ctl, stream, repeat=1):
    ctl.reset()
    for X, ref, rows in stream[:200]:  # warm-up (imports, caches)
        ctl.step(0.0, X, ref, rows)
    ts = []
    stats = {"optimal": 0, "relaxed": 0, "fallback": 0, "osqp_ticks": 0}
    for _ in range(repeat):
        ctl.reset()
        for k, (X, ref, rows) in enumerate(stream):
            t0 = time.perf_counter()
            cmd = ctl.step(k * 1e-3, X, ref, rows)
            ts.append(time.perf_counter() - t0)
            stats[cmd.status] += 1
            stats["osqp_ticks"] += cmd.info["solver_status"] != "closed_form"
    ts = np.array(ts) * 1e6
    return float(np.median(ts)), float(np.percentile(ts, 99)), stats


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--quick", action="store_true", help="500 ticks, 1 round, for a smoke run")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds; the best median is kept")
    args = ap.parse_args(argv)
    ticks = 500 if args.quick else args.ticks
    if args.quick:
        args.rounds = 1
    base = Params.paper()
    rows_out = []
    print(f"step() timing, {ticks} ticks per case (µs); default max_obstacles = {base.solver.max_obstacles}")
    print(f"{'N':>3} {'config':<22} {'median':>8} {'p99':>8}   statuses / ticks through OSQP")
    for n in (0, 1, 10, 40):
        stream = input_stream(n, ticks)
        params = base if n <= base.solver.max_obstacles else base.with_overrides({"solver": {"max_obstacles": 40}})
        cfgs = [("step", SequentialController(params)),
                ("step/osqp", SequentialController(params.with_overrides({"solver": {"inactive_shortcut": False}}))),
                ("rebuild", make_rebuild_controller(params))]
        if n > base.solver.max_obstacles:
            cfgs.insert(0, (f"step (cap {base.solver.max_obstacles})", SequentialController(base)))
        res = {}
        runs = {name: [] for name, _ in cfgs}
        for _ in range(args.rounds):  # interleaved rounds: the host is shared, keep the best median
            for name, ctl in cfgs:
                runs[name].append(time_controller(ctl, stream))
        for name, _ in cfgs:
            meds = [r[0] for r in runs[name]]
            best = int(np.argmin(meds))
            med, p99, st = runs[name][best]
            res[name] = (med, p99)
            print(f"{n:>3} {name:<22} {med:8.1f} {p99:8.1f}   {st}")
        rb = res["rebuild"]
        for name in ("step", "step/osqp"):
            print(f"{n:>3} ratio rebuild/{name:<10} median {rb[0] / res[name][0]:6.1f}x   p99 {rb[1] / res[name][1]:6.1f}x")
        rows_out.append((n, res))
    return rows_out


if __name__ == "__main__":
    main()
