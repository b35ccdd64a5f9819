"""``quadgen campaign static|dynamic|PATH.toml --seeds A:B [--workers N] [--scheduler ADDR] [--out DIR]``."""
import os
from pathlib import Path


def add_arguments(p):
    p.add_argument("scenario", help="built-in scenario name (static, dynamic) or a scenario TOML file")
    p.add_argument("--seeds", default="0:100", help="seeds A:B (B exclusive), A, or A,B,C (default 0:100)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="local worker processes (default: number of cores)")
    p.add_argument("--scheduler", default=None,
                   help="address of a Dask scheduler (tcp://host:8786) instead of local processes")
    p.add_argument("--out", default=None, help="campaign folder (default runs/campaign-SCENARIO)")
    p.add_argument("--no-plots", action="store_true", help="skip the clearance histogram")
    from .scenario import add_variant_arguments

    add_variant_arguments(p)


def run(args):
    from . import scenario as _scn
    from .campaign import parse_seeds, run_campaign

    scn = _scn.apply_variant_arguments(_scn.load(args.scenario), args)
    out = Path(args.out or f"runs/campaign-{scn.name}")
    seeds = parse_seeds(args.seeds)
    report = run_campaign(scn, seeds, out=out, workers=args.workers, scheduler=args.scheduler,
                          progress=True, plots=not args.no_plots)
    q = report["min_clearance_quantiles"]
    print(f"\ncampaign {report['scenario']}: {report['seeds']} seeds ({report['seeds_run']} run now) -> {out}")
    print(f"  collisions            {report['collisions']}  {report['collided_seeds'][:20]}")
    print(f"  min clearance (worst) {report['min_clearance_m']:.4f} m   "
          f"q1% {q.get('0.01', float('nan')):.4f}   median {q.get('0.5', float('nan')):.4f}")
    print(f"  relaxed step rate     {report['relaxed_step_rate']:.4%}   fallback steps {report['fallback_steps']}")
    print(f"  tracking RMS median   {report['tracking_rms_median_m']:.4f} m")
    spm = report["seeds_per_minute"]
    print(f"  wall time             {report['wall_time_s']:.1f} s" + (f"   {spm:.1f} seeds/min" if spm else ""))
    print(f"  report                {out / 'report.json'}")
    return 1 if report["collisions"] else 0
