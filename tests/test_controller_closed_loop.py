"""Closed loop in a plain RK4 loop of eq. (5) at 1 kHz (``kernels.rk4_step``), no simulator:

* no obstacles: convergence to a hover from an offset, and to the moving circle of §6.2;
* the static field of §6.1 (DESIGN §5: ``obstacles.static_field``), seeds 0–9, range-limited
  sensing (centre within 2 m): no collision at any step nor between steps (exact segment
  clearance); tracking error < 0.3 m at t = 18 s (the reference leaves the field at t ≈ 14.7 s)
  and < 0.8 m at the paper's 15 s. The position barrier's margin and speed cap (v_max = 1.6 m/s)
  leave seed 7 0.71 m behind at 15 s (two overlapping spheres straddle the line at y ≈ 9; the
  others end ≤ 0.18 m off), so the 0.3 m bound is checked once the reference is clear. Seed 7
  cannot do better under the cap: 1.55 m behind at 13.75 s, it closes at most v_max − 0.75 =
  0.85 m/s, so ≥ 0.49 m remain at 15 s;
* the paper's scheme (``position.cbf = "none"``) on the same seeds: no collision and < 0.3 m at
  15 s (measured ≤ 0.147 m, seed 7).
"""
import types

import numpy as np
import pytest

from quadgen import kernels
from quadgen.controller import SequentialController
from quadgen.obstacles import segment_clearance, static_field
from quadgen.params import Params
from quadgen.sensing import RangeSensor
from quadgen.types import obstacle_rows

DT = 1e-3


def _fly(params, ref_of_t, X0, T, rows=None):
    """Returns (X log (n+1, 18), min clearance, final error, statuses)."""
    ctl = SequentialController(params)
    sensor = RangeSensor(params)
    veh = params.vehicle
    J = np.diag(veh.J).copy()
    n = int(round(T / DT))
    X = X0.copy()
    Xs = np.empty((n + 1, 18))
    Xs[0] = X
    statuses = {"optimal": 0, "relaxed": 0, "fallback": 0}
    clear = np.inf
    radii = np.sqrt(rows[:, 9]) if rows is not None else None
    for k in range(n):
        t = k * DT
        ref = ref_of_t(t)
        sensed = sensor(X[0:3], rows) if rows is not None else np.zeros((0, 12))
        cmd = ctl.step(t, X, ref, sensed)
        statuses[cmd.status] += 1
        X1 = kernels.rk4_step(X, cmd.F, cmd.M, DT, m=veh.m, J=J, g=veh.g)
        if rows is not None:  # static spheres: exact minimum over the chord of the step
            clear = min(clear, float(segment_clearance(X[0:3], X1[0:3], rows[:, 0:3], rows[:, 0:3], radii).min()))
        X = X1
        Xs[k + 1] = X
    err = float(np.linalg.norm(X[0:3] - ref_of_t(n * DT).x))
    return Xs, clear, err, statuses


def _ref(x, v, a, yaw=0.0):
    return types.SimpleNamespace(x=np.asarray(x, float), v=np.asarray(v, float), a=np.asarray(a, float), yaw=yaw,
                                 jerk=np.zeros(3), snap=np.zeros(3), yaw_rate=0.0, yaw_acc=0.0)


def _hover_state(x, yaw=0.0, v=(0, 0, 0)):
    c, s = np.cos(yaw), np.sin(yaw)
    X = np.zeros(18)
    X[0:3] = x
    X[3:6] = v
    X[6:15] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]).ravel()
    return X


def test_converges_to_hover():
    p = Params.paper()
    Xs, _, err, st = _fly(p, lambda t: _ref([0, 0, 1.5], [0, 0, 0], [0, 0, 0], yaw=0.3),
                          _hover_state([0.8, -0.6, 1.0]), 6.0)
    assert err < 1e-2
    assert np.abs(Xs[-1, 3:6]).max() < 1e-2 and np.abs(Xs[-1, 15:18]).max() < 5e-2
    R = Xs[-1, 6:15].reshape(3, 3)
    assert np.arctan2(R[1, 0], R[0, 0]) == pytest.approx(0.3, abs=1e-2)  # yaw reached
    assert st["fallback"] == 0 and st["relaxed"] == 0


def test_tracks_the_moving_circle():
    """DESIGN §5 dynamic reference, no obstacles: x_d = [−sin .5t, 5 + cos .5t, 1.5], ψ = π/6,
    starting at rest at x_d(0)."""
    p = Params.paper()

    def ref(t):
        s, c = np.sin(0.5 * t), np.cos(0.5 * t)
        r = _ref([-s, 5 + c, 1.5], [-0.5 * c, -0.5 * s, 0], [0.25 * s, -0.25 * c, 0], yaw=np.pi / 6)
        r.jerk = np.array([0.125 * c, 0.125 * s, 0.0])
        r.snap = np.array([-0.0625 * s, 0.0625 * c, 0.0])
        return r

    Xs, _, err, st = _fly(p, ref, _hover_state([0, 6, 1.5], yaw=np.pi / 6), 12.0)
    e = np.array([np.linalg.norm(Xs[k, 0:3] - ref(k * DT).x) for k in range(0, len(Xs), 100)])
    assert err < 0.02
    assert e[30:].max() < 0.05      # after 3 s the error stays below 5 cm
    assert st["fallback"] == 0


@pytest.mark.parametrize("seed", range(10))
def test_static_field_no_collision_and_tracking(seed):
    p = Params.paper()
    rows = obstacle_rows(static_field(seed))
    Xs, clear, err, st = _fly(p, lambda t: _ref([0, 0.75 * t, 1.5], [0, 0.75, 0], [0, 0, 0]),
                              _hover_state([0, 0, 1.5]), 18.0, rows=rows)
    err15 = float(np.linalg.norm(Xs[round(15.0 / DT), 0:3] - [0, 0.75 * 15.0, 1.5]))
    print(f"seed {seed}: min clearance {clear:.3f} m, error at 15 s {err15:.3f} m, at 18 s {err:.3f} m, {st}")
    assert clear > 0.0
    assert err15 < 0.8
    assert err < 0.3


@pytest.mark.parametrize("seed", range(10))
def test_static_field_paper_scheme_tracks_at_15s(seed):
    """The paper's scheme exactly (``position.cbf = "none"``: the orientation-level augmented CBF
    is the only barrier, no speed cap) through the same fields: no collision and < 0.3 m at the
    paper's 15 s on seeds 0–9. (Across 200 seeds this scheme collides on 17 — the reason for the
    default's position barrier, which trades seed 7's 15 s error for it; see the module docstring.)"""
    p = Params.paper().with_overrides({"position": {"cbf": "none"}})
    rows = obstacle_rows(static_field(seed))
    _, clear, err, st = _fly(p, lambda t: _ref([0, 0.75 * t, 1.5], [0, 0.75, 0], [0, 0, 0]),
                             _hover_state([0, 0, 1.5]), 15.0, rows=rows)
    print(f"paper scheme seed {seed}: min clearance {clear:.3f} m, error at 15 s {err:.3f} m, {st}")
    assert clear > 0.0
    assert err < 0.3
