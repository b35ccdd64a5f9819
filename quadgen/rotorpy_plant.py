"""An external plant: RotorPy's multirotor (PyPI ``rotorpy``, optional) under our controller.

RotorPy integrates its own rigid-body + rotor model (quaternion scalar-last, z up, body rates)
with scipy's ``solve_ivp``; we command it through its ``cmd_ctbm`` abstraction (collective
thrust and body moments), which RotorPy allocates to four rotor speeds clipped to
[rotor_speed_min, rotor_speed_max]. The vehicle is RotorPy's Hummingbird with the paper's mass
and inertia (DESIGN §2).

Switches:
* ``drag``: RotorPy's aerodynamics (parasitic frame drag, rotor drag / induced inflow,
  translational lift); off zeroes every aerodynamic coefficient.
* ``motor_lag``: the first-order rotor response ``ω̇ = (ω_cmd − ω)/τ_m`` (τ_m = 5 ms); off
  sets the rotor speeds to the commanded ones at the start of every step and freezes them
  during it (τ_m → ∞), i.e. the commanded wrench is held exactly (ZOH), as in our plant.

``RotorPyPlant.advance(X, F, M, positions=None)`` has the interface of
:class:`quadgen.dynamics.Plant`, so the simulator can fly either.
"""
import numpy as np

from .dynamics import GRAVITY, _as_J

AERO_KEYS = ("c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_h", "k_flap")
FROZEN_TAU = 1e12  # s: rotor speeds do not move within a step


def _require_rotorpy():
    try:
        from rotorpy.vehicles.hummingbird_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError as e:  # pragma: no cover - depends on the install
        raise RuntimeError("the RotorPy plant needs the optional dependency: pip install 'quadgen[rotorpy]'") from e
    return Multirotor, quad_params


def _quat_from_R(R):
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat()  # [x, y, z, w], scalar last like RotorPy


def _R_from_quat(q):
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(q).as_matrix()


class RotorPyPlant:
    """RotorPy Hummingbird with mass m and inertia J, advanced by ZOH control periods of dt."""

    def __init__(self, *, m, J, g=GRAVITY, dt=1e-3, substeps=1, drag=False, motor_lag=False,
                 integrator_kwargs=None, overrides=None):
        if dt <= 0.0 or int(substeps) < 1:
            raise ValueError(f"need dt > 0 and substeps >= 1, got dt={dt}, substeps={substeps}")
        Multirotor, base = _require_rotorpy()
        J = _as_J(J)
        p = dict(base)
        p.update(mass=float(m), Ixx=J[0, 0], Iyy=J[1, 1], Izz=J[2, 2], Ixy=J[0, 1], Ixz=J[0, 2], Iyz=J[1, 2])
        if not drag:
            p.update({k: 0.0 for k in AERO_KEYS})
        self.tau_m = float(p["tau_m"])
        if not motor_lag:
            p["tau_m"] = FROZEN_TAU
        p.update(overrides or {})
        kw = {"method": "RK45", "rtol": 1e-8, "atol": 1e-10} if integrator_kwargs is None else integrator_kwargs
        self.vehicle = Multirotor(p, control_abstraction="cmd_ctbm", aero=bool(drag), integrator_kwargs=kw)
        # RotorPy fixes g = 9.81; use ours so the two plants see the same gravity
        self.vehicle.g = float(g)
        self.vehicle.weight = np.array([0.0, 0.0, -float(m) * float(g)])
        self.m, self.J, self.g = float(m), J, float(g)
        self.dt, self.substeps = float(dt), int(substeps)
        self.h = self.dt / self.substeps
        self.drag, self.motor_lag = bool(drag), bool(motor_lag)
        self.reset()

    def reset(self):
        """Rotors spinning at hover speed."""
        w_hover = np.sqrt(self.m * self.g / (4.0 * self.vehicle.k_eta))
        self.rotor_speeds = np.full(4, w_hover)

    def _state(self, X):
        return {"x": X[0:3].copy(), "v": X[3:6].copy(), "q": _quat_from_R(X[6:15].reshape(3, 3)),
                "w": X[15:18].copy(), "wind": np.zeros(3), "rotor_speeds": self.rotor_speeds.copy()}

    def advance(self, X, F, M, positions=None):
        """One control period with (F, M) held; X (18,) updated in place and returned."""
        control = {"cmd_thrust": float(F), "cmd_moment": np.array(M, dtype=float)}
        veh = self.vehicle
        state = self._state(X)
        for i in range(self.substeps):
            if not self.motor_lag:
                cmd = veh.get_cmd_motor_speeds(state, control)
                state["rotor_speeds"] = np.clip(cmd, veh.rotor_speed_min, veh.rotor_speed_max)
            state = veh.step(state, control, self.h)
            if positions is not None:
                positions[i] = state["x"]
        self.rotor_speeds = np.array(state["rotor_speeds"], dtype=float)
        X[0:3] = state["x"]
        X[3:6] = state["v"]
        X[6:15] = _R_from_quat(state["q"]).reshape(9)
        X[15:18] = state["w"]
        return X

    def wrench(self):
        """(F, M) the rotors produce now (body frame), for diagnostics."""
        veh = self.vehicle
        f = veh.k_eta * self.rotor_speeds ** 2
        TM = veh.f_to_TM @ f
        return float(TM[0]), TM[1:4]
