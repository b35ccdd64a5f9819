"""Obstacle fields of the paper's two experiments (DESIGN §5, paper §6), their motion, and
clearance along the continuous trajectory.

* :func:`static_field` — §6.1: ``n`` spheres, centres uniform in ``box``, radii uniform in
  ``radius``; a sphere that would contain the start point plus ``margin`` is resampled.
* :func:`shooting_field` — §6.2: obstacles appear on the walls of a box around the reference
  circle, a wave every ``period`` seconds, and fly in a straight line at ``speed`` toward the
  point where the quadrotor is at their launch instant (so their velocity is fixed during the
  closed loop by :meth:`ObstacleField.launch`).
* :class:`ObstacleField` — arrays of spheres with launch times and constant velocities;
  ``rows(t)`` gives the (N, 12) kernel rows ``[xo, vo, ao, b, ḃ, b̈]`` of the obstacles that
  exist at t (the controller's fast path).
* :func:`segment_clearance` — the exact minimum of ``‖x − x_o‖ − radius`` over one plant step
  when the relative motion is linear in the step (exact for constant-velocity obstacles and a
  straight chord of the quadrotor path; the chord deviates from the true path by at most
  ``max‖ẍ‖ dt² / 8``, about 2.5 µm at 20 m/s² and 1 kHz).

Every sampler takes a seed and uses ``numpy.random.default_rng(seed)`` only, so the same seed
gives the same field on every machine.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .types import Obstacle

STATIC_BOX = ((-2.5, 2.5), (0.0, 10.0), (0.0, 5.0))

WALLS = ("x-", "x+", "y-", "y+", "z-", "z+")


def _sample_sphere(rng, lo, hi, radius):
    return rng.uniform(lo, hi), float(rng.uniform(radius[0], radius[1]))


def static_field(seed, *, n=40, box=STATIC_BOX, radius=(0.25, 1.0), start=(0.0, 0.0, 1.5),
                 margin=0.3, max_tries=10000):
    """The §6.1 static field: ``n`` spheres with centres uniform in ``box`` and radii uniform in
    ``radius``; a sphere with ``‖c − start‖ ≤ r + margin`` is redrawn (centre and radius).

    Returns a list of :class:`~quadgen.types.Obstacle` (zero velocity).
    """
    rng = np.random.default_rng(seed)
    lo = np.array([b[0] for b in box], dtype=float)
    hi = np.array([b[1] for b in box], dtype=float)
    start = np.asarray(start, dtype=float)
    if np.any(hi < lo) or radius[1] < radius[0] or radius[0] <= 0.0:
        raise ValueError(f"bad box {box} or radius range {radius}")
    out = []
    for _ in range(int(n)):
        for _try in range(max_tries):
            c, r = _sample_sphere(rng, lo, hi, radius)
            if np.linalg.norm(c - start) > r + margin:
                break
        else:
            raise RuntimeError("could not place a sphere clear of the start; shrink radius or margin")
        out.append(Obstacle(center=c, radius=r))
    return out


@dataclass
class ObstacleField:
    """Spheres ``i`` with centre ``centers[i] + velocities[i] (t − t_launch[i])`` for
    ``t ≥ t_launch[i]``; before that the obstacle does not exist (not sensed, no clearance).

    ``aim[i]`` True means the velocity is not yet known: at launch it is set to ``speed[i]``
    toward the quadrotor's position (see :meth:`launch`). ``t_launch = -inf`` for static ones.
    """

    centers: np.ndarray                 # (N, 3) centre at launch
    radii: np.ndarray                   # (N,)
    velocities: np.ndarray = None       # (N, 3)
    t_launch: np.ndarray = None         # (N,)
    speed: np.ndarray = None            # (N,) launch speed of aimed obstacles
    aim: np.ndarray = None              # (N,) bool: velocity still to be fixed at launch
    skipped: np.ndarray = None          # (N,) bool: launch cancelled (would spawn on the vehicle)
    spawn_margin: float = 0.3
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.centers = np.ascontiguousarray(self.centers, dtype=float).reshape(-1, 3)
        n = len(self.centers)
        self.radii = np.ascontiguousarray(self.radii, dtype=float).reshape(n)
        if np.any(self.radii <= 0.0):
            raise ValueError("obstacle radii must be > 0")
        z3 = np.zeros((n, 3))
        self.velocities = z3.copy() if self.velocities is None else np.array(self.velocities, dtype=float).reshape(n, 3)
        self.t_launch = np.full(n, -np.inf) if self.t_launch is None else np.array(self.t_launch, dtype=float).reshape(n)
        self.speed = np.zeros(n) if self.speed is None else np.array(self.speed, dtype=float).reshape(n)
        self.aim = np.zeros(n, bool) if self.aim is None else np.array(self.aim, dtype=bool).reshape(n)
        self.skipped = np.zeros(n, bool) if self.skipped is None else np.array(self.skipped, dtype=bool).reshape(n)
        self._b = self.radii ** 2
        self._initial = (self.velocities.copy(), self.aim.copy(), self.skipped.copy())

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_obstacles(cls, obstacles, **kw):
        """A static (always present) field from a list of Obstacle. Non-zero velocities are kept
        (constant-velocity motion); accelerations and radius rates are not supported here."""
        obstacles = list(obstacles)
        if not obstacles:
            return cls(np.zeros((0, 3)), np.zeros(0), **kw)
        for o in obstacles:
            if np.any(o.acceleration != 0.0) or o.radius_rate != 0.0 or o.radius_acc != 0.0:
                raise ValueError("ObstacleField supports constant-velocity spheres of fixed radius only")
        return cls(np.array([o.center for o in obstacles]), np.array([o.radius for o in obstacles]),
                   velocities=np.array([o.velocity for o in obstacles]), **kw)

    def __len__(self):
        return len(self.radii)

    def reset(self):
        """Undo launches (velocities of aimed obstacles back to unknown)."""
        v, a, s = self._initial
        self.velocities[:] = v
        self.aim[:] = a
        self.skipped[:] = s

    # ------------------------------------------------------------------ motion
    def active(self, t):
        """(N,) bool: launched at or before t and not cancelled."""
        return (self.t_launch <= t) & ~self.skipped

    def positions(self, t):
        """(N, 3) centres at time t (an unlaunched obstacle sits at its launch point)."""
        # static obstacles (t_launch = -inf) move from their centre at t = 0
        dt = np.where(np.isfinite(self.t_launch), np.maximum(t - self.t_launch, 0.0), t)
        return self.centers + self.velocities * dt[:, None]

    def positions_at(self, ts):
        """(K, N, 3) centres at the times ts (K,) (vectorised :meth:`positions`)."""
        ts = np.asarray(ts, dtype=float)[:, None]
        dt = np.where(np.isfinite(self.t_launch), np.maximum(ts - self.t_launch, 0.0), ts)
        return self.centers + self.velocities * dt[..., None]

    def active_at(self, ts):
        """(K, N) bool: :meth:`active` at the times ts."""
        return (self.t_launch <= np.asarray(ts, dtype=float)[:, None]) & ~self.skipped

    def launch(self, t, x):
        """Fix the velocity of every aimed obstacle with ``t_launch ≤ t`` that has not been
        launched yet: ``speed`` toward the quadrotor position ``x`` at this instant. An obstacle
        whose launch sphere (plus ``spawn_margin``) would contain x is cancelled (``skipped``).
        Returns the indices launched now."""
        due = np.flatnonzero(self.aim & (self.t_launch <= t) & ~self.skipped)
        x = np.asarray(x, dtype=float)
        for i in due:
            p = self.centers[i]
            d = x - p
            dist = float(np.linalg.norm(d))
            if dist <= self.radii[i] + self.spawn_margin:
                self.skipped[i] = True
            else:
                self.velocities[i] = self.speed[i] * d / dist
            self.aim[i] = False
        return due

    def rows(self, t, mask=None):
        """(K, 12) kernel rows of the obstacles active at t (or of ``mask`` if given)."""
        if mask is None:
            mask = self.active(t)
        c = self.positions(t)[mask]
        k = len(c)
        out = np.zeros((k, 12))
        out[:, 0:3] = c
        out[:, 3:6] = self.velocities[mask]
        out[:, 9] = self._b[mask]
        return out

    def obstacles(self, t):
        """The active obstacles at t as a list of Obstacle."""
        m = self.active(t)
        return [Obstacle(center=c, radius=r, velocity=v)
                for c, r, v in zip(self.positions(t)[m], self.radii[m], self.velocities[m])]

    def clearance(self, t, x):
        """(N,) ``‖x − x_o(t)‖ − radius``, +inf for obstacles not active at t."""
        d = np.linalg.norm(self.positions(t) - np.asarray(x, dtype=float), axis=1) - self.radii
        return np.where(self.active(t), d, np.inf)


# ---------------------------------------------------------------------------- dynamic field
DYNAMIC_BOX = ((-3.5, 3.5), (1.5, 8.5), (0.5, 2.5))


def shooting_field(seed, *, n_waves=6, per_wave=2, period=2.0, first_wave=0.0,
                   box=DYNAMIC_BOX, walls=("x-", "x+", "y-", "y+"), radius=(0.25, 0.5),
                   speed=1.5, spawn_margin=0.3):
    """The §6.2 shooting field: ``n_waves`` waves of ``per_wave`` spheres, wave k launched at
    ``first_wave + k·period``. Each sphere starts at a uniform point of a wall drawn uniformly
    from ``walls`` (faces of ``box``: 'x-' is the face x = box[0][0], …; on a face the other two
    coordinates are uniform over the box), radius uniform in ``radius``, and flies at ``speed``
    toward the quadrotor's position at its launch instant.

    Defaults (our reading of "12 obstacles … every 2 seconds" over the 12 s run): 6 waves × 2 =
    12 spheres at t = 0, 2, …, 10 s; the box is the reference circle's square (centre (0, 5),
    radius 1) grown by 2.5 m in x and y, so every launch point is outside the 2 m sensing
    range of a vehicle on the circle; z in [0.5, 2.5] around the 1.5 m flight altitude.
    """
    rng = np.random.default_rng(seed)
    lo = np.array([b[0] for b in box], dtype=float)
    hi = np.array([b[1] for b in box], dtype=float)
    walls = tuple(walls)
    for w in walls:
        if w not in WALLS:
            raise ValueError(f"unknown wall {w!r}; choose from {WALLS}")
    n = int(n_waves) * int(per_wave)
    centers = np.zeros((n, 3))
    radii = np.zeros(n)
    t_launch = np.zeros(n)
    for i in range(n):
        w = walls[int(rng.integers(len(walls)))]
        p = rng.uniform(lo, hi)
        axis = "xyz".index(w[0])
        p[axis] = lo[axis] if w[1] == "-" else hi[axis]
        centers[i] = p
        radii[i] = rng.uniform(radius[0], radius[1])
        t_launch[i] = first_wave + (i // int(per_wave)) * period
    return ObstacleField(centers, radii, t_launch=t_launch, speed=np.full(n, float(speed)),
                         aim=np.ones(n, bool), spawn_margin=spawn_margin,
                         meta=dict(kind="shooting", seed=seed))


# ---------------------------------------------------------------------------- clearance
def segment_clearance(x0, x1, c0, c1, radii):
    """Exact minimum over τ ∈ [0, 1] of ``‖(x0 + τ(x1−x0)) − (c0 + τ(c1−c0))‖ − radius``.

    x0, x1: (3,) or (K, 3) vehicle positions at the ends of the step(s); c0, c1: (..., N, 3)
    obstacle centres; radii (N,). Returns (..., N) minimum clearances.
    """
    x0 = np.asarray(x0, dtype=float)
    x1 = np.asarray(x1, dtype=float)
    c0 = np.asarray(c0, dtype=float)
    c1 = np.asarray(c1, dtype=float)
    # component by component: ~3x faster than einsum over a trailing axis of length 3
    d0 = [x0[..., None, i] - c0[..., i] for i in range(3)]
    dd = [(x1[..., None, i] - c1[..., i]) - d0[i] for i in range(3)]
    a = dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2]
    b = d0[0] * dd[0] + d0[1] * dd[1] + d0[2] * dd[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.clip(-b / a, 0.0, 1.0)
    tau = np.where(a > 0.0, tau, 0.0)
    e = [d0[i] + tau * dd[i] for i in range(3)]
    return np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) - radii
