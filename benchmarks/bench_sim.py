"""Wall time and real-time factor of the paper's two runs (15 s static, 12 s dynamic at 1 kHz).

    .venv/bin/python benchmarks/bench_sim.py [--seeds 0 1 2] [--repeat 3] [--profile]

Reports, per scenario, the best-of-`repeat` wall time of `quadgen.sim.run` (closed loop +
clearance post-processing), its real-time factor, and the split between the controller and the
simulator's own per-tick overhead (measured by replaying the run with a no-op controller).
`--profile` prints the top functions of one static run under cProfile.
"""
import argparse
import cProfile
import pstats
import sys
import time

import numpy as np

from quadgen import scenario as scn
from quadgen import sim
from quadgen.types import Command

TARGET_STATIC_S = 2.0


class _NoOp:
    """Hover command with the info the simulator logs: isolates the simulator's overhead."""

    def __init__(self, params):
        self.params = params
        m, g = params.vehicle.m, params.vehicle.g
        self._F = m * g
        self._M = np.zeros(3)
        self._Rc = np.eye(3)

    def step(self, t, state, ref, rows):
        n = len(rows)
        return Command(F=self._F, M=self._M, status="optimal",
                       info=dict(F_c=self._F, R_c=self._Rc, h=np.ones(n), kept=np.arange(n)))


def bench(name, seeds, repeat):
    sc = scn.load(name)
    rows = []
    for seed in seeds:
        best = None
        for _ in range(repeat):
            r = sim.run(sc, seed=seed)
            if best is None or r.summary["wall_time_s"] < best.summary["wall_time_s"]:
                best = r
        noop = min((sim.run(sc, seed=seed, controller=_NoOp(best.params)) for _ in range(repeat)),
                   key=lambda r: r.summary["wall_time_s"])
        s = best.summary
        rows.append((seed, s["wall_time_s"], s["realtime_factor"], noop.summary["wall_time_s"], s["steps"]))
    return sc, rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args(argv)
    sim.run(scn.load("static").replace(duration=0.2))  # warm up imports / OSQP setup
    ok = True
    print(f"{'scenario':<9} {'seed':>4} {'sim s':>6} {'ticks':>6} {'wall s':>7} {'RTF':>6} "
          f"{'sim overhead s':>14} {'µs/tick':>8}")
    for name in ("static", "dynamic"):
        sc, rows = bench(name, args.seeds, args.repeat)
        for seed, wall, rtf, over, steps in rows:
            print(f"{name:<9} {seed:>4} {sc.duration:>6.1f} {steps:>6} {wall:>7.3f} {rtf:>6.2f} "
                  f"{over:>14.3f} {1e6 * wall / steps:>8.1f}")
            if name == "static" and seed == sc.seed and wall > TARGET_STATIC_S:
                ok = False  # the target is the scenario as shipped (its default seed)
    seed0 = scn.load("static").seed
    verdict = ("met" if ok else "NOT met") if seed0 in args.seeds else "not measured (add its seed)"
    print(f"target: the 15 s static run (seed {seed0}) ≤ {TARGET_STATIC_S} s wall -> {verdict}")
    if args.profile:
        pr = cProfile.Profile()
        sc = scn.load("static")
        pr.enable()
        sim.run(sc, seed=args.seeds[0])
        pr.disable()
        pstats.Stats(pr, stream=sys.stdout).sort_stats("tottime").print_stats(20)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
