"""The closed loop: scenario → obstacle field → controller at a fixed rate → plant → log.

    result = quadgen.sim.run(quadgen.scenario.load("static"), seed=3)
    result.summary["min_clearance_m"];  result.save("runs/static-3")

Every control tick k (t_k = k·dt):

1. aimed (shooting) obstacles due at t_k are launched toward the vehicle's position x(t_k);
2. the range-limited sensor (``params.sensing``: range, centre or surface distance; paper A.3)
   picks the obstacles the vehicle sees; the controller gets the state, the reference and their
   (K, 12) kernel rows;
3. (F, M) are held for one period while the plant takes ``plant_substeps`` RK4 steps.

Afterwards the clearance ``‖x − x_o‖ − radius`` is measured on every plant step as the exact
minimum over the step of the linearly interpolated relative motion
(:func:`quadgen.obstacles.segment_clearance`), not only at the ticks.

Outputs (:meth:`SimResult.save`): ``log.npz`` (one row per tick; see :data:`LOG_FIELDS`) and
``summary.json`` (:data:`SUMMARY_KEYS` plus a few extras).
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import obstacles as _obs
from .dynamics import Plant
from .types import Reference, State

STATUS = ("optimal", "relaxed", "fallback")
STATUS_CODE = {s: i for i, s in enumerate(STATUS)}

SUMMARY_KEYS = ("scenario", "seed", "duration_s", "steps", "min_clearance_m", "collided",
                "tracking_rms_m", "final_error_m", "attitude_error_max_rad", "relaxed_steps",
                "fallback_steps", "wall_time_s", "realtime_factor")

LOG_FIELDS = {
    "t": "(n+1,) tick times [s]",
    "X": "(n+1, 18) state at the ticks [x, v, R row-major, Omega]",
    "xd": "(n+1, 3) reference position", "vd": "(n+1, 3) reference velocity",
    "yaw_d": "() reference yaw",
    "F": "(n,) thrust command [N]", "M": "(n, 3) moment command [N m]",
    "F_c": "(n,) position-level thrust magnitude", "R_c": "(n, 9) commanded attitude, row-major",
    "delta": "(n,) attitude-CLF relaxation δ = max(0, V̇_R + η2 V_R) of the returned command",
    "safety_active": "(n,) bool: a CBF row changed the command (the tracking-only optimum violated it)",
    "status": "(n,) int8: 0 optimal, 1 relaxed, 2 fallback",
    "e_x": "(n+1,) ‖x − x_d‖ [m]", "e_R": "(n,) ‖e_R‖ = ‖½(R_cᵀR − RᵀR_c)^∨‖",
    "att_angle": "(n,) geodesic angle between R and R_c [rad]",
    "h": "(n, N) ĥ_j of each field obstacle j while reported to (and kept by) the controller, NaN otherwise",
    "sensed": "(n, N) bool: obstacle j within the sensing range at tick k",
    "reported": "(n, N) bool, with sensing faults only: obstacle j reported to the controller at tick k",
    "F_applied": "(n,), with actuator lag only: mean thrust the plant received over the tick",
    "M_applied": "(n, 3), with actuator lag only: mean moment the plant received over the tick",
    "position_cbf_active": "(n,) bool: the position barriers replaced the tracking force f* by its projection",
    "h_speed": "(n,) speed barrier v_max² − ‖v‖² seen by the controller (NaN when it is off)",
    "h_position": "(n, N) position barrier ‖x − x_o‖² − β_p b of each reported field obstacle, NaN otherwise",
    "clearance": "(n,) minimum clearance over the tick's plant steps and all obstacles [m]",
    "x_plant": "(n·substeps+1, 3) vehicle position at every plant step (saved only if substeps > 1)",
    "obs_centers": "(N, 3) obstacle centre at launch", "obs_radii": "(N,)",
    "obs_velocities": "(N, 3)", "obs_t_launch": "(N,) (−inf: always present)",
    "obs_skipped": "(N,) bool launch cancelled",
    "sensing_range": "() sensing range of the controller [m]",
}


def _fast_state(X):
    """State over a private copy of X without re-validation (X comes from the integrator and
    is checked for finiteness every tick)."""
    Y = X.copy()
    s = object.__new__(State)
    d = s.__dict__
    d["x"] = Y[0:3]
    d["v"] = Y[3:6]
    d["R"] = Y[6:15].reshape(3, 3)
    d["Omega"] = Y[15:18]
    return s


def _fast_reference(x, v, a, j, s, yaw):
    r = object.__new__(Reference)
    d = r.__dict__
    d["x"], d["v"], d["a"], d["jerk"], d["snap"] = x, v, a, j, s
    d["yaw"], d["yaw_rate"], d["yaw_acc"] = yaw, 0.0, 0.0
    return r


def vehicle_of(params):
    """(m, J (3, 3), g) of a controller's Params."""
    veh = params.vehicle
    J = np.asarray(veh.J, dtype=float)
    if J.shape == (3,):
        J = np.diag(J)
    return float(veh.m), J, float(getattr(veh, "g", 9.81))


def _sensing(params):
    """(range, mode) of the controller's range-limited sensor (paper A.3; default 2 m, centre)."""
    sens = getattr(params, "sensing", None)
    if sens is None:
        return 2.0, "center"
    return float(getattr(sens, "range", 2.0)), str(getattr(sens, "mode", "center"))


class _ActiveRows:
    """Kernel rows of the obstacles that exist at t, kept in preallocated buffers: the active
    set is rebuilt only when it can change (a launch time is reached); between changes only
    the centres of moving obstacles are updated (c = c_launch + v (t − t_launch))."""

    def __init__(self, field):
        self.field = field
        self.aimed = bool(field.aim.any())
        tl = field.t_launch
        self._times = np.unique(tl[np.isfinite(tl)])  # instants where the active set may change
        self._next = 0
        self._rebuild(-np.inf)

    def _rebuild(self, t):
        f = self.field
        self.idx = np.flatnonzero(f.active(t)) if np.isfinite(t) else np.flatnonzero(
            ~np.isfinite(f.t_launch) & ~f.skipped)
        i = self.idx
        self.rows = np.ascontiguousarray(f.rows(t if np.isfinite(t) else 0.0, np.isin(np.arange(len(f)), i)))
        self.pos = self.rows[:, 0:3]
        self.radii = f.radii[i].copy()
        self.c0 = f.centers[i].copy()
        self.v = f.velocities[i].copy()
        tl = f.t_launch[i]
        self.tl = np.where(np.isfinite(tl), tl, 0.0)  # always-present ones move from t = 0
        self.moving = bool(np.any(self.v))
        self._dt = np.empty(len(i))
        self._buf = np.empty((len(i), 3))

    def at(self, t, x):
        """(idx (K,), rows (K, 12)) at time t; launches due obstacles toward x first."""
        times = self._times
        if self._next < len(times) and t >= times[self._next]:
            while self._next < len(times) and t >= times[self._next]:
                self._next += 1
            if self.aimed:
                self.field.launch(t, x)
            self._rebuild(t)
        if self.moving:
            np.subtract(t, self.tl, out=self._dt)
            np.multiply(self.v, self._dt[:, None], out=self._buf)
            np.add(self.c0, self._buf, out=self.pos)
        return self.idx, self.rows


def _vee_err(Rc, R):
    E = Rc.T @ R - R.T @ Rc
    return 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])


@dataclass
class SimResult:
    scenario: object
    seed: int
    log: dict
    summary: dict
    field: object
    params: object = None

    def save(self, out_dir):
        """Write ``log.npz``, ``summary.json`` and ``scenario.json`` into out_dir; returns paths."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        log = dict(self.log)
        for k in ("h", "h_position", "h_speed", "e_R", "att_angle", "F_c", "R_c", "clearance", "delta"):  # float32
            if k in log:
                log[k] = log[k].astype(np.float32)
        if len(log["x_plant"]) == len(log["X"]):  # one plant step per tick: it is X[:, 0:3]
            del log["x_plant"]
        np.savez_compressed(out / "log.npz", **log)
        (out / "summary.json").write_text(json.dumps(self.summary, indent=2) + "\n")
        sc = self.scenario.to_dict()
        sc["seed"] = self.seed
        (out / "scenario.json").write_text(json.dumps(sc, indent=2, default=float) + "\n")
        return {"log": out / "log.npz", "summary": out / "summary.json", "scenario": out / "scenario.json"}


def make_controller(scenario):
    """The controller of a scenario: ``SequentialController(scenario.params())``."""
    from .controller import SequentialController

    return SequentialController(scenario.params())


def run(scenario, *, seed=None, duration=None, controller=None, progress=False, obstacles=None,
        plant=None):
    """Simulate ``scenario`` (a :class:`quadgen.scenario.Scenario`, a built-in name or a path).

    seed / duration override the scenario's; ``controller`` (an object with ``step(t, State,
    Reference, rows)`` and a ``params`` attribute) defaults to ``SequentialController`` with the
    scenario's parameters; ``obstacles`` (an ObstacleField) overrides the scenario's field;
    ``progress`` shows a tqdm bar. ``plant``: None for :class:`quadgen.dynamics.Plant`, or a
    factory called as ``plant(m=, J=, g=, dt=, substeps=)`` (e.g. ``functools.partial(
    quadgen.rotorpy_plant.RotorPyPlant, drag=True)``) returning an object with
    ``advance(X, F, M, positions)`` like Plant's. Returns a :class:`SimResult`.

    The log keeps references to ``cmd.M``, ``cmd.info['R_c']`` and ``cmd.info['h']`` until the
    end of the run (scattered into arrays afterwards): a controller must return fresh arrays,
    not buffers it overwrites on the next tick.
    """
    from . import scenario as _scn

    if not isinstance(scenario, _scn.Scenario):
        scenario = _scn.load(scenario)
    if duration is not None:
        scenario = scenario.replace(duration=float(duration))
    seed = scenario.seed if seed is None else int(seed)
    ctl = make_controller(scenario) if controller is None else controller
    if hasattr(ctl, "reset"):
        ctl.reset()
    field = scenario.make_field(seed) if obstacles is None else obstacles
    field.reset()
    m, J, g = vehicle_of(ctl.params)
    faults = scenario.fault_model()

    n, dt, sub = scenario.n_ticks, scenario.dt, scenario.plant_substeps
    m_true, J_true = faults.true_vehicle(m, J)  # model mismatch: the plant is not the model
    if plant is None:
        plant = scenario.plant_factory()  # the scenario's [plant] table; None = built-in
    plant = (Plant if plant is None else plant)(m=m_true, J=J_true, g=g, dt=dt, substeps=sub)
    fsensor = faults.sensor(dt, seed)           # None when sensing is clean
    lag = faults.actuator(dt, F0=m_true * g)    # None without actuator lag
    traj = scenario.trajectory
    ts = np.arange(n + 1) / scenario.control_hz  # k / f: exact at integer seconds (launch times)
    xd, vd, ad, jd, sd = (np.ascontiguousarray(a) for a in traj.sample(ts))
    yaw = float(traj.yaw)
    N = len(field)

    X = np.array(scenario.initial_state(), dtype=float)
    Xs = np.empty((n + 1, 18))
    Xs[0] = X
    x_plant = np.empty((n * sub + 1, 3))
    x_plant[0] = X[0:3]
    F_log = np.empty(n)
    M_log = np.empty((n, 3))
    Fc_log = np.full(n, np.nan)
    delta_log = np.full(n, np.nan)
    Rc_log = np.full((n, 9), np.nan)
    st_log = np.zeros(n, np.int8)
    h_log = np.full((n, N), np.nan)
    sensed_log = np.zeros((n, N), bool)
    rs, mode = _sensing(ctl.params)
    rs2 = rs * rs
    surface = mode == "surface"
    radii = field.radii

    view = _ActiveRows(field)
    no_rows = np.zeros((0, 12))
    no_idx = np.zeros(0, dtype=int)
    dbuf = np.empty((N, 3))
    Rc_log3 = Rc_log.reshape(n, 3, 3)
    M_list, Rc_list, sensed_ticks, h_ticks, reported, applied, active_ticks = [], [], [], [], [], [], []
    pcbf_ticks, hp_ticks = [], []
    hs_log = np.full(n, np.nan)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="tick", desc=f"{scenario.name} seed {seed}", leave=False,
                   mininterval=0.25, smoothing=0.1, delay=1.0)  # only runs longer than 1 s show it
    status_code = STATUS_CODE
    step = ctl.step
    advance = plant.advance
    view_at = view.at
    einsum, subtract, sqrt = np.einsum, np.subtract, np.sqrt
    isfinite = math.isfinite

    t0 = time.perf_counter()
    for k in range(n):
        t = float(ts[k])
        idx, rows = view_at(t, X[0:3])
        # the range-limited sensor (quadgen.sensing semantics): what the controller is told
        K = len(idx)
        if K:
            d = dbuf[:K]
            subtract(view.pos, X[0:3], out=d)
            d2 = einsum("ij,ij->i", d, d)
            seen = ((sqrt(d2) - view.radii <= rs) if surface else (d2 <= rs2)).nonzero()[0]
            if len(seen):
                sidx = idx[seen]
                srows = rows.take(seen, 0)
                sensed_ticks.append((k, sidx))
            else:
                sidx, srows = no_idx, no_rows
        else:
            sidx, srows = no_idx, no_rows
        if fsensor is not None:  # noise, latency, drops: what the controller is told
            sidx, srows = fsensor(sidx, srows)
            if len(sidx):
                reported.append((k, sidx))
        cmd = step(t, _fast_state(X), _fast_reference(xd[k], vd[k], ad[k], jd[k], sd[k], yaw), srows)
        F = cmd.F
        M = cmd.M
        F_log[k] = F
        M_list.append(M)
        if lag is not None:  # first-order actuator lag: the plant gets the tick's mean input
            F, M = lag(F, M)
            applied.append((F, M))
        st_log[k] = status_code.get(cmd.status, 2)
        info = cmd.info
        if info:
            Fc = info.get("F_c")
            if Fc is not None:
                Fc_log[k] = Fc
            dl = info.get("delta")
            if dl is not None:
                delta_log[k] = dl
            # the CBF rows changed the command: the tracking-only (CBF-free) optimum violated
            # one, so the orientation QP ran (the controller's closed-form shortcut otherwise)
            ss = info.get("solver_status")
            if ss is not None and ss != "closed_form":
                active_ticks.append(k)
            Rc = info.get("R_c")
            if Rc is not None:
                Rc_list.append((k, Rc))
            if info.get("position_cbf_active"):
                pcbf_ticks.append(k)
            hs = info.get("h_speed")
            if hs is not None:
                hs_log[k] = hs
            if len(sidx):
                hv = info.get("h")
                if hv is not None:
                    h_ticks.append((k, sidx, info.get("kept"), hv))
                hp = info.get("h_position")
                if hp is not None:
                    hp_ticks.append((k, sidx, hp))
        try:
            advance(X, F, M, x_plant[1 + k * sub: 1 + (k + 1) * sub])
        except ValueError as e:  # the kernel refuses a step that leaves SO(3) or is non-finite
            raise FloatingPointError(f"plant integration failed at t={t:.4f} s "
                                     f"(F={F!r}, M={np.asarray(M).tolist()}): {e}") from e
        Xs[k + 1] = X
        if not isfinite(X[0]):  # cheap guard; full check below
            raise FloatingPointError(f"state became non-finite at t={t + dt:.4f}")
        if bar is not None and (k + 1) % 100 == 0:
            bar.update(100)
    loop_time = time.perf_counter() - t0
    # scatter the per-tick lists into the log arrays (cheaper than indexing inside the loop)
    M_log[:] = np.reshape(M_list, (n, 3)) if n else M_log
    for k, Rc in Rc_list:
        Rc_log3[k] = Rc
    for k, sidx in sensed_ticks:
        sensed_log[k, sidx] = True
    safety_log = np.zeros(n, bool)
    safety_log[np.asarray(active_ticks, dtype=int)] = True
    pcbf_log = np.zeros(n, bool)
    pcbf_log[np.asarray(pcbf_ticks, dtype=int)] = True
    hp_log = np.full((n, N), np.nan)
    for k, sidx, hp in hp_ticks:  # h_position is per reported obstacle, in the order reported
        hp = np.asarray(hp, dtype=float).reshape(-1)
        if len(hp) == len(sidx):
            hp_log[k, sidx] = hp
    extra = {}
    if fsensor is not None:
        rep = np.zeros((n, N), bool)
        for k, sidx in reported:
            rep[k, sidx] = True
        extra["reported"] = rep
    if lag is not None:
        extra["F_applied"] = np.array([a[0] for a in applied], dtype=float).reshape(n)
        extra["M_applied"] = np.array([a[1] for a in applied], dtype=float).reshape(n, 3)
    for k, sidx, kept, hv in h_ticks:
        hv = np.asarray(hv, dtype=float).reshape(-1)
        if kept is None:
            if len(hv) == len(sidx):
                h_log[k, sidx] = hv
        elif len(kept):
            h_log[k, sidx[np.asarray(kept, dtype=int)]] = hv[: len(kept)]
    if bar is not None:
        bar.update(n - bar.n)
        bar.close()
    if not np.all(np.isfinite(Xs)):
        raise FloatingPointError("state became non-finite")

    clearance, obs_min = _clearance(field, ts, x_plant, sub, dt)
    wall = time.perf_counter() - t0

    e_x = np.linalg.norm(Xs[:, 0:3] - xd, axis=1)
    R = Xs[:n, 6:15].reshape(n, 3, 3)
    Rc = Rc_log.reshape(n, 3, 3)
    RtRc = np.einsum("kji,kjl->kil", Rc, R)  # R_cᵀ R
    E = RtRc - np.swapaxes(RtRc, 1, 2)
    e_R = 0.5 * np.linalg.norm(np.stack([E[:, 2, 1], E[:, 0, 2], E[:, 1, 0]], axis=1), axis=1)
    att = np.arccos(np.clip((np.trace(RtRc, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))

    log = dict(t=ts, X=Xs, xd=xd, vd=vd, yaw_d=np.array(yaw), F=F_log, M=M_log, F_c=Fc_log, delta=delta_log,
               safety_active=safety_log, position_cbf_active=pcbf_log, h_speed=hs_log, h_position=hp_log,
               R_c=Rc_log, status=st_log, e_x=e_x, e_R=e_R, att_angle=att, h=h_log,
               clearance=clearance, x_plant=x_plant, obs_centers=field.centers.copy(),
               obs_radii=field.radii.copy(), obs_velocities=field.velocities.copy(),
               obs_t_launch=field.t_launch.copy(), obs_skipped=field.skipped.copy(),
               sensing_range=np.array(rs), sensed=sensed_log, **extra)
    summary = _summary(scenario, seed, log, obs_min, wall, loop_time)
    return SimResult(scenario=scenario, seed=seed, log=log, summary=summary, field=field,
                     params=ctl.params)


def _clearance(field, ts, x_plant, sub, dt, chunk=4096):
    """Per-tick minimum clearance (n,) over plant steps and obstacles, and per-obstacle minimum
    (N,) over the run; exact minimum within each plant step (linear relative motion)."""
    n = len(ts) - 1
    N = len(field)
    per_tick = np.full(n, np.inf)
    obs_min = np.full(N, np.inf)
    if N == 0 or n == 0:
        return per_tick, obs_min
    nseg = n * sub
    h = dt / sub
    seg_min = np.empty(nseg)
    moving = bool(np.any(field.velocities))
    always = not np.any(np.isfinite(field.t_launch)) and not np.any(field.skipped)
    for a in range(0, nseg, chunk):
        b = min(a + chunk, nseg)
        j = np.arange(a, b)
        if moving:
            t0 = ts[j // sub] + (j % sub) * h
            c0 = field.positions_at(t0)
            c1 = field.positions_at(t0 + h)
        else:
            c0 = c1 = field.centers
        d = _obs.segment_clearance(x_plant[a:b], x_plant[a + 1:b + 1], c0, c1, field.radii)
        if not always:
            d = np.where(field.active_at(ts[j // sub]), d, np.inf)
        seg_min[a:b] = d.min(axis=1)
        obs_min = np.minimum(obs_min, d.min(axis=0))
    per_tick[:] = seg_min.reshape(n, sub).min(axis=1)
    return per_tick, obs_min


def _finite_or_none(v):
    v = float(v)
    return v if np.isfinite(v) else None


def _active_faults(scenario):
    """The [faults] entries that differ from 'no fault'."""
    from .faults import Faults

    clean = Faults().to_dict()
    return {k: v for k, v in scenario.fault_model().to_dict().items() if v != clean[k]}


def _summary(scenario, seed, log, obs_min, wall, loop_time):
    t, e_x, st = log["t"], log["e_x"], log["status"]
    n = len(st)
    duration = float(t[-1])
    min_c = float(np.min(log["clearance"])) if n else float("inf")
    k_min = int(np.argmin(log["clearance"])) if n and np.isfinite(min_c) else None
    after3 = t >= 3.0
    sensed = log["sensed"].sum(axis=1) if log["sensed"].size else np.zeros(n, int)
    return {
        "scenario": scenario.name,
        "seed": int(seed),
        "duration_s": duration,
        "steps": int(n),
        "min_clearance_m": _finite_or_none(min_c),
        "collided": bool(np.isfinite(min_c) and min_c <= 0.0),
        "tracking_rms_m": float(np.sqrt(np.mean(e_x ** 2))),
        "final_error_m": float(e_x[-1]),
        "attitude_error_max_rad": _finite_or_none(np.nanmax(log["att_angle"])) if n and np.any(np.isfinite(log["att_angle"])) else None,
        "relaxed_steps": int(np.sum(st == STATUS_CODE["relaxed"])),
        "safety_active_steps": int(np.sum(log["safety_active"])),
        "position_cbf_active_steps": int(np.sum(log["position_cbf_active"])),
        "fallback_steps": int(np.sum(st == STATUS_CODE["fallback"])),
        "wall_time_s": float(wall),
        "realtime_factor": float(duration / wall) if wall > 0 else None,
        # extras
        "tracking_rms_after_3s_m": float(np.sqrt(np.mean(e_x[after3] ** 2))) if after3.any() else None,
        "min_clearance_time_s": float(t[k_min]) if k_min is not None else None,
        "min_altitude_m": float(np.min(log["X"][:, 2])),  # no ground in the model: watch this
        "max_speed_mps": float(np.max(np.linalg.norm(log["X"][:, 3:6], axis=1))),
        "max_thrust_N": float(np.max(log["F"])) if n else None,
        "obstacles": int(len(obs_min)),
        "obstacles_sensed_max": int(sensed.max()) if n else 0,
        "obstacle_min_clearance_m": [_finite_or_none(v) for v in obs_min],
        "control_hz": scenario.control_hz,
        "plant_substeps": scenario.plant_substeps,
        "loop_time_s": float(loop_time),
        "faults": _active_faults(scenario),
        "plant": dict(scenario.plant) or {"kind": "builtin"},
    }
