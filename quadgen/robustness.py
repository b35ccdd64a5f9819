"""How safety degrades under faults: one campaign per fault level, one table and figure.

``quadgen robustness static|dynamic|PATH.toml --seeds 0:50 [--workers N] [--out DIR]`` runs, for
each knob of :mod:`quadgen.faults` at each level of ``DEFAULT_GRID`` (one knob at a time, the
others at "no fault"), plus the ``COMBINED`` case, a resumable campaign in
``DIR/<label>/``; then writes ``DIR/robustness.json``, ``DIR/robustness.csv`` and
``DIR/robustness.png`` (collision rate and worst clearance against each knob's level).
"""
import csv
import json
import os
from pathlib import Path

DEFAULT_GRID = {
    "position_noise_m": (0.02, 0.05, 0.10),
    "velocity_noise_mps": (0.05, 0.2),
    "latency_s": (0.01, 0.02, 0.05),
    "drop_probability": (0.1, 0.3),
    "mass_factor": (0.9, 1.1, 1.2),
    "inertia_factor": (0.8, 1.25),
    "actuator_tau_s": (0.01, 0.03),
}
# the combined case: 10 % mass error, 5 cm sensor noise, 10 ms latency together
COMBINED = {"mass_factor": 1.1, "position_noise_m": 0.05, "latency_s": 0.01}
COLUMNS = ("label", "knob", "level", "seeds", "collisions", "collision_rate", "min_clearance_m",
           "clearance_q01_m", "relaxed_step_rate", "fallback_steps", "tracking_rms_median_m")


def configurations(grid=None, combined=True):
    """[(label, knob, level, faults dict)] with the fault-free baseline first."""
    grid = DEFAULT_GRID if grid is None else grid
    confs = [("nominal", "none", 0.0, {})]
    for knob, levels in grid.items():
        for level in levels:
            confs.append((f"{knob}={level:g}", knob, float(level), {knob: float(level)}))
    if combined:
        confs.append(("combined", "combined", 1.0, dict(COMBINED)))
    return confs


def run_robustness(scenario, seeds, *, out, workers=1, scheduler=None, grid=None, combined=True,
                   progress=False):
    """Run every configuration's campaign into ``out``; returns the list of table rows."""
    from . import scenario as _scn
    from .campaign import run_campaign

    if not isinstance(scenario, _scn.Scenario):
        scenario = _scn.load(scenario)
    out = Path(out)
    rows = []
    for label, knob, level, faults in configurations(grid, combined):
        merged = dict(scenario.faults)
        merged.update(faults)
        rep = run_campaign(scenario.replace(faults=merged), seeds, out=out / label, workers=workers,
                           scheduler=scheduler, progress=progress, plots=False)
        q = rep["min_clearance_quantiles"]
        rows.append({"label": label, "knob": knob, "level": level, "seeds": rep["seeds"],
                     "collisions": rep["collisions"], "collision_rate": rep["collision_rate"],
                     "min_clearance_m": rep["min_clearance_m"], "clearance_q01_m": q.get("0.01"),
                     "relaxed_step_rate": rep["relaxed_step_rate"], "fallback_steps": rep["fallback_steps"],
                     "tracking_rms_median_m": rep["tracking_rms_median_m"], "faults": merged,
                     "collided_seeds": rep["collided_seeds"]})
    (out / "robustness.json").write_text(json.dumps({"scenario": scenario.name, "rows": rows}, indent=2) + "\n")
    with open(out / "robustness.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([r[c] for c in COLUMNS])
    plot(rows, out / "robustness.png", title=f"{scenario.name}: {rows[0]['seeds']} seeds per level")
    return rows


def plot(rows, path, title=""):
    """Collision rate and worst clearance per knob against its level (nominal at level 'none')."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    knobs = [k for k in dict.fromkeys(r["knob"] for r in rows) if k not in ("none", "combined")]
    nominal = next((r for r in rows if r["knob"] == "none"), None)
    fig, axes = plt.subplots(2, len(knobs) or 1, figsize=(2.6 * max(len(knobs), 1), 5), dpi=110, squeeze=False)
    for j, knob in enumerate(knobs):
        rs = [r for r in rows if r["knob"] == knob]
        base = 1.0 if knob.endswith("factor") else 0.0
        lv = [base] + [r["level"] for r in rs]
        cr = [nominal["collision_rate"] if nominal else 0.0] + [r["collision_rate"] for r in rs]
        mc = [nominal["min_clearance_m"] if nominal else None] + [r["min_clearance_m"] for r in rs]
        order = sorted(range(len(lv)), key=lv.__getitem__)
        axes[0, j].plot([lv[i] for i in order], [100 * cr[i] for i in order], "o-", color="red")
        axes[1, j].plot([lv[i] for i in order], [mc[i] if mc[i] is not None else float("nan") for i in order],
                        "o-", color="0.2")
        axes[1, j].axhline(0.0, color="red", lw=0.8)
        axes[1, j].set_xlabel(knob, fontsize=8)
        axes[0, j].set_ylim(bottom=0)
    axes[0, 0].set_ylabel("collision rate [%]")
    axes[1, 0].set_ylabel("worst clearance [m]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def add_arguments(p):
    p.add_argument("scenario", help="built-in scenario name (static, dynamic) or a scenario TOML file")
    p.add_argument("--seeds", default="0:50", help="seeds per level, A:B (default 0:50)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="local worker processes")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address instead of local processes")
    p.add_argument("--out", default=None, help="output folder (default runs/robustness-SCENARIO)")
    p.add_argument("--combined-only", action="store_true",
                   help="only the nominal and the combined case (10%% mass, 5 cm noise, 10 ms latency)")


def run(args):
    from . import scenario as _scn
    from .campaign import parse_seeds

    sc = _scn.load(args.scenario)
    out = Path(args.out or f"runs/robustness-{sc.name}")
    rows = run_robustness(sc, parse_seeds(args.seeds), out=out, workers=args.workers,
                          scheduler=args.scheduler, grid={} if args.combined_only else None, progress=True)
    print(f"\nrobustness {sc.name}: {rows[0]['seeds']} seeds per level -> {out}")
    print(f"  {'configuration':<26} {'collisions':>10} {'rate':>7} {'worst clearance':>16} {'relaxed':>8} {'fallback':>9}")
    for r in rows:
        mc = r["min_clearance_m"]
        print(f"  {r['label']:<26} {r['collisions']:>10} {100 * r['collision_rate']:>6.1f}% "
              f"{(f'{mc:.4f} m' if mc is not None else '-'):>16} {100 * r['relaxed_step_rate']:>7.2f}% "
              f"{r['fallback_steps']:>9}")
    return 0
