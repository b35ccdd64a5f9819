"""Campaign orchestration: seeds, resumability, aggregation, local pool and a Dask cluster."""
import csv
import json

import numpy as np
import pytest

from quadgen import campaign
from quadgen import scenario as scn


@pytest.fixture(scope="module")
def short_static():
    return scn.load("static").replace(duration=0.3)


def test_parse_seeds():
    assert campaign.parse_seeds("3:7") == [3, 4, 5, 6]
    assert campaign.parse_seeds("5") == [5]
    assert campaign.parse_seeds("1,4,9") == [1, 4, 9]
    for bad in ("a:b", "7:3", "-2:1", ""):
        with pytest.raises(ValueError, match="seeds"):
            campaign.parse_seeds(bad)


def _row(seed, clearance, relaxed=0, steps=100, collided=None, rms=0.1):
    return {"seed": seed, "min_clearance_m": clearance, "collided": clearance <= 0 if collided is None else collided,
            "relaxed_steps": relaxed, "fallback_steps": 0, "steps": steps, "tracking_rms_m": rms,
            "final_error_m": 0.0, "attitude_error_max_rad": 0.0, "wall_time_s": 1.0}


def test_aggregate_counts_and_quantiles():
    rows = [_row(0, 0.5, relaxed=10), _row(1, -0.01, relaxed=30), _row(2, 0.2, rms=0.3), _row(3, None, collided=False, rms=0.2)]
    rep = campaign.aggregate("x", rows, wall_time_s=30.0, seeds_run=2)
    assert rep["collisions"] == 1 and rep["collided_seeds"] == [1]
    assert rep["min_clearance_m"] == pytest.approx(-0.01)
    assert rep["min_clearance_quantiles"]["0.5"] == pytest.approx(0.2)
    assert rep["relaxed_step_rate"] == pytest.approx(40 / 400)
    assert rep["tracking_rms_median_m"] == pytest.approx(np.median([0.1, 0.1, 0.3, 0.2]))
    assert rep["seeds_per_minute"] == pytest.approx(4.0)


def test_campaign_local_pool_is_resumable_and_matches_single_runs(tmp_path, short_static):
    from quadgen import sim

    out = tmp_path / "camp"
    rep = campaign.run_campaign(short_static, [0, 1], out=out, workers=2, plots=False)
    assert rep["seeds"] == 2 and rep["seeds_run"] == 2
    first = json.loads(campaign.seed_path(out, 1).read_text())
    rep = campaign.run_campaign(short_static, [0, 1, 2], out=out, workers=1, plots=True)
    assert rep["seeds"] == 3 and rep["seeds_run"] == 1  # seeds 0 and 1 were skipped
    assert json.loads(campaign.seed_path(out, 1).read_text()) == first
    with open(out / "results.csv") as fh:
        table = list(csv.DictReader(fh))
    assert [int(r["seed"]) for r in table] == [0, 1, 2]
    assert set(campaign.RESULT_COLUMNS) <= set(table[0])
    report = json.loads((out / "report.json").read_text())
    for key in ("scenario", "seeds", "collisions", "collided_seeds", "min_clearance_m",
                "min_clearance_quantiles", "relaxed_step_rate", "fallback_steps",
                "tracking_rms_median_m", "wall_time_s", "seeds_per_minute"):
        assert key in report
    assert (out / "clearance_hist.png").stat().st_size > 1000
    # the pool's result for a seed is the same run as a direct simulation of it
    direct = sim.run(short_static, seed=2).summary
    got = json.loads(campaign.seed_path(out, 2).read_text())
    for k in ("min_clearance_m", "tracking_rms_m", "relaxed_steps", "steps"):
        assert got[k] == direct[k]


def test_half_written_seed_file_is_rerun(tmp_path, short_static):
    out = tmp_path / "camp"
    (out / "seeds").mkdir(parents=True)
    campaign.seed_path(out, 0).write_text("{ truncated")
    rep = campaign.run_campaign(short_static, [0], out=out, workers=1, plots=False)
    assert rep["seeds_run"] == 1
    assert json.loads(campaign.seed_path(out, 0).read_text())["seed"] == 0


def test_campaign_on_a_local_dask_cluster(tmp_path, short_static):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        rep = campaign.run_campaign(short_static, [0, 1, 2], out=tmp_path / "dask", scheduler=client.scheduler.address,
                                    plots=False)
    assert rep["seeds"] == 3 and rep["seeds_run"] == 3
    local = campaign.run_campaign(short_static, [0, 1, 2], out=tmp_path / "local", workers=1, plots=False)
    assert rep["min_clearance_m"] == local["min_clearance_m"]


def test_cli_campaign(tmp_path, capsys):
    from quadgen.cli import main

    path = tmp_path / "s.toml"
    text = scn.resources.files("quadgen").joinpath("scenarios", "static.toml").read_text()
    path.write_text(text.replace("duration = 15.0", "duration = 0.2"))
    rc = main(["campaign", str(path), "--seeds", "0:2", "--workers", "1", "--out", str(tmp_path / "c")])
    out = capsys.readouterr().out
    assert "collisions" in out and (tmp_path / "c" / "report.json").exists()
    assert rc in (0, 1)
    assert rc == (1 if json.loads((tmp_path / "c" / "report.json").read_text())["collisions"] else 0)


def test_robustness_sweep_writes_table_and_figure(tmp_path, short_static):
    from quadgen import robustness

    grid = {"latency_s": (0.01,), "mass_factor": (1.1,)}
    rows = robustness.run_robustness(short_static, [0, 1], out=tmp_path / "rob", workers=1, grid=grid)
    assert [r["label"] for r in rows] == ["nominal", "latency_s=0.01", "mass_factor=1.1", "combined"]
    assert rows[-1]["faults"] == robustness.COMBINED
    for r in rows:
        assert r["seeds"] == 2 and 0.0 <= r["collision_rate"] <= 1.0
    # each configuration really flew with its faults
    s = json.loads(campaign.seed_path(tmp_path / "rob" / "mass_factor=1.1", 0).read_text())
    assert s["faults"] == {"mass_factor": 1.1}
    with open(tmp_path / "rob" / "robustness.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 4
    assert (tmp_path / "rob" / "robustness.png").stat().st_size > 1000
