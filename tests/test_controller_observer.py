"""The disturbance observer of the position level (``position.observer_tau``, controller docstring).

m v' = F R e3 − m g e3 + m d with d unmodelled (here: the plant 10 % heavier than the model, so
d = (F/m_true − F/m) R e3). Checked: d̂ converges to the true d, removes the steady-state sag of
the tracking loop (which has no integral action), is limited to ``observer_max``·g, restarts on
reset, and is exactly zero-effect when switched off.
"""
import numpy as np
import pytest

from quadgen import kernels
from quadgen.controller import SequentialController
from quadgen.params import Params
from quadgen.types import Reference, State

REF = Reference(x=[0.0, 0.0, 1.5], v=[0.0, 0.0, 0.0], a=[0.0, 0.0, 0.0], yaw=0.0)


def _hover_with_mass(params, mass_factor, T=4.0, dt=1e-3):
    ctl = SequentialController(params)
    veh = params.vehicle
    J = np.diag(veh.J).copy()
    X = State.hover(REF.x).flat()
    info = None
    for k in range(int(round(T / dt))):
        cmd = ctl.step(k * dt, X, REF, [])
        info = cmd.info
        X = kernels.rk4_step(X, cmd.F, cmd.M, dt, m=veh.m * mass_factor, J=J, g=veh.g)
    return ctl, X, info, cmd


def test_estimate_converges_and_removes_the_sag():
    p = Params.paper()
    m, g = p.vehicle.m, p.vehicle.g
    _, X, info, cmd = _hover_with_mass(p, 1.1)
    R = X[6:15].reshape(3, 3)
    d_true = (cmd.F / (1.1 * m) - cmd.F / m) * R[:, 2]
    np.testing.assert_allclose(info["d_hat"], d_true, atol=5e-3)
    assert info["d_hat"][2] == pytest.approx(-0.1 * g, rel=0.02)  # F = m(g − d), d = F(1/1.1m − 1/m)
    assert np.linalg.norm(X[0:3] - REF.x) < 5e-3
    off = p.with_overrides({"position": {"observer_tau": 0.0}})
    _, X0, info0, _ = _hover_with_mass(off, 1.1)
    assert "d_hat" not in info0
    sag = REF.x[2] - X0[2]
    assert sag > 0.05  # without it the loop settles m|d|/k1-ish below the reference


def test_no_mismatch_means_no_estimate():
    p = Params.paper()
    _, X, info, _ = _hover_with_mass(p, 1.0, T=2.0)
    assert np.linalg.norm(info["d_hat"]) < 1e-3
    assert np.linalg.norm(X[0:3] - REF.x) < 1e-3


def test_estimate_is_limited_and_reset():
    p = Params.paper().with_overrides({"position": {"observer_max": 0.05}})
    ctl, _, info, _ = _hover_with_mass(p, 1.5, T=1.0)
    assert np.linalg.norm(info["d_hat"]) == pytest.approx(0.05 * p.vehicle.g, rel=1e-9)
    ctl.reset()
    cmd = ctl.step(0.0, State.hover(REF.x), REF, [])
    assert np.all(cmd.info["d_hat"] == 0.0)


def test_estimate_restarts_after_an_invalid_state():
    p = Params.paper()
    ctl, _, _, _ = _hover_with_mass(p, 1.2, T=0.5)
    X = State.hover(REF.x).flat()
    X[0] = np.nan
    assert ctl.step(0.5, X, REF, []).status == "fallback"
    d_before = ctl.step(0.501, State.hover(REF.x), REF, []).info["d_hat"].copy()
    d_after = ctl.step(0.502, State.hover(REF.x), REF, []).info["d_hat"]
    assert np.all(np.isfinite(d_after)) and np.allclose(d_before, d_after, atol=1.0)
