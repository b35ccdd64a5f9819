"""``quadgen simulate static|dynamic|PATH.toml [--seed N] [--duration S] [--out DIR] [--no-plots]``

Runs one closed-loop experiment (DESIGN §5, paper §6) and writes into the run folder
(default ``runs/<scenario>-seed<N>``): ``summary.json``, ``log.npz``, ``scenario.json`` and,
unless ``--no-plots``, the figures (fig4/fig6 snapshots, fig5 errors, inputs, barriers) and
``animation.gif`` (+ ``animation.mp4`` when ffmpeg is available).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def add_arguments(parser):
    parser.add_argument("scenario", help="'static', 'dynamic' or the path of a scenario TOML file")
    parser.add_argument("--seed", type=int, default=None, help="obstacle-field seed (default: the scenario's)")
    parser.add_argument("--duration", type=float, default=None, help="simulated time in s (default: the scenario's)")
    parser.add_argument("--out", type=Path, default=None, help="run folder (default runs/<scenario>-seed<N>)")
    parser.add_argument("--no-plots", action="store_true", help="skip figures and animation")
    parser.add_argument("--no-animation", action="store_true", help="figures only, no GIF/MP4")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    from .scenario import add_variant_arguments

    add_variant_arguments(parser)


def _fmt(v, unit="", nd=3):
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "YES" if v else "no"
    if isinstance(v, float):
        return f"{v:.{nd}f}{unit}"
    return f"{v}{unit}"


def format_summary(s, out_dir=None, files=()):
    rows = [
        ("scenario", f"{s['scenario']}  (seed {s['seed']}, {s['duration_s']:.2f} s, {s['steps']} ticks "
                     f"at {s.get('control_hz', 0):g} Hz)"),
        ("collided", _fmt(s["collided"])),
        ("min clearance", _fmt(s["min_clearance_m"], " m")
         + (f"  at t = {s['min_clearance_time_s']:.2f} s" if s.get("min_clearance_time_s") is not None else "")),
        ("tracking RMS", _fmt(s["tracking_rms_m"], " m", 4)
         + (f"   (after 3 s: {s['tracking_rms_after_3s_m']:.4f} m)" if s.get("tracking_rms_after_3s_m") is not None else "")),
        ("final error", _fmt(s["final_error_m"], " m", 4)),
        ("max attitude error", _fmt(s["attitude_error_max_rad"], " rad")),
        ("extremes", f"min altitude {_fmt(s.get('min_altitude_m'), ' m', 2)}, max speed "
                     f"{_fmt(s.get('max_speed_mps'), ' m/s', 2)}, max thrust {_fmt(s.get('max_thrust_N'), ' N', 1)}"),
        ("QP status", f"{s['steps'] - s['relaxed_steps'] - s['fallback_steps']} optimal, "
                      f"{s['relaxed_steps']} relaxed, {s['fallback_steps']} fallback"),
        ("obstacles", f"{s.get('obstacles', 0)} in the field, at most {s.get('obstacles_sensed_max', 0)} sensed at once"),
        ("wall time", f"{s['wall_time_s']:.2f} s  (real-time factor {s['realtime_factor']:.1f}x)"),
    ]
    width = max(len(k) for k, _ in rows)
    lines = [f"  {k:<{width}}  {v}" for k, v in rows]
    if out_dir is not None:
        lines.append(f"  {'written to':<{width}}  {out_dir}/")
        for f in files:
            lines.append(f"  {'':<{width}}    {Path(f).name}")
    return "\n".join(lines)


def run(args):
    from . import scenario as scn
    from . import sim

    try:
        sc = scn.apply_variant_arguments(scn.load(args.scenario), args)
    except (FileNotFoundError, ValueError, RuntimeError) as e:
        print(f"quadgen simulate: {e}", file=sys.stderr)
        return 2
    if args.duration is not None:
        if args.duration <= 0:
            print("quadgen simulate: --duration must be > 0", file=sys.stderr)
            return 2
        sc = sc.replace(duration=args.duration)
    seed = sc.seed if args.seed is None else args.seed
    out = args.out if args.out is not None else Path("runs") / f"{sc.name}-seed{seed}"

    result = sim.run(sc, seed=seed, progress=not args.quiet)
    paths = result.save(out)
    files = [paths["summary"], paths["log"], paths["scenario"]]
    if not args.no_plots:
        from . import plots

        veh = result.params.vehicle
        kw = dict(F_max=float(veh.F_max), M_max=np.asarray(veh.M_max, dtype=float))
        figs = plots.write_all(result.log, out, name=f"{sc.name} (seed {seed})", snapshot_times=sc.snapshots,
                               animate_run=not args.no_animation, progress=not args.quiet, **kw)
        files += list(figs.values())
    print(format_summary(result.summary, out, files))
    return 1 if result.summary["collided"] else 0
