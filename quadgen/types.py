"""Plain data types crossing the public API: vehicle state, reference, obstacle, command.

Arrays are converted to float64 on construction and checked for shape and finiteness, so a
bad value fails here with a message that names the field, not deep inside a solver.
"""
from dataclasses import dataclass, field

import numpy as np


def _array(name, value, shape):
    a = np.array(value, dtype=float)  # a copy: callers may reuse their buffers
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains a non-finite value: {a}")
    return a


def _scalar(name, value):
    v = float(value)
    if not np.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


@dataclass(frozen=True)
class State:
    """Quadrotor state on TSE(3): position x, velocity v (world), R body-to-world, body rate Omega."""

    x: np.ndarray
    v: np.ndarray
    R: np.ndarray
    Omega: np.ndarray

    def __post_init__(self):
        for name, shape in (("x", (3,)), ("v", (3,)), ("R", (3, 3)), ("Omega", (3,))):
            object.__setattr__(self, name, _array(f"State.{name}", getattr(self, name), shape))

    def flat(self):
        """X = [x, v, R row-major, Omega] (18,)."""
        return np.concatenate([self.x, self.v, self.R.reshape(9), self.Omega])

    @classmethod
    def from_flat(cls, X):
        X = np.asarray(X, dtype=float)
        return cls(x=X[0:3], v=X[3:6], R=X[6:15].reshape(3, 3), Omega=X[15:18])

    @classmethod
    def hover(cls, x, yaw=0.0):
        """At rest at x with R = Rz(yaw)."""
        c, s = np.cos(yaw), np.sin(yaw)
        return cls(x=x, v=np.zeros(3), R=np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]),
                   Omega=np.zeros(3))


@dataclass(frozen=True)
class Reference:
    """Flat-output reference: position x, velocity v, acceleration a, yaw (and optional higher
    derivatives jerk, snap and yaw_rate, yaw_acc, used for feed-forward where available)."""

    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    yaw: float = 0.0
    jerk: np.ndarray = None
    snap: np.ndarray = None
    yaw_rate: float = 0.0
    yaw_acc: float = 0.0

    def __post_init__(self):
        for name in ("x", "v", "a"):
            object.__setattr__(self, name, _array(f"Reference.{name}", getattr(self, name), (3,)))
        for name in ("jerk", "snap"):
            value = getattr(self, name)
            object.__setattr__(self, name, np.zeros(3) if value is None else _array(f"Reference.{name}", value, (3,)))
        for name in ("yaw", "yaw_rate", "yaw_acc"):
            object.__setattr__(self, name, _scalar(f"Reference.{name}", getattr(self, name)))


@dataclass(frozen=True)
class Obstacle:
    """A sphere of centre `center` and radius `radius` moving with `velocity`, `acceleration`
    (world frame); `radius_rate`, `radius_acc` let the radius change in time."""

    center: np.ndarray
    radius: float
    velocity: np.ndarray = None
    acceleration: np.ndarray = None
    radius_rate: float = 0.0
    radius_acc: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "center", _array("Obstacle.center", self.center, (3,)))
        for name in ("velocity", "acceleration"):
            value = getattr(self, name)
            object.__setattr__(self, name, np.zeros(3) if value is None else _array(f"Obstacle.{name}", value, (3,)))
        for name in ("radius", "radius_rate", "radius_acc"):
            object.__setattr__(self, name, _scalar(f"Obstacle.{name}", getattr(self, name)))
        if self.radius <= 0.0:
            raise ValueError(f"Obstacle.radius must be > 0, got {self.radius}")

    def row(self):
        """Kernel row [xo(3), vo(3), ao(3), b, b_dot, b_ddot] with b = radius^2."""
        r, rd, rdd = self.radius, self.radius_rate, self.radius_acc
        return np.concatenate([self.center, self.velocity, self.acceleration,
                               [r * r, 2.0 * r * rd, 2.0 * (rd * rd + r * rdd)]])


def obstacle_rows(obstacles):
    """(N, 12) kernel rows from a list of Obstacle, or a validated copy of an (N, 12) array."""
    if isinstance(obstacles, np.ndarray):
        rows = np.ascontiguousarray(obstacles, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != 12:
            raise ValueError(f"obstacle array must have shape (N, 12), got {rows.shape}")
        if not np.all(np.isfinite(rows)):
            raise ValueError("obstacle array contains a non-finite value")
        if np.any(rows[:, 9] <= 0.0):
            raise ValueError("obstacle radius^2 (column 9) must be > 0")
        return rows
    if len(obstacles) == 0:
        return np.zeros((0, 12))
    return np.array([o.row() for o in obstacles])


@dataclass
class Command:
    """Controller output: thrust F [N], body moment M (3,) [N m], status and diagnostics."""

    F: float
    M: np.ndarray
    status: str
    info: dict = field(default_factory=dict)
