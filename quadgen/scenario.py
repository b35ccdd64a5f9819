"""Scenario files: the paper's experiments (and yours) as TOML.

``load("static")`` / ``load("dynamic")`` read the files shipped in ``quadgen/scenarios/``;
``load("path/to/file.toml")`` reads your own. The tables:

``name, description, duration, seed``
``[rates]``      ``control_hz`` (ZOH control rate), ``plant_substeps`` (RK4 steps per period)
``[reference]``  ``kind = "line"`` (``origin``, ``velocity``), ``"circle"`` (``center``, ``radius``,
                 ``omega``, ``phase``: ``x_d = c + r [−sin(ωt+φ), cos(ωt+φ), 0]``) or ``"hover"``
                 (``position``); all with a constant ``yaw``
``[start]``      ``position``, ``velocity``, ``yaw``, ``omega`` — any omitted key hovers at the
                 reference at t = 0 (position x_d(0), zero velocity, R = Rz(ψ_d(0)), Ω = 0)
``[obstacles]``  ``kind = "static"`` (``count, box, radius, start_margin``; see
                 :func:`quadgen.obstacles.static_field`), ``"shooting"`` (``n_waves, per_wave, period,
                 first_wave, box, walls, radius, speed, spawn_margin``; see
                 :func:`quadgen.obstacles.shooting_field`), ``"list"`` (``spheres = [{center,
                 radius, velocity?}, …]``) or ``"none"``
``[plots]``      ``snapshots`` (times of the snapshot panels)
``[controller]`` nested overrides passed to ``Params.paper().with_overrides(...)``
``[faults]``     robustness knobs of :mod:`quadgen.faults` (sensor noise, latency, drops, model
                 mismatch, actuator lag); absent = no fault
``[plant]``      ``kind = "builtin"`` (eq. 5, RK4 kernel; the default) or ``"rotorpy"`` (RotorPy's
                 multirotor, :mod:`quadgen.rotorpy_plant`, with ``drag`` and ``motor_lag`` booleans)
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from . import obstacles as _obs
from .types import Reference

BUILTIN = ("static", "dynamic")


# ---------------------------------------------------------------------------- references
class Trajectory:
    """A flat-output reference: ``sample(t)`` gives x, v, a, jerk, snap ((K, 3) for array t)."""

    yaw = 0.0

    def sample(self, t):  # pragma: no cover - abstract
        raise NotImplementedError

    def __call__(self, t):
        """The :class:`~quadgen.types.Reference` at time t."""
        x, v, a, j, s = self.sample(float(t))
        return Reference(x=x, v=v, a=a, yaw=self.yaw, jerk=j, snap=s)


class Line(Trajectory):
    def __init__(self, origin, velocity, yaw=0.0):
        self.origin = np.array(origin, dtype=float).reshape(3)
        self.velocity = np.array(velocity, dtype=float).reshape(3)
        self.yaw = float(yaw)

    def sample(self, t):
        t = np.asarray(t, dtype=float)
        tt = t[..., None]
        z = np.zeros(t.shape + (3,))
        return self.origin + self.velocity * tt, self.velocity + z, z, z.copy(), z.copy()


class Hover(Line):
    def __init__(self, position, yaw=0.0):
        super().__init__(position, (0.0, 0.0, 0.0), yaw)


class Circle(Trajectory):
    """``x_d = c + r [−sin θ, cos θ, 0]``, θ = ωt + φ (the paper's §6.2 circle for c = (0, 5, 1.5),
    r = 1, ω = 0.5, φ = 0)."""

    def __init__(self, center, radius, omega, phase=0.0, yaw=0.0):
        self.center = np.array(center, dtype=float).reshape(3)
        self.radius = float(radius)
        self.omega = float(omega)
        self.phase = float(phase)
        self.yaw = float(yaw)

    def sample(self, t):
        t = np.asarray(t, dtype=float)
        th = self.omega * t + self.phase
        s, c, z = np.sin(th), np.cos(th), np.zeros_like(th)
        r, w = self.radius, self.omega

        def vec(a, b):
            return np.stack([a, b, z], axis=-1)

        return (self.center + r * vec(-s, c), r * w * vec(-c, -s), r * w ** 2 * vec(s, -c),
                r * w ** 3 * vec(c, s), r * w ** 4 * vec(-s, c))


def make_trajectory(spec):
    spec = dict(spec)
    kind = spec.pop("kind", "line")
    try:
        cls = {"line": Line, "circle": Circle, "hover": Hover}[kind]
    except KeyError:
        raise ValueError(f"unknown reference kind {kind!r}; choose line, circle or hover") from None
    try:
        return cls(**spec)
    except TypeError as e:
        raise ValueError(f"bad [reference] table for kind {kind!r}: {e}") from None


# ---------------------------------------------------------------------------- scenario
@dataclass
class Scenario:
    name: str
    duration: float
    seed: int = 0
    description: str = ""
    rates: dict = field(default_factory=dict)
    reference: dict = field(default_factory=dict)
    start: dict = field(default_factory=dict)
    obstacles: dict = field(default_factory=lambda: {"kind": "none"})
    plots: dict = field(default_factory=dict)
    controller: dict = field(default_factory=dict)
    faults: dict = field(default_factory=dict)
    plant: dict = field(default_factory=dict)
    source: str = ""

    def __post_init__(self):
        self.duration = float(self.duration)
        self.seed = int(self.seed)
        if self.duration <= 0.0:
            raise ValueError(f"duration must be > 0, got {self.duration}")
        if self.control_hz <= 0 or self.plant_substeps < 1:
            raise ValueError("[rates] needs control_hz > 0 and plant_substeps >= 1")
        self.trajectory = make_trajectory(self.reference)
        if self.faults:
            self.fault_model()  # validate now, with the table's own messages
        self.plant_factory()  # validate the [plant] table
        kind = self.obstacles.get("kind", "none")
        if kind not in ("static", "shooting", "none", "list"):
            raise ValueError(f"unknown obstacles kind {kind!r}; choose static, shooting, list or none")

    # -- rates
    @property
    def control_hz(self):
        return float(self.rates.get("control_hz", 1000.0))

    @property
    def dt(self):
        return 1.0 / self.control_hz

    @property
    def plant_substeps(self):
        return int(self.rates.get("plant_substeps", 1))

    @property
    def n_ticks(self):
        return int(round(self.duration * self.control_hz))

    @property
    def snapshots(self):
        snaps = self.plots.get("snapshots")
        if snaps is None:
            snaps = np.linspace(0.0, self.duration, 5)
        return [min(float(s), self.duration) for s in snaps]

    # -- construction of the run
    def initial_state(self):
        """Flat (18,) initial state (DESIGN §5: hovering at x_d(0), R = Rz(ψ_d))."""
        x0 = self.trajectory.sample(0.0)[0]
        pos = np.array(self.start.get("position", x0), dtype=float)
        vel = np.array(self.start.get("velocity", (0.0, 0.0, 0.0)), dtype=float)
        yaw = float(self.start.get("yaw", self.trajectory.yaw))
        omega = np.array(self.start.get("omega", (0.0, 0.0, 0.0)), dtype=float)
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return np.concatenate([pos, vel, R.reshape(9), omega])

    def make_field(self, seed=None):
        """The scenario's :class:`~quadgen.obstacles.ObstacleField` for ``seed``."""
        seed = self.seed if seed is None else int(seed)
        spec = dict(self.obstacles)
        kind = spec.pop("kind", "none")
        if kind == "none":
            return _obs.ObstacleField(np.zeros((0, 3)), np.zeros(0))
        if kind == "static":
            obs = _obs.static_field(
                seed, n=int(spec.get("count", 40)), box=_box(spec.get("box", _obs.STATIC_BOX)),
                radius=tuple(spec.get("radius", (0.25, 1.0))),
                start=tuple(self.initial_state()[0:3]), margin=float(spec.get("start_margin", 0.3)))
            f = _obs.ObstacleField.from_obstacles(obs)
            f.meta.update(kind="static", seed=seed)
            return f
        if kind == "shooting":
            return _obs.shooting_field(
                seed, n_waves=int(spec.get("n_waves", 6)), per_wave=int(spec.get("per_wave", 2)),
                period=float(spec.get("period", 2.0)), first_wave=float(spec.get("first_wave", 0.0)),
                box=_box(spec.get("box", _obs.DYNAMIC_BOX)),
                walls=tuple(spec.get("walls", ("x-", "x+", "y-", "y+"))),
                radius=tuple(spec.get("radius", (0.25, 0.5))), speed=float(spec.get("speed", 1.5)),
                spawn_margin=float(spec.get("spawn_margin", 0.3)))
        # list
        from .types import Obstacle

        spheres = [Obstacle(center=s["center"], radius=s["radius"], velocity=s.get("velocity"))
                   for s in spec.get("spheres", [])]
        f = _obs.ObstacleField.from_obstacles(spheres)
        f.meta.update(kind="list")
        return f

    def fault_model(self):
        """The :class:`quadgen.faults.Faults` of the ``[faults]`` table (all off when absent)."""
        from .faults import Faults

        return Faults.from_dict(self.faults)

    def plant_factory(self):
        """None for the built-in plant, else a factory ``(m=, J=, g=, dt=, substeps=) -> plant``."""
        spec = dict(self.plant)
        kind = spec.pop("kind", "builtin")
        if kind == "builtin":
            if spec:
                raise ValueError(f"[plant] kind 'builtin' takes no options, got {sorted(spec)}")
            return None
        if kind != "rotorpy":
            raise ValueError(f"unknown [plant] kind {kind!r}; choose builtin or rotorpy")
        unknown = set(spec) - {"drag", "motor_lag"}
        if unknown:
            raise ValueError(f"unknown [plant] keys {sorted(unknown)} for rotorpy; expected drag, motor_lag")
        import functools

        from .rotorpy_plant import RotorPyPlant

        return functools.partial(RotorPyPlant, drag=bool(spec.get("drag", False)),
                                 motor_lag=bool(spec.get("motor_lag", False)))

    def params(self):
        """Controller parameters: ``Params.paper().with_overrides(self.controller)``."""
        from .params import Params

        p = Params.paper()
        return p.with_overrides(copy.deepcopy(self.controller)) if self.controller else p

    def replace(self, **changes):
        """A copy with top-level fields changed (e.g. ``duration``, ``seed``, ``obstacles``)."""
        d = {k: copy.deepcopy(getattr(self, k)) for k in
             ("name", "duration", "seed", "description", "rates", "reference", "start", "obstacles",
              "plots", "controller", "faults", "plant", "source")}
        d.update(changes)
        return Scenario(**d)

    def to_dict(self):
        return {k: copy.deepcopy(getattr(self, k)) for k in
                ("name", "description", "duration", "seed", "rates", "reference", "start",
                 "obstacles", "plots", "controller", "faults", "plant")}


def add_variant_arguments(parser):
    """CLI flags that vary a scenario without a new file: plant and faults (simulate, campaign)."""
    parser.add_argument("--plant", choices=("builtin", "rotorpy"), default=None,
                        help="plant to fly: the built-in eq. (5) RK4 (default) or RotorPy's multirotor")
    parser.add_argument("--drag", action="store_true", help="with --plant rotorpy: aerodynamic drag on")
    parser.add_argument("--motor-lag", action="store_true", help="with --plant rotorpy: rotor lag on (tau_m 5 ms)")
    parser.add_argument("--fault", action="append", default=[], metavar="KEY=VALUE",
                        help="set a [faults] knob, e.g. --fault mass_factor=1.1 --fault latency_s=0.01 "
                             "(repeatable; see quadgen.faults)")


def apply_variant_arguments(sc, args):
    """The scenario with the --plant/--drag/--motor-lag/--fault flags of ``args`` applied."""
    plant = dict(sc.plant)
    if args.plant is not None:
        plant = {"kind": args.plant}
    if args.drag or args.motor_lag:
        if plant.get("kind", "builtin") != "rotorpy":
            raise ValueError("--drag and --motor-lag need --plant rotorpy")
        plant.update({k: True for k, on in (("drag", args.drag), ("motor_lag", args.motor_lag)) if on})
    faults = dict(sc.faults)
    for item in args.fault:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--fault wants KEY=VALUE, got {item!r}")
        try:
            faults[key.strip()] = float(value)
        except ValueError:
            raise ValueError(f"--fault {key}: {value!r} is not a number") from None
    return sc.replace(plant=plant, faults=faults)


def _box(b):
    b = tuple(tuple(float(v) for v in row) for row in b)
    if len(b) != 3 or any(len(r) != 2 for r in b):
        raise ValueError(f"box must be [[xlo, xhi], [ylo, yhi], [zlo, zhi]], got {b}")
    return b


_KEYS = {"name", "description", "duration", "seed", "rates", "reference", "start", "obstacles",
         "plots", "controller", "faults", "plant"}


def from_dict(d, source=""):
    unknown = set(d) - _KEYS
    if unknown:
        raise ValueError(f"unknown scenario keys {sorted(unknown)} in {source or 'scenario'}; "
                         f"expected {sorted(_KEYS)}")
    if "duration" not in d or "reference" not in d:
        raise ValueError(f"scenario {source or ''} needs at least 'duration' and a [reference] table")
    d = dict(d)
    d.setdefault("name", Path(source).stem if source else "custom")
    return Scenario(source=str(source), **d)


def load(name_or_path):
    """A built-in scenario by name ('static', 'dynamic') or a TOML file path."""
    s = str(name_or_path)
    if s in BUILTIN:
        text = resources.files("quadgen").joinpath("scenarios", f"{s}.toml").read_text(encoding="utf-8")
        return from_dict(tomllib.loads(text), source=f"builtin:{s}")
    p = Path(s)
    if not p.is_file():
        raise FileNotFoundError(f"no scenario {s!r}: not one of {BUILTIN} and not a file")
    with open(p, "rb") as fh:
        return from_dict(tomllib.load(fh), source=str(p))
