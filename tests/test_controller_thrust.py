"""The commanded thrust F_c (controller module docstring, ``position.thrust_projection``).

Default: F_c = max(0, T·R e3), T = f* + m g e3 the (tilt-limited) thrust vector — the part of T
the body axis can deliver; DESIGN §4's F_c = ‖T‖ with ``thrust_projection = false``. Checked at
tilted and inverted attitudes, and in closed loop: recovery from a 60° tilt without straying more
than 1 m (with F_c = ‖T‖ the same start flies tens of metres away).
"""
import numpy as np
import pytest

from quadgen import kernels
from quadgen.controller import SequentialController
from quadgen.params import Params
from quadgen.types import Reference, State


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


REF = Reference(x=[0.0, 0.0, 1.5], v=[0.0, 0.0, 0.0], a=[0.0, 0.0, 0.0], yaw=0.0)


@pytest.mark.parametrize("angle_deg", [0.0, 20.0, 45.0, 80.0, 120.0, 180.0])
@pytest.mark.parametrize("projection", [True, False])
def test_Fc_is_the_projection_on_the_body_axis(angle_deg, projection):
    p = Params.paper().with_overrides({"position": {"thrust_projection": projection}})
    ctl = SequentialController(p)
    R = _rx(np.radians(angle_deg))
    st = State(x=[0.3, -0.2, 1.2], v=[0.1, 0.0, -0.2], R=R, Omega=[0.0, 0.0, 0.0])
    cmd = ctl.step(0.0, st, REF, [])
    m, g = p.vehicle.m, p.vehicle.g
    T = np.asarray(cmd.info["f_star"]) + np.array([0.0, 0.0, m * g])
    expected = max(0.0, float(T @ R[:, 2])) if projection else float(np.linalg.norm(T))
    assert cmd.info["F_c"] == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert 0.0 <= cmd.F <= p.vehicle.F_max and np.isfinite(cmd.M).all()
    if projection and angle_deg >= 120.0:
        assert cmd.info["F_c"] == 0.0  # body axis pointing down: no thrust toward the ground
    if angle_deg == 0.0:  # level: the two rules differ only by the horizontal part of T
        assert abs(cmd.info["F_c"] - float(np.linalg.norm(T))) <= np.hypot(T[0], T[1]) ** 2 / T[2]


def _recover(projection, tilt_deg=60.0, T=5.0):
    p = Params.paper().with_overrides({"position": {"thrust_projection": projection}})
    ctl = SequentialController(p)
    veh = p.vehicle
    J = np.diag(veh.J).copy()
    X = State(x=REF.x, v=[0.0, 0.0, 0.0], R=_rx(np.radians(tilt_deg)), Omega=[0.0, 0.0, 0.0]).flat()
    dev, dt = 0.0, 1e-3
    for k in range(int(round(T / dt))):
        cmd = ctl.step(k * dt, X, REF, [])
        X = kernels.rk4_step(X, cmd.F, cmd.M, dt, m=veh.m, J=J, g=veh.g)
        dev = max(dev, float(np.linalg.norm(X[0:3] - REF.x)))
    return float(np.linalg.norm(X[0:3] - REF.x)), dev


def test_recovers_from_a_60_degree_tilt():
    """Hover reference, start at it with R tilted 60°: back within 2 cm after 5 s, never more than
    1 m away (measured 0.74 m, mostly height). With F_c = ‖T‖ the same start is the fly-away seen in
    campaigns: full thrust along the tilted axis while the 0.038 N m torque turns it back — the
    vehicle ends tens of metres off (measured 34 m)."""
    err, dev = _recover(True)
    assert err < 0.02 and dev < 1.0
    err_norm, dev_norm = _recover(False)
    assert dev_norm > 5.0
