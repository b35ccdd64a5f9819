"""Safety campaigns: many seeded closed-loop runs of one scenario, in parallel, resumable.

A campaign folder holds one ``seeds/seed_NNNNNN.json`` (the run's summary.json) per finished
seed, written atomically, so an interrupted campaign resumes where it stopped; ``results.csv``
(one row per seed), ``report.json`` (the aggregate) and ``clearance_hist.png``.

Execution: a local process pool (``workers`` processes) by default, or a Dask distributed
cluster when ``scheduler`` is the address of a running ``dask scheduler`` (start one with
``dask scheduler`` and attach workers with ``dask worker tcp://HOST:8786 --nthreads 1``).
"""
import csv
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

RESULT_COLUMNS = (
    "seed", "collided", "min_clearance_m", "relaxed_steps", "fallback_steps", "steps",
    "tracking_rms_m", "final_error_m", "attitude_error_max_rad", "wall_time_s",
)
QUANTILES = (0.0, 0.001, 0.01, 0.05, 0.25, 0.5)


def parse_seeds(text):
    """'A:B' -> range(A, B) (B exclusive), 'A' -> [A], 'A,B,C' -> those seeds."""
    text = str(text).strip()
    try:
        if ":" in text:
            a, b = text.split(":", 1)
            seeds = list(range(int(a), int(b)))
        else:
            seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise ValueError(f"--seeds must look like A:B, A or A,B,C (integers), got {text!r}") from None
    if not seeds or min(seeds) < 0:
        raise ValueError(f"--seeds {text!r} selects no non-negative seed")
    return seeds


def seed_path(out, seed):
    return Path(out) / "seeds" / f"seed_{seed:06d}.json"


def run_seed(scenario_dict, source, seed, out):
    """Worker: simulate one seed without plots and write its summary; returns the summary.

    Takes the scenario as a plain dict so it pickles to any process or Dask worker.
    """
    from . import scenario as _scn
    from . import sim

    scn = _scn.from_dict(scenario_dict, source=source)
    summary = sim.run(scn, seed=seed).summary
    path = seed_path(out, seed)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(summary, indent=1) + "\n")
    os.replace(tmp, path)  # atomic: a half-written seed never counts as finished
    return summary


def load_finished(out):
    """{seed: summary} for every seed already finished in the campaign folder."""
    done = {}
    for p in sorted((Path(out) / "seeds").glob("seed_*.json")):
        try:
            s = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError):
            continue  # unreadable leftovers are re-run
        done[int(s["seed"])] = s
    return done


def _execute_local(todo, args, workers, on_done):
    scenario_dict, source, out = args
    if workers <= 1:
        for seed in todo:
            on_done(run_seed(scenario_dict, source, seed, out))
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run_seed, scenario_dict, source, seed, out) for seed in todo]
        for f in as_completed(futures):
            on_done(f.result())


def _execute_dask(todo, args, scheduler, on_done):
    try:
        from distributed import Client, as_completed as dask_completed
    except ImportError as e:  # pragma: no cover - depends on the install
        raise RuntimeError("--scheduler needs Dask: pip install 'quadgen[campaign]'") from e
    scenario_dict, source, out = args
    client = scheduler if hasattr(scheduler, "submit") else Client(scheduler)
    try:
        futures = [client.submit(run_seed, scenario_dict, source, seed, out, pure=False) for seed in todo]
        for f in dask_completed(futures):
            on_done(f.result())
    finally:
        if client is not scheduler:
            client.close()


def run_campaign(scenario, seeds, *, out, workers=1, scheduler=None, progress=False, plots=True):
    """Run ``scenario`` (Scenario, name or path) for ``seeds`` into ``out``; returns the report.

    Seeds already finished in ``out`` are skipped. ``scheduler`` is a Dask scheduler address
    (or a ``distributed.Client``); otherwise ``workers`` local processes are used.
    """
    from . import scenario as _scn

    if not isinstance(scenario, _scn.Scenario):
        scenario = _scn.load(scenario)
    out = Path(out)
    (out / "seeds").mkdir(parents=True, exist_ok=True)
    seeds = sorted(set(int(s) for s in seeds))
    done = load_finished(out)
    todo = [s for s in seeds if s not in done]
    args = (scenario.to_dict(), scenario.source, str(out))

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(seeds), initial=len(seeds) - len(todo), unit="seed",
                   desc=f"campaign {scenario.name}")

    def on_done(summary):
        done[int(summary["seed"])] = summary
        if bar is not None:
            bar.update(1)
            if summary["collided"]:
                bar.write(f"seed {summary['seed']}: COLLISION (min clearance {summary['min_clearance_m']:.4f} m)")

    t0 = time.perf_counter()
    try:
        if scheduler is not None:
            _execute_dask(todo, args, scheduler, on_done)
        else:
            _execute_local(todo, args, max(1, int(workers)), on_done)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0

    rows = [done[s] for s in seeds]
    write_results(out / "results.csv", rows)
    report = aggregate(scenario.name, rows, wall_time_s=wall, seeds_run=len(todo))
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    if plots:
        clearance_histogram(rows, out / "clearance_hist.png", title=f"{scenario.name}: {len(rows)} seeds")
    return report


def write_results(path, rows):
    """One CSV row per seed with the columns of RESULT_COLUMNS."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(RESULT_COLUMNS)
        for r in rows:
            w.writerow([r.get(c) for c in RESULT_COLUMNS])


def aggregate(name, rows, *, wall_time_s, seeds_run):
    """The campaign report: safety, relaxation, tracking and throughput over all seeds."""
    clear = np.array([r["min_clearance_m"] if r["min_clearance_m"] is not None else np.inf for r in rows])
    steps = sum(r["steps"] for r in rows)
    relaxed = sum(r["relaxed_steps"] for r in rows)
    collided = [int(r["seed"]) for r in rows if r["collided"]]
    finite = clear[np.isfinite(clear)]
    return {
        "scenario": name,
        "seeds": len(rows),
        "seed_range": [int(rows[0]["seed"]), int(rows[-1]["seed"])] if rows else None,
        "collisions": len(collided),
        "collision_rate": len(collided) / len(rows) if rows else None,
        "collided_seeds": collided,
        "min_clearance_m": float(finite.min()) if finite.size else None,
        "min_clearance_quantiles": {str(q): float(np.quantile(finite, q)) for q in QUANTILES} if finite.size else {},
        "relaxed_steps": int(relaxed),
        "relaxed_step_rate": relaxed / steps if steps else 0.0,
        "fallback_steps": int(sum(r["fallback_steps"] for r in rows)),
        "tracking_rms_median_m": float(np.median([r["tracking_rms_m"] for r in rows])) if rows else None,
        "wall_time_s": float(wall_time_s),
        "seeds_run": int(seeds_run),
        "seeds_per_minute": 60.0 * seeds_run / wall_time_s if seeds_run and wall_time_s > 0 else None,
        "sim_wall_time_median_s": float(np.median([r["wall_time_s"] for r in rows])) if rows else None,
    }


def clearance_histogram(rows, path, title=""):
    """Histogram of the per-seed minimum clearance (m); collisions (<= 0) in red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = np.array([r["min_clearance_m"] for r in rows if r["min_clearance_m"] is not None], dtype=float)
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=120)
    if c.size:
        bins = np.linspace(min(0.0, c.min()), max(c.max(), 1e-3), 40)
        ax.hist(c[c > 0], bins=bins, color="0.3", label="safe")
        if np.any(c <= 0):
            ax.hist(c[c <= 0], bins=bins, color="red", label="collision")
        ax.axvline(0.0, color="red", lw=1)
        ax.legend()
    ax.set_xlabel("minimum clearance over the run [m]")
    ax.set_ylabel("seeds")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
