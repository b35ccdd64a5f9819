"""RotorPy as an external plant: with drag and motor lag off it is the same eq. (5)."""
import numpy as np
import pytest

pytest.importorskip("rotorpy")

from quadgen.dynamics import Plant  # noqa: E402
from quadgen.rotorpy_plant import RotorPyPlant  # noqa: E402

M_PAPER, J_PAPER = 0.52, np.array([2.32e-3, 2.32e-3, 7.6e-3])


def _open_loop(plants, seconds=1.0, dt=1e-3):
    X0 = np.concatenate([[0.0, 0.0, 1.5], [0.3, -0.1, 0.0], np.eye(3).ravel(), [0.1, 0.0, -0.2]])
    Xs = [X0.copy() for _ in plants]
    for k in range(int(round(seconds / dt))):
        t = k * dt
        F = M_PAPER * 9.81 * (1.0 + 0.1 * np.sin(3.0 * t))
        M = np.array([1e-3 * np.sin(5.0 * t), -2e-3 * np.cos(4.0 * t), 5e-4])
        for p, X in zip(plants, Xs):
            p.advance(X, F, M)
    return Xs


def test_rotorpy_without_drag_and_lag_matches_builtin_plant():
    ours = Plant(m=M_PAPER, J=J_PAPER, dt=1e-3)
    theirs = RotorPyPlant(m=M_PAPER, J=J_PAPER, dt=1e-3)
    Xa, Xb = _open_loop([ours, theirs], seconds=1.0)
    assert np.abs(Xa[0:3] - Xb[0:3]).max() < 1e-6
    assert np.abs(Xa[6:15] - Xb[6:15]).max() < 1e-6
    F, M = theirs.wrench()  # rotors reproduce the commanded wrench exactly when not lagging
    assert F == pytest.approx(M_PAPER * 9.81 * (1 + 0.1 * np.sin(3.0 * 0.999)), rel=1e-9)


def test_drag_and_motor_lag_change_the_flight():
    base = RotorPyPlant(m=M_PAPER, J=J_PAPER, dt=1e-3)
    drag = RotorPyPlant(m=M_PAPER, J=J_PAPER, dt=1e-3, drag=True)
    lag = RotorPyPlant(m=M_PAPER, J=J_PAPER, dt=1e-3, motor_lag=True)
    Xa, Xd, Xl = _open_loop([base, drag, lag], seconds=0.5)
    assert np.linalg.norm(Xa[3:6] - Xd[3:6]) > 1e-4  # drag slows the vehicle
    assert np.linalg.norm(Xa[15:18] - Xl[15:18]) > 1e-6  # lagging rotors respond late
    for X in (Xd, Xl):
        R = X[6:15].reshape(3, 3)
        assert np.abs(R.T @ R - np.eye(3)).max() < 1e-9


def test_rotor_saturation_clips_thrust():
    p = RotorPyPlant(m=M_PAPER, J=J_PAPER, dt=1e-3)
    X = np.concatenate([[0.0, 0.0, 1.5], np.zeros(3), np.eye(3).ravel(), np.zeros(3)])
    p.advance(X, 500.0, np.zeros(3))  # far above the 4 x 12.5 N the rotors can give
    F, _ = p.wrench()
    assert F == pytest.approx(4 * p.vehicle.k_eta * p.vehicle.rotor_speed_max ** 2)
    assert F < 51.0


def test_closed_loop_on_rotorpy_matches_builtin_plant_over_5s():
    """Issue 5: drag off, the controller flown on RotorPy stays within 1 cm of the built-in plant."""
    from quadgen import scenario as scn
    from quadgen import sim

    sc = scn.load("static").replace(duration=5.0)
    ours = sim.run(sc, seed=0)
    theirs = sim.run(sc.replace(plant={"kind": "rotorpy"}), seed=0)
    dx = np.linalg.norm(ours.log["X"][:, 0:3] - theirs.log["X"][:, 0:3], axis=1)
    assert dx.max() < 0.01, dx.max()
    assert theirs.summary["plant"] == {"kind": "rotorpy"} and not theirs.summary["collided"]


def test_plant_table_and_cli_flags_are_validated():
    import argparse

    from quadgen import scenario as scn

    sc = scn.load("static")
    with pytest.raises(ValueError, match="plant"):
        sc.replace(plant={"kind": "gazebo"})
    with pytest.raises(ValueError, match="unknown \\[plant\\] keys"):
        sc.replace(plant={"kind": "rotorpy", "wind": 3})
    p = argparse.ArgumentParser()
    scn.add_variant_arguments(p)
    with pytest.raises(ValueError, match="need --plant rotorpy"):
        scn.apply_variant_arguments(sc, p.parse_args(["--drag"]))
    v = scn.apply_variant_arguments(sc, p.parse_args(["--plant", "rotorpy", "--drag", "--fault", "mass_factor=1.1"]))
    assert v.plant == {"kind": "rotorpy", "drag": True} and v.faults == {"mass_factor": 1.1}
    with pytest.raises(ValueError, match="KEY=VALUE"):
        scn.apply_variant_arguments(sc, p.parse_args(["--fault", "mass_factor"]))
