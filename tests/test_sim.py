"""Closed loop, log and summary (short runs). A stand-in controller keeps these tests independent
of the real one; tests marked `real` fly quadgen.SequentialController when it is importable."""
import json
import types

import numpy as np
import pytest

from quadgen import scenario as scn
from quadgen import sim
from quadgen.obstacles import ObstacleField
from quadgen.types import Command, Obstacle

M_, G_ = 0.52, 9.81
J_ = np.diag([2.32e-3, 2.32e-3, 7.60e-3])
PARAMS = types.SimpleNamespace(vehicle=types.SimpleNamespace(m=M_, J=J_, g=G_, F_max=50.0, M_max=np.full(3, 0.038)),
                               sensing=types.SimpleNamespace(range=2.0))


class StandIn:
    """Lee-style geometric tracker with the SequentialController call signature; like it, it
    does not filter by range and reports ĥ (here ‖r‖² − b) of every row it is given."""

    params = PARAMS

    def __init__(self, kx=2.0, kv=1.8, kR=0.3, kW=0.06, relax_when_sensed=True, check_range=True):
        self.k = (kx, kv, kR, kW)
        self.check_range = check_range
        self.relax = relax_when_sensed
        self.calls = 0

    def reset(self):
        self.calls = 0

    def step(self, t, state, ref, obstacles):
        self.calls += 1
        kx, kv, kR, kW = self.k
        x, v, R, W = state.x, state.v, state.R, state.Omega
        f = -kx * (x - ref.x) - kv * (v - ref.v) + M_ * (ref.a + [0, 0, G_])
        Fc = float(np.linalg.norm(f))
        b3 = f / Fc
        b1d = np.array([np.cos(ref.yaw), np.sin(ref.yaw), 0.0])
        b2 = np.cross(b3, b1d); b2 /= np.linalg.norm(b2)
        Rc = np.column_stack([np.cross(b2, b3), b2, b3])
        E = Rc.T @ R - R.T @ Rc
        eR = 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])
        M = np.clip(-kR * eR - kW * W + np.cross(W, J_ @ W), -0.038, 0.038)
        F = float(np.clip(f @ R[:, 2], 0.0, 50.0))
        rows = np.asarray(obstacles).reshape(-1, 12)
        r = x - rows[:, 0:3]
        d2 = (r * r).sum(1)
        if self.check_range:
            assert np.all(d2 <= 4.0 + 1e-9), "the simulator passes only sensed obstacles"
        status = "relaxed" if (self.relax and len(rows)) else "optimal"
        return Command(F=F, M=M, status=status,
                       info=dict(F_c=Fc, R_c=Rc, kept=np.arange(len(rows)), h=d2 - rows[:, 9]))


class Coast:
    """Holds F = m g, M = 0: with R = I the vehicle coasts at its initial velocity."""

    params = PARAMS

    def step(self, t, state, ref, obstacles):
        return Command(F=M_ * G_, M=np.zeros(3), status="optimal", info={})


def _short(name, duration, **changes):
    return scn.load(name).replace(duration=duration, **changes)


def test_builtin_scenarios_load_and_match_design():
    s = scn.load("static")
    assert s.duration == 15.0 and s.control_hz == 1000.0 and s.n_ticks == 15000
    assert s.obstacles["count"] == 40 and s.obstacles["box"] == [[-2.5, 2.5], [0.0, 10.0], [0.0, 5.0]]
    assert np.allclose(s.trajectory.sample(2.0)[0], [0, 1.5, 1.5])
    assert np.allclose(s.initial_state()[6:15], np.eye(3).reshape(9))
    d = scn.load("dynamic")
    assert d.duration == 12.0
    t = 1.3
    assert np.allclose(d.trajectory.sample(t)[0], [-np.sin(0.5 * t), 5 + np.cos(0.5 * t), 1.5])
    assert np.isclose(d.trajectory.yaw, np.pi / 6)
    f = d.make_field(0)
    assert len(f) == 12 and np.all(f.speed == 1.5)


def test_user_scenario_file(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text('duration = 0.2\n[reference]\nkind = "hover"\nposition = [1.0, 2.0, 3.0]\n'
                 '[obstacles]\nkind = "list"\nspheres = [{center = [1.0, 4.0, 3.0], radius = 0.5}]\n')
    s = scn.load(p)
    assert s.name == "mine" and s.n_ticks == 200 and len(s.make_field()) == 1
    res = sim.run(s, controller=StandIn())
    assert np.isclose(res.summary["min_clearance_m"], 1.5, atol=1e-3)
    with pytest.raises(ValueError):
        scn.from_dict({"duration": 1.0, "reference": {"kind": "spiral"}})
    with pytest.raises(ValueError):
        scn.from_dict({"duration": 1.0, "reference": {}, "typo": 1})
    with pytest.raises(FileNotFoundError):
        scn.load(tmp_path / "missing.toml")


def test_summary_keys_and_log(tmp_path):
    res = sim.run(_short("static", 0.5), seed=1, controller=StandIn())
    for k in sim.SUMMARY_KEYS:
        assert k in res.summary, k
    s = res.summary
    assert s["steps"] == 500 and s["duration_s"] == pytest.approx(0.5)
    assert s["scenario"] == "static" and s["seed"] == 1
    assert s["realtime_factor"] > 0 and s["wall_time_s"] > 0
    assert s["relaxed_steps"] + s["fallback_steps"] <= 500
    paths = res.save(tmp_path / "run")
    loaded = json.loads(paths["summary"].read_text())
    assert loaded == json.loads(json.dumps(s))
    with np.load(paths["log"]) as z:
        assert z["X"].shape == (501, 18) and z["F"].shape == (500,) and z["h"].shape == (500, 40)
        optional = {"x_plant", "reported", "F_applied", "M_applied"}
        assert set(sim.LOG_FIELDS) - optional <= set(z.files)


def test_seeded_determinism():
    a = sim.run(_short("dynamic", 0.6), seed=5, controller=StandIn())
    b = sim.run(_short("dynamic", 0.6), seed=5, controller=StandIn())
    c = sim.run(_short("dynamic", 0.6), seed=6, controller=StandIn())
    for k in ("X", "F", "M", "clearance", "obs_centers", "obs_velocities"):
        assert np.array_equal(a.log[k], b.log[k]), k
    assert not np.array_equal(a.log["obs_centers"], c.log["obs_centers"])
    drop = ("wall_time_s", "realtime_factor", "loop_time_s")
    assert {k: v for k, v in a.summary.items() if k not in drop} == \
           {k: v for k, v in b.summary.items() if k not in drop}


def test_clearance_measured_between_ticks():
    # coast at 5 m/s past a 5 cm sphere whose centre sits 3 cm off the path, midway between
    # two 20 Hz ticks: every tick is ≥ 12 cm clear, the continuous path goes through it.
    s = scn.from_dict({"duration": 0.5, "rates": {"control_hz": 20.0},
                       "reference": {"kind": "hover", "position": [0.0, 0.0, 1.0]},
                       "start": {"velocity": [0.0, 5.0, 0.0]}})
    field = ObstacleField.from_obstacles([Obstacle(center=[0.03, 0.625, 1.0], radius=0.05)])
    res = sim.run(s, controller=Coast(), obstacles=field)
    X = res.log["X"]
    tick_clear = np.linalg.norm(X[:, 0:3] - [0.03, 0.625, 1.0], axis=1) - 0.05
    assert tick_clear.min() > 0.07
    assert res.summary["collided"] and res.summary["min_clearance_m"] == pytest.approx(-0.02, abs=1e-6)
    # plant sub-steps see it too, and agree on the minimum
    res4 = sim.run(s.replace(rates={"control_hz": 20.0, "plant_substeps": 4}), controller=Coast(),
                   obstacles=field)
    assert res4.log["x_plant"].shape == (41, 3)
    assert res4.summary["min_clearance_m"] == pytest.approx(-0.02, abs=1e-6)


def test_dynamic_obstacles_launch_and_move():
    res = sim.run(_short("dynamic", 2.2), seed=0, controller=StandIn())
    f = res.field
    assert np.all(np.linalg.norm(f.velocities[:4], axis=1) == pytest.approx(1.5))
    assert np.all(f.velocities[4:] == 0.0) and f.aim[4:].all()
    # ĥ is logged only for launched obstacles, and only while sensed (centre within 2 m)
    h, sensed = res.log["h"], res.log["sensed"]
    assert np.all(np.isnan(h[:, 4:])) and not sensed[:, 4:].any()
    t = res.log["t"][:-1]
    assert np.all(np.isnan(h[t < 2.0][:, 2:4]))
    assert np.array_equal(np.isfinite(h), sensed)
    P = f.positions_at(t)
    d = np.linalg.norm(P - res.log["X"][:-1, None, 0:3], axis=2)
    assert np.array_equal(sensed, (d <= 2.0) & f.active_at(t))


def test_no_obstacle_tracking_with_standin():
    res = sim.run(_short("static", 3.0, obstacles={"kind": "none"}), controller=StandIn())
    assert res.summary["min_clearance_m"] is None and not res.summary["collided"]
    assert res.summary["final_error_m"] < 0.05
    assert res.summary["relaxed_steps"] == 0


def test_progress_bar_runs(capsys):
    res = sim.run(_short("static", 0.3), controller=StandIn(), progress=True)
    assert res.summary["steps"] == 300


# ----------------------------------------------------------------------------- the real controller
def _real():
    return pytest.importorskip("quadgen.controller")


def test_real_static_no_obstacles_final_error():
    """Issue 4: static reference without obstacles, final error < 1 cm after 15 s."""
    _real()
    res = sim.run(scn.load("static").replace(obstacles={"kind": "none"}))
    assert res.summary["final_error_m"] < 0.01
    assert res.summary["fallback_steps"] == 0


def test_real_dynamic_no_obstacles_rms_after_3s():
    """Issue 4: circle without obstacles, RMS error after 3 s < 5 cm."""
    _real()
    res = sim.run(scn.load("dynamic").replace(obstacles={"kind": "none"}))
    assert res.summary["tracking_rms_after_3s_m"] < 0.05


def test_real_seeded_determinism_and_safety_short():
    _real()
    sc = scn.load("dynamic").replace(duration=3.0)
    a, b = sim.run(sc, seed=4), sim.run(sc, seed=4)
    assert np.array_equal(a.log["X"], b.log["X"]) and np.array_equal(a.log["status"], b.log["status"])
    assert not a.summary["collided"] and a.summary["min_clearance_m"] > 0.0
    assert np.any(np.isfinite(a.log["h"]))  # obstacles were sensed and their ĥ logged


def test_real_sensing_range_from_scenario_controller_table():
    _real()
    sc = scn.load("static").replace(duration=1.0, controller={"sensing": {"range": 1.2}})
    res = sim.run(sc, seed=0)
    assert float(res.log["sensing_range"]) == 1.2
    t = res.log["t"][:-1]
    P = res.field.positions_at(t)
    d = np.linalg.norm(P - res.log["X"][:-1, None, 0:3], axis=2)
    assert np.array_equal(res.log["sensed"], d <= 1.2)


def test_scenario_dict_roundtrip_and_overrides():
    for name in scn.BUILTIN:
        s = scn.load(name)
        t = scn.from_dict(s.to_dict(), source=s.source)
        assert t.to_dict() == s.to_dict()
        assert np.array_equal(t.make_field(3).centers, s.make_field(3).centers)
    d = scn.load("dynamic").replace(obstacles=dict(scn.load("dynamic").obstacles, per_wave=3, n_waves=2, speed=2.0))
    f = d.make_field(0)
    assert len(f) == 6 and np.all(f.speed == 2.0) and np.array_equal(f.t_launch, [0, 0, 0, 2, 2, 2])


def test_faults_table_hooks():
    """[faults] (quadgen.faults): latency delays detections, lag filters the applied input,
    mass mismatch changes the plant only; runs stay seeded."""
    base = scn.load("dynamic").replace(duration=2.5)
    clean = sim.run(base, seed=3, controller=StandIn())
    assert clean.summary["faults"] == {} and "reported" not in clean.log
    f = dict(latency_s=0.05, position_noise_m=0.01, actuator_tau_s=0.02, mass_factor=1.1)
    a = sim.run(base.replace(faults=f), seed=3, controller=StandIn(check_range=False))
    b = sim.run(base.replace(faults=f), seed=3, controller=StandIn(check_range=False))
    assert a.summary["faults"] == f
    assert np.array_equal(a.log["X"], b.log["X"])
    rep, sen = a.log["reported"], a.log["sensed"]
    first_sensed = np.argmax(sen.any(axis=1))
    first_reported = np.argmax(rep.any(axis=1))
    assert first_reported - first_sensed >= 50  # 50 ms latency at 1 kHz (drops none)
    assert np.array_equal(np.isfinite(a.log["h"]), rep)
    Fa, Fc = a.log["F_applied"], a.log["F"]
    F0 = 1.1 * M_ * G_  # the lag starts at the true hover thrust
    assert min(F0, Fc[0]) < Fa[0] < max(F0, Fc[0])
    assert abs(Fa[-1] - Fc[-1]) < 0.05 and not np.array_equal(Fa, Fc)
    with pytest.raises(ValueError):
        base.replace(faults={"mass_factr": 1.1})


def test_external_plant_factory():
    """run(plant=factory): the factory gets the true vehicle and the rates; the loop uses it."""
    from quadgen.dynamics import Plant

    made = {}

    class Counting(Plant):
        def __init__(self, **kw):
            made.update(kw)
            super().__init__(**kw)
            self.calls = 0

        def advance(self, X, F, M, positions=None):
            self.calls += 1
            return super().advance(X, F, M, positions)

    s = _short("static", 0.2, faults={"mass_factor": 1.2}, rates={"control_hz": 500.0, "plant_substeps": 2})
    a = sim.run(s, controller=StandIn(), plant=Counting)
    b = sim.run(s, controller=StandIn())
    assert made["m"] == pytest.approx(1.2 * M_) and made["dt"] == 1 / 500 and made["substeps"] == 2
    assert np.array_equal(a.log["X"], b.log["X"])


def test_real_safety_active_only_with_sensed_obstacles():
    _real()
    res = sim.run(scn.load("dynamic").replace(duration=5.0), seed=0)
    act, sen = res.log["safety_active"], res.log["sensed"].any(axis=1)
    assert act.any() and not np.any(act & ~sen)
    assert res.summary["safety_active_steps"] == int(act.sum())
    assert np.all(np.isfinite(res.log["delta"])) and np.all(res.log["delta"] >= 0.0)


def test_real_position_barrier_logs():
    """h_position / h_speed / position_cbf_active are the controller's values: h_speed is
    v_max² − ‖v‖² of the logged state, h_position is ‖x − x_o‖² − β_p b of each reported
    obstacle (NaN when not reported), and the projection flag is set only with an obstacle near
    (or at the speed cap)."""
    _real()
    res = sim.run(scn.load("static").replace(duration=10.0), seed=1)
    L, p = res.log, res.params.position
    v = L["X"][:-1, 3:6]
    np.testing.assert_allclose(L["h_speed"], p.v_max ** 2 - np.einsum("ij,ij->i", v, v), rtol=1e-12, atol=1e-12)
    hp, sen = L["h_position"], L["sensed"]
    assert np.array_equal(np.isfinite(hp), sen)
    k, j = np.nonzero(sen)
    r = L["X"][k, 0:3] - L["obs_centers"][j]
    np.testing.assert_allclose(hp[k, j], np.einsum("ij,ij->i", r, r) - p.cbf_beta * L["obs_radii"][j] ** 2,
                               rtol=1e-10, atol=1e-12)
    act = L["position_cbf_active"]
    assert act.any()
    alone = act & ~sen.any(axis=1)
    assert np.all(L["h_speed"][alone] < 0.5 * p.v_max ** 2)
    assert res.summary["position_cbf_active_steps"] == int(act.sum())
