"""Typed, validated parameter sets of the sequential CBF-CLF-QP controller.

A :class:`Params` holds six sections, one per TOML table::

    [vehicle]   m, J, g, F_max, M_max                      paper eq. (5), §6
    [sensing]   range, mode ("center" | "surface")         paper A.3
    [position]  k1, eps1, eta1, Q, solver, max_tilt_deg,   eq. (14), position-level QP,
                cbf, cbf_beta, cbf_alpha1, cbf_alpha2,     position-level barriers (not in
                v_max, v_alpha                             the paper; cbf = "none" = paper)
    [attitude]  clf ("eq15" | "eq3"), K2, kR, eps2, eta2,  eq. (15) / eq. (3), orientation QP
                lambda1, lambda2, omega_c, omega_c_tau
    [barrier]   beta, gamma, gamma_B, a, sigma_rule,       eqs. (6), (10), (11); σ of §6
                kappa, a1, a2, a3
    [solver]    max_obstacles, eps_abs, eps_rel, max_iter, OSQP workspace, exact-penalty slack
                polish, slack_linear, slack_quadratic,
                backoff, R_project_tol

Vectors/matrices are given as lists (J and Q and K2 accept a 3-list diagonal or a 3x3 nested
list; M_max a scalar or a 3-list). Every constructor path (``Params(...)``, ``from_dict``,
``from_toml``, ``with_overrides``) validates and raises :class:`ParamsError` (a ValueError)
whose message names the table, the key and the violated condition.

σ rule (DESIGN §3): σ(s) = −a1 atan(a2 s + a3) must satisfy (8) |σ| ≤ σ0 < (β−1) b for each
obstacle. With ``sigma_rule = "scaled"`` (default) a1 = κ (β−1) b · 2/π per obstacle, so (8)
holds for every radius iff κ < 1. With ``sigma_rule = "fixed"`` a1 is one number; (8) then fails
for small radii, and the controller clamps a1 per obstacle to 0.999 (β−1) b · 2/π and reports it.
:func:`sigma_report` says which of (7), (8), (9) hold for given parameters and radii.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

__all__ = ["ParamsError", "Params", "Vehicle", "Sensing", "PositionGains", "AttitudeGains",
           "Barrier", "Solver", "sigma_rows", "sigma_report", "SigmaReport"]


class ParamsError(ValueError):
    """A parameter value violates a documented condition."""


def _fail(table, key, msg):
    raise ParamsError(f"[{table}] {key}: {msg}")


def _pos(table, key, v, strict=True):
    v = _num(table, key, v)
    if (v <= 0.0) if strict else (v < 0.0):
        _fail(table, key, f"must be {'>' if strict else '>='} 0, got {v}")
    return v


def _num(table, key, v):
    if isinstance(v, bool):
        _fail(table, key, f"must be a number, got {v!r}")
    try:
        f = float(v)
    except (TypeError, ValueError):
        _fail(table, key, f"must be a number, got {v!r}")
    if not math.isfinite(f):
        _fail(table, key, f"must be finite, got {v!r}")
    return f


def _bool(table, key, v):
    if not isinstance(v, bool):
        _fail(table, key, f"must be true or false, got {v!r}")
    return v


def _choice(table, key, v, options):
    if v not in options:
        _fail(table, key, f"must be one of {options}, got {v!r}")
    return v


def _mat3(table, key, v, *, spd=True):
    """A 3x3 matrix from a 3-list diagonal, a scalar, or a 3x3 nested list; checked SPD."""
    try:
        a = np.array(v, dtype=float)
    except (TypeError, ValueError):
        _fail(table, key, f"must be a 3-list diagonal or a 3x3 matrix, got {v!r}")
    if a.ndim == 0:
        a = np.full(3, float(a))
    if a.shape == (3,):
        a = np.diag(a)
    if a.shape != (3, 3):
        _fail(table, key, f"must be a 3-list diagonal or a 3x3 matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        _fail(table, key, "contains a non-finite value")
    if spd:
        if not np.allclose(a, a.T, rtol=1e-12, atol=1e-15):
            _fail(table, key, f"must be symmetric, got {a.tolist()}")
        ev = np.linalg.eigvalsh(a)
        if ev[0] <= 0.0:
            _fail(table, key, f"must be positive definite, smallest eigenvalue {ev[0]:.3g}")
    return a


def _vec3_pos(table, key, v):
    try:
        a = np.array(v, dtype=float)
    except (TypeError, ValueError):
        _fail(table, key, f"must be a number or a 3-list, got {v!r}")
    if a.ndim == 0:
        a = np.full(3, float(a))
    if a.shape != (3,):
        _fail(table, key, f"must be a number or a 3-list, got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a <= 0.0):
        _fail(table, key, f"every entry must be finite and > 0, got {a.tolist()}")
    return a


def _mat_out(a):
    """Matrix to TOML value: a 3-list when diagonal, else nested lists."""
    if np.count_nonzero(a - np.diag(np.diag(a))) == 0:
        return [float(x) for x in np.diag(a)]
    return [[float(x) for x in row] for row in a]


# ---------------------------------------------------------------------------------- sections
class _Section:
    """Equality and hashing through ``to_dict`` (fields hold numpy arrays)."""

    def __eq__(self, other):
        return type(self) is type(other) and self.to_dict() == other.to_dict()

    def __hash__(self):
        return hash(repr(self.to_dict()))


@dataclass(frozen=True, eq=False)
class Vehicle(_Section):
    """Rigid-body parameters and input bounds (paper §6: Asctec Hummingbird)."""

    m: float = 0.52
    J: np.ndarray = field(default_factory=lambda: np.diag([2.32e-3, 2.32e-3, 7.60e-3]))
    g: float = 9.81
    F_max: float = 50.0
    M_max: np.ndarray = field(default_factory=lambda: np.full(3, 0.038))

    def __post_init__(self):
        t = "vehicle"
        object.__setattr__(self, "m", _pos(t, "m", self.m))
        object.__setattr__(self, "J", _mat3(t, "J", self.J))
        object.__setattr__(self, "g", _pos(t, "g", self.g))
        object.__setattr__(self, "F_max", _pos(t, "F_max", self.F_max))
        object.__setattr__(self, "M_max", _vec3_pos(t, "M_max", self.M_max))
        if self.F_max <= self.m * self.g:
            _fail(t, "F_max", f"must exceed the hover thrust m g = {self.m * self.g:.4g} N, got {self.F_max}")

    def to_dict(self):
        M = self.M_max
        return dict(m=self.m, J=_mat_out(self.J), g=self.g, F_max=self.F_max,
                    M_max=float(M[0]) if np.all(M == M[0]) else [float(x) for x in M])


@dataclass(frozen=True, eq=False)
class Sensing(_Section):
    """Range-limited omnidirectional sensor (paper A.3): an obstacle is sensed when the distance
    from the vehicle to its centre (``mode="center"``, the paper) or to its surface
    (``mode="surface"``) is at most ``range``."""

    range: float = 2.0
    mode: str = "center"

    def __post_init__(self):
        object.__setattr__(self, "range", _pos("sensing", "range", self.range))
        _choice("sensing", "mode", self.mode, ("center", "surface"))

    def to_dict(self):
        return dict(range=self.range, mode=self.mode)


@dataclass(frozen=True, eq=False)
class PositionGains(_Section):
    """Position CLF (eq. 14) and the position-level QP.

    ``solver``: "closed_form" (default, exact and ~50x faster) or "osqp". ``max_tilt_deg``:
    the commanded thrust vector f* + m g e3 is kept within this angle of e3 (and its vertical
    component ≥ 5 % of m g) before R_c is formed; 0 disables the limit (the paper has none).

    Position-level barriers (not in the paper; ``symbolic/position_barrier.py``). ``cbf``:
    "ecbf" (default) adds, per sensed obstacle, the exponential CBF row of the virtual system
    m v' = f on h0 = ‖x − x_o‖² − ``cbf_beta`` b (roots −``cbf_alpha1``, −``cbf_alpha2``), and
    the speed row on h_v = ``v_max``² − ‖v‖² (rate ``v_alpha``; ``v_max = 0`` disables it). f* is
    the tracking-QP solution when it satisfies every row, else its Q-projection onto the rows (the
    CLF is then relaxed: tracking yields to safety at the position level too). "none" is the
    paper's scheme: the only barrier is the orientation-level one. Measured (static seeds 0–199):
    see the controller module docstring. ``thrust_projection``: F_c = max(0, T·R e3) (default)
    instead of ‖T‖ (DESIGN §4); see the controller module docstring. ``cbf_margin`` δ ≥ 0 (m/s²):
    the obstacle rows hold for any unmodelled acceleration ‖d‖ ≤ δ (0: exact model, default).
    ``observer_tau`` τ (s, 0 = off) and ``observer_max`` (in g): the disturbance observer of the
    position level (controller module docstring).
    """

    k1: float = 4.0
    eps1: float = 1.0
    eta1: float = 2.5
    Q: np.ndarray = field(default_factory=lambda: np.eye(3))
    solver: str = "closed_form"
    max_tilt_deg: float = 60.0
    cbf: str = "ecbf"
    cbf_beta: float = 1.3
    cbf_alpha1: float = 2.5
    cbf_alpha2: float = 2.5
    v_max: float = 1.6
    v_alpha: float = 2.0
    thrust_projection: bool = True
    cbf_margin: float = 0.0
    observer_tau: float = 0.5
    observer_max: float = 0.3

    def __post_init__(self):
        t = "position"
        object.__setattr__(self, "k1", _pos(t, "k1", self.k1))
        object.__setattr__(self, "eps1", _pos(t, "eps1", self.eps1))
        object.__setattr__(self, "eta1", _pos(t, "eta1", self.eta1))
        object.__setattr__(self, "Q", _mat3(t, "Q", self.Q))
        _choice(t, "solver", self.solver, ("closed_form", "osqp"))
        v = _pos(t, "max_tilt_deg", self.max_tilt_deg, strict=False)
        if v >= 90.0:
            _fail(t, "max_tilt_deg", f"must be < 90 (or 0 to disable), got {v}")
        object.__setattr__(self, "max_tilt_deg", v)
        _choice(t, "cbf", self.cbf, ("ecbf", "none"))
        cb = _pos(t, "cbf_beta", self.cbf_beta)
        if cb <= 1.0:
            _fail(t, "cbf_beta", f"must be > 1 (the position barrier ‖r‖² ≥ cbf_beta b must exclude the ball), got {cb}")
        object.__setattr__(self, "cbf_beta", cb)
        object.__setattr__(self, "cbf_alpha1", _pos(t, "cbf_alpha1", self.cbf_alpha1))
        object.__setattr__(self, "cbf_alpha2", _pos(t, "cbf_alpha2", self.cbf_alpha2))
        object.__setattr__(self, "v_max", _pos(t, "v_max", self.v_max, strict=False))
        object.__setattr__(self, "v_alpha", _pos(t, "v_alpha", self.v_alpha))
        _bool(t, "thrust_projection", self.thrust_projection)
        object.__setattr__(self, "cbf_margin", _pos(t, "cbf_margin", self.cbf_margin, strict=False))
        object.__setattr__(self, "observer_tau", _pos(t, "observer_tau", self.observer_tau, strict=False))
        object.__setattr__(self, "observer_max", _pos(t, "observer_max", self.observer_max))

    def to_dict(self):
        return dict(k1=self.k1, eps1=self.eps1, eta1=self.eta1, Q=_mat_out(self.Q), solver=self.solver,
                    max_tilt_deg=self.max_tilt_deg, cbf=self.cbf, cbf_beta=self.cbf_beta,
                    cbf_alpha1=self.cbf_alpha1, cbf_alpha2=self.cbf_alpha2, v_max=self.v_max,
                    v_alpha=self.v_alpha,
                    thrust_projection=self.thrust_projection, cbf_margin=self.cbf_margin,
                    observer_tau=self.observer_tau, observer_max=self.observer_max)


@dataclass(frozen=True, eq=False)
class AttitudeGains(_Section):
    """Orientation CLF and the orientation-level QP weights.

    ``clf``: "eq15" (paper eq. 15, uses K2 and eps2) or "eq3" (paper eq. 3 form, uses kR and eps2).
    ``lambda1``: weight of (F − F_c)²; ``lambda2``: weight of the CLF relaxation δ².
    ``omega_c``: how Ω_c, Ω̇_c are obtained (see :mod:`quadgen.attitude_reference`):
    "difference" (SO(3)-log finite difference of successive R_c, first-order filtered with time
    constant ``omega_c_tau``), "zero", or "flatness" (analytic, from the reference's jerk/snap).
    """

    clf: str = "eq3"
    K2: np.ndarray = field(default_factory=lambda: np.diag([0.05, 0.05, 0.05]))
    kR: float = 0.5
    eps2: float = 0.02
    eta2: float = 25.0
    lambda1: float = 1.0e-3
    lambda2: float = 1.0e2
    omega_c: str = "difference"
    omega_c_tau: float = 0.02

    def __post_init__(self):
        t = "attitude"
        _choice(t, "clf", self.clf, ("eq15", "eq3"))
        object.__setattr__(self, "K2", _mat3(t, "K2", self.K2))
        object.__setattr__(self, "kR", _pos(t, "kR", self.kR))
        object.__setattr__(self, "eps2", _pos(t, "eps2", self.eps2, strict=False))
        object.__setattr__(self, "eta2", _pos(t, "eta2", self.eta2))
        object.__setattr__(self, "lambda1", _pos(t, "lambda1", self.lambda1))
        object.__setattr__(self, "lambda2", _pos(t, "lambda2", self.lambda2))
        _choice(t, "omega_c", self.omega_c, ("difference", "zero", "flatness"))
        object.__setattr__(self, "omega_c_tau", _pos(t, "omega_c_tau", self.omega_c_tau, strict=False))

    def to_dict(self):
        return dict(clf=self.clf, K2=_mat_out(self.K2), kR=self.kR, eps2=self.eps2, eta2=self.eta2,
                    lambda1=self.lambda1, lambda2=self.lambda2, omega_c=self.omega_c,
                    omega_c_tau=self.omega_c_tau)


@dataclass(frozen=True, eq=False)
class Barrier(_Section):
    """Augmented CBF (eqs. 6, 10, 11) and the σ rule.

    Row of the orientation QP: Γ1 F + Γ2·M + Γ3 + γ_B ĥ^(2a+1) ≥ 0 (a = 1 by default: odd power,
    so the row pushes back when ĥ < 0). σ(s) = −a1 atan(a2 s + a3) with a1 from ``sigma_rule``.
    """

    beta: float = 1.3
    gamma: float = 2.0
    gamma_B: float = 200.0
    a: float = 1.0
    sigma_rule: str = "scaled"
    kappa: float = 0.95
    a1: float = 0.1
    a2: float = 0.5
    a2_scaling: str = "radius"
    a3: float = 0.0

    def __post_init__(self):
        t = "barrier"
        object.__setattr__(self, "beta", _num(t, "beta", self.beta))
        if self.beta <= 1.0:
            _fail(t, "beta", f"must be > 1 (eq. 6: the inflated set β b must exceed b), got {self.beta}")
        object.__setattr__(self, "gamma", _pos(t, "gamma", self.gamma))
        object.__setattr__(self, "gamma_B", _pos(t, "gamma_B", self.gamma_B))
        object.__setattr__(self, "a", _pos(t, "a", self.a))
        _choice(t, "sigma_rule", self.sigma_rule, ("scaled", "fixed"))
        object.__setattr__(self, "kappa", _pos(t, "kappa", self.kappa))
        if self.sigma_rule == "scaled" and self.kappa >= 1.0:
            _fail(t, "kappa", f"must be < 1 so that σ bound (8) |σ| < (β−1) b holds for every radius, got {self.kappa}")
        object.__setattr__(self, "a1", _pos(t, "a1", self.a1))
        object.__setattr__(self, "a2", _pos(t, "a2", self.a2))
        _choice(t, "a2_scaling", self.a2_scaling, ("none", "radius"))
        object.__setattr__(self, "a3", _num(t, "a3", self.a3))

    def to_dict(self):
        return dict(beta=self.beta, gamma=self.gamma, gamma_B=self.gamma_B, a=self.a,
                    sigma_rule=self.sigma_rule, kappa=self.kappa, a1=self.a1, a2=self.a2,
                    a2_scaling=self.a2_scaling, a3=self.a3)


@dataclass(frozen=True, eq=False)
class Solver(_Section):
    """OSQP workspace and exact-penalty slack of the orientation QP.

    ``max_obstacles``: rows reserved for CBF constraints (more sensed obstacles → the most
    critical, smallest ĥ, are kept). A warm-started solve gets ``warm_max_iter`` ADMM
    iterations; if it has not converged it is restarted cold with ``max_iter``. ``slack_linear``/``slack_quadratic``: cost ρ1 ξ + ½ ρ2 ξ² of
    each CBF-row slack ξ ≥ 0 (in the QP's normalised units; ρ1 above every multiplier makes the
    penalty exact). When a solve uses slack anyway, either the duals certify that the hard rows
    are infeasible (Farkas) or the hard problem is re-solved on the same workspace with the
    slacks pinned to zero (vector updates only): so the slack is zero whenever the hard problem
    is feasible, whatever the multipliers. When it is infeasible and ``slack_linear_infeasible``
    exceeds ``slack_linear``, the QP is re-solved at that price (violation minimised before
    tracking); off by default (equal prices): measured, it costs ~700 ADMM iterations per
    infeasible tick and changed no outcome in the scenarios. ``backoff``: CBF rows are imposed with this margin (normalised units) so the
    ADMM residual never shows as a violation. ``inactive_shortcut``: when the exact CBF-free
    optimum (closed form, :func:`quadgen.orientation_qp.clf_box_solution`) already satisfies
    every CBF row with that margin it is the QP's unique optimum and OSQP is not called
    (``info['solver_status'] = 'closed_form'``). ``R_project_tol``: a state R with ‖RᵀR − I‖_max up to
    this is projected to SO(3); beyond it the step returns the fallback command.
    """

    max_obstacles: int = 12
    eps_abs: float = 1.0e-4
    eps_rel: float = 1.0e-4
    max_iter: int = 2000
    warm_max_iter: int = 500
    polish: bool = True
    slack_linear: float = 1.0e2
    slack_linear_infeasible: float = 1.0e2
    slack_quadratic: float = 1.0
    backoff: float = 1.0e-3
    check_termination: int = 5
    inactive_shortcut: bool = True
    R_project_tol: float = 1.0e-2

    def __post_init__(self):
        t = "solver"
        mo = self.max_obstacles
        if isinstance(mo, bool) or not float(mo).is_integer() or int(mo) < 1:
            _fail(t, "max_obstacles", f"must be an integer >= 1, got {mo!r}")
        object.__setattr__(self, "max_obstacles", int(mo))
        object.__setattr__(self, "eps_abs", _pos(t, "eps_abs", self.eps_abs))
        object.__setattr__(self, "eps_rel", _pos(t, "eps_rel", self.eps_rel, strict=False))
        mi = self.max_iter
        if isinstance(mi, bool) or not float(mi).is_integer() or int(mi) < 1:
            _fail(t, "max_iter", f"must be an integer >= 1, got {mi!r}")
        object.__setattr__(self, "max_iter", int(mi))
        wi = self.warm_max_iter
        if isinstance(wi, bool) or not float(wi).is_integer() or int(wi) < 1:
            _fail(t, "warm_max_iter", f"must be an integer >= 1, got {wi!r}")
        object.__setattr__(self, "warm_max_iter", int(wi))
        for key in ("polish", "inactive_shortcut"):
            _bool(t, key, getattr(self, key))
        object.__setattr__(self, "slack_linear", _pos(t, "slack_linear", self.slack_linear))
        object.__setattr__(self, "slack_linear_infeasible",
                           _pos(t, "slack_linear_infeasible", self.slack_linear_infeasible))
        object.__setattr__(self, "slack_quadratic", _pos(t, "slack_quadratic", self.slack_quadratic))
        object.__setattr__(self, "backoff", _pos(t, "backoff", self.backoff, strict=False))
        ct = self.check_termination
        if isinstance(ct, bool) or not float(ct).is_integer() or int(ct) < 1:
            _fail(t, "check_termination", f"must be an integer >= 1, got {ct!r}")
        object.__setattr__(self, "check_termination", int(ct))
        object.__setattr__(self, "R_project_tol", _pos(t, "R_project_tol", self.R_project_tol))

    def to_dict(self):
        return dict(max_obstacles=self.max_obstacles, eps_abs=self.eps_abs, eps_rel=self.eps_rel,
                    max_iter=self.max_iter, warm_max_iter=self.warm_max_iter, polish=self.polish, slack_linear=self.slack_linear,
                    slack_linear_infeasible=self.slack_linear_infeasible,
                    slack_quadratic=self.slack_quadratic, backoff=self.backoff,
                    check_termination=self.check_termination, inactive_shortcut=self.inactive_shortcut,
                    R_project_tol=self.R_project_tol)


_SECTIONS = (("vehicle", Vehicle), ("sensing", Sensing), ("position", PositionGains),
             ("attitude", AttitudeGains), ("barrier", Barrier), ("solver", Solver))


def _section_from_dict(name, cls, d):
    if not isinstance(d, dict):
        raise ParamsError(f"[{name}] must be a table, got {type(d).__name__}")
    valid = [f.name for f in fields(cls)]
    unknown = sorted(set(d) - set(valid))
    if unknown:
        raise ParamsError(f"[{name}] unknown key(s) {unknown}; valid keys: {valid}")
    return cls(**d)


@dataclass(frozen=True, eq=False)
class Params(_Section):
    """All controller parameters; see the module docstring. Immutable: derive with
    :meth:`with_overrides`."""

    vehicle: Vehicle = field(default_factory=Vehicle)
    sensing: Sensing = field(default_factory=Sensing)
    position: PositionGains = field(default_factory=PositionGains)
    attitude: AttitudeGains = field(default_factory=AttitudeGains)
    barrier: Barrier = field(default_factory=Barrier)
    solver: Solver = field(default_factory=Solver)

    def __post_init__(self):
        for name, cls in _SECTIONS:
            if not isinstance(getattr(self, name), cls):
                raise ParamsError(f"[{name}] must be a {cls.__name__}, got {type(getattr(self, name)).__name__}")
        self._check_cross()

    # ------------------------------------------------------------------ cross-section checks
    def _check_cross(self):
        m, J = self.vehicle.m, self.vehicle.J
        p, at = self.position, self.attitude
        if p.eps1 ** 2 >= p.k1 * m:
            raise ParamsError(
                f"[position] eps1: eq. (14) V_x is positive definite only if eps1² < k1 m; "
                f"eps1² = {p.eps1 ** 2:.4g} ≥ k1 m = {p.k1 * m:.4g}")
        jmin = float(np.linalg.eigvalsh(J)[0])
        if at.clf == "eq15":
            k2min = float(np.linalg.eigvalsh(at.K2)[0])
            if at.eps2 ** 2 >= jmin * k2min:
                raise ParamsError(
                    f"[attitude] eps2: eq. (15) V_R is positive definite only if eps2² < λmin(J) λmin(K2); "
                    f"eps2² = {at.eps2 ** 2:.4g} ≥ {jmin * k2min:.4g}")
        else:
            if at.eps2 ** 2 >= jmin * at.kR:
                raise ParamsError(
                    f"[attitude] eps2: the eq. (3) CLF is positive definite near e_R = 0 only if "
                    f"eps2² < kR λmin(J); eps2² = {at.eps2 ** 2:.4g} ≥ {jmin * at.kR:.4g}")
        if p.eta1 >= 2.0 * p.eps1 / m:
            raise ParamsError(
                f"[position] eta1: the min-norm force of the position QP is bounded only if "
                f"eta1 < 2 eps1/m (on the set LgV = 0, V_x' + eta1 V_x = (eta1 − 2 eps1/m) V_x must be "
                f"≤ 0); eta1 = {p.eta1} ≥ 2 eps1/m = {2.0 * p.eps1 / m:.4g}")
        if at.eta2 <= p.eta1:
            raise ParamsError(
                f"[attitude] eta2: the orientation CLF must converge faster than the position CLF "
                f"(paper Remark 5, η2 ≫ η1); eta2 = {at.eta2} ≤ eta1 = {p.eta1}")

    # ------------------------------------------------------------------ constructors / IO
    @classmethod
    def paper(cls):
        """The paper's vehicle (Asctec Hummingbird, §6) with the gains tuned for both experiments
        (the paper gives none; see the defaults of each section)."""
        return cls()

    @classmethod
    def from_dict(cls, d):
        """From a nested dict ``{table: {key: value}}``; missing tables/keys take the defaults of
        :meth:`paper`."""
        if not isinstance(d, dict):
            raise ParamsError(f"parameters must be a dict of tables, got {type(d).__name__}")
        names = [n for n, _ in _SECTIONS]
        unknown = sorted(set(d) - set(names))
        if unknown:
            raise ParamsError(f"unknown table(s) {unknown}; valid tables: {names}")
        return cls(**{n: _section_from_dict(n, c, d.get(n, {})) for n, c in _SECTIONS})

    def to_dict(self):
        """Nested dict of plain Python values (lists for vectors), loadable by :meth:`from_dict`."""
        return {n: getattr(self, n).to_dict() for n, _ in _SECTIONS}

    def with_overrides(self, overrides):
        """A new validated Params with ``overrides`` (nested ``{table: {key: value}}``) applied
        on top of this one."""
        if overrides is None:
            return self
        if not isinstance(overrides, dict):
            raise ParamsError(f"overrides must be a dict of tables, got {type(overrides).__name__}")
        d = self.to_dict()
        for table, values in overrides.items():
            if table not in d:
                raise ParamsError(f"unknown table {table!r}; valid tables: {list(d)}")
            if not isinstance(values, dict):
                raise ParamsError(f"[{table}] override must be a table, got {type(values).__name__}")
            for k, v in values.items():
                if k not in d[table]:
                    raise ParamsError(f"[{table}] unknown key {k!r}; valid keys: {list(d[table])}")
                d[table][k] = copy.deepcopy(v)
        return Params.from_dict(d)

    @classmethod
    def from_toml(cls, path):
        import tomllib

        with open(path, "rb") as fh:
            try:
                d = tomllib.load(fh)
            except tomllib.TOMLDecodeError as e:
                raise ParamsError(f"{path}: not valid TOML: {e}") from None
        return cls.from_dict(d)

    def to_toml(self, path):
        import tomli_w

        with open(path, "wb") as fh:
            tomli_w.dump(self.to_dict(), fh)

    def replace(self, **sections):
        """dataclasses.replace at the section level (re-validated)."""
        return replace(self, **sections)

    # ------------------------------------------------------------------ σ rule
    def sigma_rows(self, b):
        """(N, 3) rows [a1, a2, a3] of σ for obstacles with radius² ``b`` (N,)."""
        return sigma_rows(self.barrier, b)[0]


def sigma_rows(barrier, b):
    """σ rows for radius² ``b``: returns (rows (N, 3), clamped (N,) bool). ``clamped`` marks
    obstacles whose fixed a1 was reduced to keep (8)."""
    b = np.asarray(b, dtype=float)
    n = b.shape[0]
    rows = np.empty((n, 3))
    c = (barrier.beta - 1.0) * (2.0 / math.pi)
    if barrier.sigma_rule == "scaled":
        np.multiply(b, barrier.kappa * c, out=rows[:, 0])
        clamped = np.zeros(n, bool)
    else:
        cap = (0.999 * c) * b
        clamped = barrier.a1 > cap
        np.minimum(cap, barrier.a1, out=rows[:, 0])
    if barrier.a2_scaling == "radius":
        np.divide(barrier.a2, np.sqrt(b), out=rows[:, 1])
    else:
        rows[:, 1] = barrier.a2
    rows[:, 2] = barrier.a3
    return rows, clamped


@dataclass(frozen=True)
class SigmaReport:
    """Per radius: whether (7), (8), (9) hold, with the margins that decide them."""

    radii: np.ndarray
    strictly_decreasing: np.ndarray   # (7)  σ' < 0 everywhere
    bounded: np.ndarray               # (8)  sup|σ| < (β−1) b
    local_quadratic: np.ndarray       # (9)  2s − σ'(s) > 0 on (−√(βb), 0)
    sigma0: np.ndarray                # sup |σ| = a1 π/2
    bound8: np.ndarray                # (β−1) b
    min_margin9: np.ndarray           # min over the interval of 2s − σ'(s)

    def all_hold(self):
        return bool(np.all(self.strictly_decreasing & self.bounded & self.local_quadratic))

    def __str__(self):
        lines = ["radius   (7)  (8) sup|σ|/(β−1)b   (9) min(2s−σ')"]
        for i, r in enumerate(self.radii):
            lines.append(f"{r:6.3f}   {'yes' if self.strictly_decreasing[i] else 'NO ':3}  "
                         f"{'yes' if self.bounded[i] else 'NO ':3} {self.sigma0[i] / self.bound8[i]:8.3f}"
                         f"        {'yes' if self.local_quadratic[i] else 'NO ':3} {self.min_margin9[i]:+.3g}")
        return "\n".join(lines)


def sigma_report(params, radii, n_grid=2001):
    """Which of the σ conditions (7), (8), (9) hold for ``params`` (Params or Barrier) at each
    radius. (9) is checked on the interval s ∈ (−√(β b), 0) — the paper prints −√β b, but the
    proof of Lemma 3 uses ‖r‖ ≥ √(β b), the dimensionally consistent reading — on a grid of
    ``n_grid`` points, endpoints excluded."""
    barrier = params.barrier if isinstance(params, Params) else params
    radii = np.atleast_1d(np.asarray(radii, dtype=float))
    if np.any(radii <= 0.0) or not np.all(np.isfinite(radii)):
        raise ParamsError(f"radii must be finite and > 0, got {radii}")
    b = radii ** 2
    rows = sigma_rows(barrier, b)[0]
    if barrier.sigma_rule == "fixed":
        rows[:, 0] = barrier.a1  # report the rule as configured, before the runtime clamp
    a1, a2, a3 = rows[:, 0], rows[:, 1], rows[:, 2]
    dec = (a1 * a2) > 0.0
    sigma0 = np.abs(a1) * math.pi / 2.0
    bound8 = (barrier.beta - 1.0) * b
    bounded = sigma0 < bound8
    u = np.linspace(0.0, 1.0, n_grid)[1:-1]
    margins = np.empty_like(b)
    for i in range(len(b)):
        s = -math.sqrt(barrier.beta * b[i]) * u
        dsig = -a1[i] * a2[i] / (1.0 + (a2[i] * s + a3[i]) ** 2)
        margins[i] = float(np.min(2.0 * s - dsig))
    return SigmaReport(radii=radii, strictly_decreasing=dec, bounded=bounded, local_quadratic=margins > 0.0,
                       sigma0=sigma0, bound8=bound8, min_margin9=margins)
