"""Figures and animation of short runs are written (stand-in controller from test_sim)."""
import argparse
import json

import numpy as np
import pytest
from PIL import Image

from quadgen import plots, sim, simulate_cli
from quadgen import scenario as scn

from test_sim import StandIn


@pytest.fixture(scope="module")
def static_run():
    return sim.run(scn.load("static").replace(duration=1.0), seed=0, controller=StandIn())


@pytest.fixture(scope="module")
def dynamic_run():
    return sim.run(scn.load("dynamic").replace(duration=2.5), seed=1, controller=StandIn())


def _png_ok(p):
    with Image.open(p) as im:
        assert im.format == "PNG" and im.size[0] > 300 and im.size[1] > 200


@pytest.mark.parametrize("which", ["static", "dynamic"])
def test_write_all(tmp_path, which, static_run, dynamic_run):
    res = static_run if which == "static" else dynamic_run
    paths = plots.write_all(res.log, tmp_path, name=which, animation_kw=dict(max_frames=4, mp4=False))
    fig = "fig4_snapshots.png" if which == "static" else "fig6_snapshots.png"
    for name in (fig, "fig5_errors.png", "inputs.png", "barriers.png", "topview.png"):
        assert (tmp_path / name).is_file()
        _png_ok(tmp_path / name)
    with Image.open(paths["animation"]) as im:
        assert im.format == "GIF" and im.n_frames == 4


def test_plots_from_saved_npz(tmp_path, static_run):
    saved = static_run.save(tmp_path / "run")
    with np.load(saved["log"]) as z:
        log = dict(z)
    plots.errors(log, tmp_path / "e.png")
    plots.snapshots(log, tmp_path / "s.png", [0.0, 0.5, 1.0])
    _png_ok(tmp_path / "s.png")


def test_no_obstacles_and_relaxed_shading(tmp_path):
    res = sim.run(scn.load("static").replace(duration=0.3, obstacles={"kind": "none"}), controller=StandIn())
    plots.write_all(res.log, tmp_path, animate_run=False)
    assert (tmp_path / "barriers.png").is_file()
    log = dict(res.log)
    log["status"] = np.where(np.arange(len(log["status"])) % 50 < 10, 1, 0).astype(np.int8)
    plots.errors(log, tmp_path / "shaded.png")
    _png_ok(tmp_path / "shaded.png")


def test_cli_simulate(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sim, "make_controller", lambda sc: StandIn())
    from quadgen import cli

    parser = cli.build_parser() if _verify_importable() else _simulate_parser()
    args = parser.parse_args(["simulate", "dynamic", "--seed", "2", "--duration", "0.4",
                              "--out", str(tmp_path / "out"), "--quiet"])
    rc = args._module and __import__(args._module, fromlist=["run"]).run(args)
    out = capsys.readouterr().out
    assert rc in (0, 1)
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["seed"] == 2 and s["steps"] == 400 and s["scenario"] == "dynamic"
    assert "min clearance" in out and "tracking RMS" in out
    for name in ("fig6_snapshots.png", "fig5_errors.png", "inputs.png", "barriers.png", "animation.gif", "log.npz"):
        assert (tmp_path / "out" / name).is_file(), name
    assert len(out.splitlines()) < 30  # one screen
    # --no-plots, a user file
    p = tmp_path / "mine.toml"
    p.write_text('name = "mine"\nduration = 0.2\n[reference]\nkind = "hover"\nposition = [0.0, 0.0, 1.0]\n')
    args = parser.parse_args(["simulate", str(p), "--out", str(tmp_path / "o2"), "--no-plots", "--quiet"])
    assert simulate_cli.run(args) == 0
    assert not (tmp_path / "o2" / "fig5_errors.png").exists()
    args = parser.parse_args(["simulate", str(tmp_path / "nope.toml"), "--quiet"])
    assert simulate_cli.run(args) == 2


def _verify_importable():
    try:
        import quadgen.verify  # noqa: F401
        return True
    except Exception:  # noqa: BLE001
        return False


def _simulate_parser():
    parser = argparse.ArgumentParser(prog="quadgen")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("simulate")
    p.set_defaults(_module="quadgen.simulate_cli")
    simulate_cli.add_arguments(p)
    return parser


def test_mp4_written_when_ffmpeg_available(tmp_path, monkeypatch, static_run):
    """The MP4 path (no ffmpeg on CI machines): a stand-in writer records the frames it gets."""
    from matplotlib import animation

    grabbed = []

    class FakeFFMpeg(animation.PillowWriter):
        @classmethod
        def isAvailable(cls):
            return True

        def grab_frame(self, **kw):
            grabbed.append(1)
            super().grab_frame(**kw)

        def finish(self):  # Pillow cannot encode MP4: write a placeholder
            with open(self.outfile, "wb") as fh:
                fh.write(b"frames:%d" % len(self._frames))

    monkeypatch.setattr(animation, "FFMpegWriter", FakeFFMpeg)
    files = plots.animate(static_run.log, tmp_path / "a.gif", max_frames=3)
    assert [f.name for f in files] == ["a.gif", "a.mp4"] and len(grabbed) == 3
    assert (tmp_path / "a.mp4").stat().st_size > 0
    assert plots.animate(static_run.log, tmp_path / "b.gif", max_frames=2, mp4=False) == [tmp_path / "b.gif"]
