"""Campaign throughput: seeds per minute with 1 and 2 local workers (same seeds, same process).

    .venv/bin/python benchmarks/bench_campaign.py [--scenario static] [--seeds 8] [--duration 15]

Each configuration runs the same seeds into a fresh folder; the table prints seeds/min, the
speed-up of N workers over 1 worker and the parallel efficiency. The machine's other load
shows in the numbers: run it on an idle machine for a clean ratio.
"""
import argparse
import os
import tempfile
import time

from quadgen import campaign
from quadgen import scenario as scn


def measure(scenario, seeds, workers):
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        rep = campaign.run_campaign(scenario, seeds, out=out, workers=workers, plots=False)
        wall = time.perf_counter() - t0
    return 60.0 * len(seeds) / wall, wall, rep


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="static")
    p.add_argument("--seeds", type=int, default=8, help="seeds per configuration (default 8)")
    p.add_argument("--duration", type=float, default=None, help="override the scenario duration (s)")
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = p.parse_args(argv)
    sc = scn.load(args.scenario)
    if args.duration:
        sc = sc.replace(duration=args.duration)
    seeds = list(range(args.seeds))
    print(f"campaign throughput: {sc.name}, {len(seeds)} seeds of {sc.duration:g} s, {os.cpu_count()} cores")
    print(f"{'workers':>8} {'wall s':>9} {'seeds/min':>10} {'speed-up':>9} {'efficiency':>11} {'collisions':>11}")
    base = None
    for w in args.workers:
        spm, wall, rep = measure(sc, seeds, w)
        base = spm if base is None else base
        print(f"{w:>8} {wall:>9.2f} {spm:>10.2f} {spm / base:>9.2f} {spm / base / w:>11.2f} {rep['collisions']:>11}")


if __name__ == "__main__":
    main()
