"""Robustness knobs: the faults a real vehicle adds between the world and the controller.

A scenario's ``[faults]`` table (all default to "no fault"):

| key | model |
| --- | --- |
| ``position_noise_m`` | each reported obstacle centre gets i.i.d. N(0, σ_p² I) noise, drawn anew every tick |
| ``velocity_noise_mps`` | each reported obstacle velocity gets i.i.d. N(0, σ_v² I) noise, every tick |
| ``latency_s`` | the controller at time t is given the detections the sensor made at t − τ (rounded to whole control ticks): stale positions, and obstacles that entered range in the last τ are not yet seen |
| ``drop_probability`` | each detection is independently missing from a tick's report with probability p |
| ``mass_factor`` | the true plant mass is m · factor (the controller keeps the nominal m) |
| ``inertia_factor`` | the true plant inertia is J · factor (the controller keeps the nominal J) |
| ``actuator_tau_s`` | first-order lag between command and applied thrust and moment: u̇ = (u_cmd − u)/τ, exact for the held command over a tick |

Noise and drops come from a generator seeded by the run's seed, so a faulty run is as
reproducible as a clean one. Noise is added to what the controller sees only; clearance is
always measured against the true obstacles.
"""
from collections import deque
from dataclasses import asdict, dataclass

import numpy as np

FAULT_SEED_OFFSET = 0x5EED  # decorrelates the fault stream from the obstacle field's stream


@dataclass(frozen=True)
class Faults:
    position_noise_m: float = 0.0
    velocity_noise_mps: float = 0.0
    latency_s: float = 0.0
    drop_probability: float = 0.0
    mass_factor: float = 1.0
    inertia_factor: float = 1.0
    actuator_tau_s: float = 0.0

    def __post_init__(self):
        for k, v in asdict(self).items():
            if not np.isfinite(v):
                raise ValueError(f"[faults] {k} must be finite, got {v}")
        for k in ("position_noise_m", "velocity_noise_mps", "latency_s", "actuator_tau_s"):
            if getattr(self, k) < 0.0:
                raise ValueError(f"[faults] {k} must be >= 0, got {getattr(self, k)}")
        if not 0.0 <= self.drop_probability < 1.0:
            raise ValueError(f"[faults] drop_probability must be in [0, 1), got {self.drop_probability}")
        for k in ("mass_factor", "inertia_factor"):
            if getattr(self, k) <= 0.0:
                raise ValueError(f"[faults] {k} must be > 0, got {getattr(self, k)}")

    @classmethod
    def from_dict(cls, d):
        d = dict(d or {})
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown [faults] keys {sorted(unknown)}; expected {sorted(cls.__dataclass_fields__)}")
        return cls(**{k: float(v) for k, v in d.items()})

    def to_dict(self):
        return asdict(self)

    @property
    def senses_cleanly(self):
        return (self.position_noise_m == 0.0 and self.velocity_noise_mps == 0.0 and self.latency_s == 0.0
                and self.drop_probability == 0.0)

    @property
    def actuates_cleanly(self):
        return self.actuator_tau_s == 0.0

    def true_vehicle(self, m, J):
        """(m, J) of the plant the controller does not know exactly."""
        return m * self.mass_factor, np.asarray(J, dtype=float) * self.inertia_factor

    def sensor(self, dt, seed):
        """A :class:`FaultySensor` for control period dt, or None when sensing is clean."""
        return None if self.senses_cleanly else FaultySensor(self, dt, seed)

    def actuator(self, dt, F0, M0=(0.0, 0.0, 0.0)):
        """An :class:`ActuatorLag` for control period dt starting at (F0, M0), or None."""
        return None if self.actuates_cleanly else ActuatorLag(self.actuator_tau_s, dt, F0, M0)


class FaultySensor:
    """Delays, drops and perturbs the detections of the range-limited sensor."""

    def __init__(self, faults, dt, seed):
        self.f = faults
        self.delay = int(round(faults.latency_s / dt))
        self.rng = np.random.default_rng([int(seed), FAULT_SEED_OFFSET])
        self.queue = deque()

    def __call__(self, idx, rows):
        """(idx, rows) the controller is told this tick, from the true detections (idx, rows)."""
        f, rng = self.f, self.rng
        if self.delay:
            self.queue.append((idx, rows))
            if len(self.queue) <= self.delay:
                return idx[:0], rows[:0]
            idx, rows = self.queue.popleft()
        if len(idx) == 0:
            return idx, rows
        if f.drop_probability > 0.0:
            keep = rng.random(len(idx)) >= f.drop_probability
            idx, rows = idx[keep], rows[keep]
        if f.position_noise_m > 0.0 or f.velocity_noise_mps > 0.0:
            rows = rows.copy()
            if f.position_noise_m > 0.0:
                rows[:, 0:3] += rng.normal(0.0, f.position_noise_m, (len(idx), 3))
            if f.velocity_noise_mps > 0.0:
                rows[:, 3:6] += rng.normal(0.0, f.velocity_noise_mps, (len(idx), 3))
        return idx, rows


class ActuatorLag:
    """u̇ = (u_cmd − u)/τ for u = (F, M), integrated exactly over a tick with u_cmd held.

    Returns the tick's average applied input, which is what a ZOH plant step should see:
    ū = u_cmd + (u0 − u_cmd) τ/dt (1 − e^(−dt/τ)).
    """

    def __init__(self, tau, dt, F0, M0):
        self.a = float(np.exp(-dt / tau))
        self.avg = float(tau / dt * (1.0 - self.a))
        self.u = np.concatenate([[float(F0)], np.asarray(M0, dtype=float)])

    def __call__(self, F, M):
        cmd = np.array([F, M[0], M[1], M[2]], dtype=float)
        u0 = self.u
        mean = cmd + (u0 - cmd) * self.avg
        self.u = cmd + (u0 - cmd) * self.a
        return float(mean[0]), mean[1:4]
