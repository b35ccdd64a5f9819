"""Bad inputs behave as documented in quadgen/controller.py, and nothing ever returns a NaN."""
import time

import numpy as np
import pytest

from quadgen import Obstacle, Reference, State
from quadgen.controller import SequentialController
from quadgen.params import Params
from quadgen import kernels


@pytest.fixture
def ctl():
    return SequentialController(Params.paper())


def _hover():
    return State.hover([0.0, 0.0, 1.5])


def _ref():
    return Reference(x=[0.0, 0.0, 1.5], v=[0.0, 0.75, 0.0], a=[0.0, 0.0, 0.0])


def _in_bounds(cmd, p=Params.paper()):
    assert np.isfinite(cmd.F) and np.all(np.isfinite(cmd.M))
    assert 0.0 <= cmd.F <= p.vehicle.F_max and np.all(np.abs(cmd.M) <= p.vehicle.M_max)


def test_nan_state_is_refused_by_state():
    with pytest.raises(ValueError, match="non-finite"):
        State(x=[np.nan, 0, 0], v=np.zeros(3), R=np.eye(3), Omega=np.zeros(3))


@pytest.mark.parametrize("where", [0, 4, 8, 16])
def test_nan_flat_state_gives_hover_fallback(ctl, where):
    X = _hover().flat()
    X[where] = np.nan if where != 8 else np.inf
    cmd = ctl.step(0.0, X, _ref(), [])
    assert cmd.status == "fallback" and cmd.info["fallback_reason"] == "invalid_state"
    assert cmd.F == pytest.approx(0.52 * 9.81) and np.all(cmd.M == 0.0)


def test_mutated_state_gives_fallback(ctl):
    s = _hover()
    s.Omega[1] = np.nan  # arrays inside a frozen State are still writable
    cmd = ctl.step(0.0, s, _ref(), [])
    assert cmd.status == "fallback" and "non-finite" in cmd.info["error"]


def test_slightly_non_orthonormal_R_is_projected(ctl):
    X = _hover().flat()
    X[6:15] += 1e-4 * np.random.default_rng(0).normal(size=9)
    cmd = ctl.step(0.0, X, _ref(), [Obstacle(center=[0, 1.5, 1.5], radius=0.5)])
    assert cmd.status in ("optimal", "relaxed")
    assert 1e-6 < cmd.info["R_projected"] < 1e-2
    _in_bounds(cmd)


def test_grossly_non_orthonormal_R_or_reflection_falls_back(ctl):
    X = _hover().flat()
    X[6:15] = (np.eye(3) * 1.2).ravel()
    cmd = ctl.step(0.0, X, _ref(), [])
    assert cmd.status == "fallback" and "not a rotation" in cmd.info["error"]
    X[6:15] = np.diag([1.0, 1.0, -1.0]).ravel()
    cmd = ctl.step(0.0, X, _ref(), [])
    assert cmd.status == "fallback" and "det" in cmd.info["error"]


def test_negative_radius_is_refused():
    with pytest.raises(ValueError, match="radius"):
        Obstacle(center=[0, 1, 1.5], radius=-0.5)


def test_bad_obstacle_rows_are_refused(ctl):
    rows = np.zeros((2, 12))
    rows[:, 9] = [0.25, -0.25]
    with pytest.raises(ValueError, match="radius"):
        ctl.step(0.0, _hover(), _ref(), rows)
    rows[1, 9] = 0.25
    rows[0, 3] = np.nan
    with pytest.raises(ValueError):
        ctl.step(0.0, _hover(), _ref(), rows)
    with pytest.raises(ValueError, match="shape"):
        ctl.step(0.0, _hover(), _ref(), np.zeros((2, 11)))
    with pytest.raises(ValueError, match="shape"):
        ctl.step(0.0, np.zeros(17), _ref(), [])


def test_too_many_obstacles_keeps_the_most_critical(ctl):
    rng = np.random.default_rng(1)
    n = 30
    rows = np.zeros((n, 12))
    x = np.array([0.0, 0.0, 1.5])
    for j in range(n):
        d = rng.normal(size=3)
        rows[j, 0:3] = x + d / np.linalg.norm(d) * rng.uniform(0.8, 2.0)
        rows[j, 9] = rng.uniform(0.05, 0.3) ** 2
    cmd = ctl.step(0.0, _hover(), _ref(), rows)
    N = Params.paper().solver.max_obstacles
    assert cmd.info["dropped"] == n - N and len(cmd.info["kept"]) == N
    p = Params.paper()
    s = _hover()
    h = kernels.cbf_terms_batch(s.x, s.v, s.R, s.Omega, rows, p.sigma_rows(rows[:, 9]), m=0.52,
                                J=np.diag(p.vehicle.J).copy(), g=9.81, beta=p.barrier.beta, gamma=p.barrier.gamma).h
    np.testing.assert_array_equal(np.sort(cmd.info["kept"]), np.sort(np.argsort(h)[:N]))
    np.testing.assert_allclose(cmd.info["h"], h[cmd.info["kept"]])
    _in_bounds(cmd)


def test_obstacle_already_touching(ctl):
    s = _hover()
    obs = [Obstacle(center=[0.0, 0.3, 1.5], radius=0.5)]  # the vehicle is inside the sphere
    cmd = ctl.step(0.0, s, _ref(), obs)
    _in_bounds(cmd)
    assert cmd.info["touching"].tolist() == [0]
    assert cmd.info["h_negative"].tolist() == [0]
    assert cmd.status in ("optimal", "relaxed")
    # even at the centre the command is defined
    cmd = ctl.step(0.001, s, _ref(), [Obstacle(center=[0.0, 0.0, 1.5], radius=0.5)])
    _in_bounds(cmd)


def test_negative_h_on_first_detection_pushes_back():
    """ĥ < 0 at the first tick an obstacle is seen: the odd power γ_B ĥ³ < 0 demands ĥ̇ > 0, so
    in closed loop ĥ rises back toward the safe set."""
    p = Params.paper()
    ctl = SequentialController(p)
    X = State(x=[0, 0, 1.5], v=[0, 1.5, 0], R=np.eye(3), Omega=np.zeros(3)).flat()
    obs = np.array([[0, 1.6, 1.5, 0, 0, 0, 0, 0, 0, 0.36, 0, 0]])  # r = 0.6, surface 1.0 m ahead
    ref = Reference(x=[0, 0.0, 1.5], v=[0, 0.0, 0], a=[0, 0, 0])  # brake back to the start
    cmd = ctl.step(0.0, X, ref, obs)
    assert cmd.info["h"][0] < 0 and cmd.info["h_negative"].tolist() == [0]
    hs, clear = [cmd.info["h"][0]], []
    J = np.diag(p.vehicle.J).copy()
    for i in range(1, 1500):
        X = kernels.rk4_step(X, cmd.F, cmd.M, 1e-3, m=0.52, J=J, g=9.81)
        clear.append(np.linalg.norm(X[0:3] - obs[0, 0:3]) - 0.6)
        cmd = ctl.step(i * 1e-3, X, ref, obs)
        _in_bounds(cmd)
        hs.append(cmd.info["h"][0])
    assert max(hs[200:]) > 0.0  # back into the safe set
    assert min(clear) > 0.0     # and no collision


def test_reset_forgets_history(ctl):
    s, r = _hover(), _ref()
    a = ctl.step(0.0, s, r, [])
    ctl.step(0.001, s, Reference(x=[1, 0, 1.5], v=[0, 0, 0], a=[0, 0, 0]), [])
    ctl.reset()
    b = ctl.step(0.0, s, r, [])
    assert a.F == b.F and np.array_equal(a.M, b.M)
    assert ctl.ticks == 1


def _adversarial_case(rng, i, n_max):
    """Random and adversarial inputs: huge velocities/rates, tumbling attitudes, nearly
    non-orthonormal R, NaN/inf state entries, obstacles inside/at the vehicle, extreme radii,
    degenerate references (thrust vector ∥ heading), too many obstacles."""
    kind = i % 10
    X = np.zeros(18)
    X[0:3] = rng.normal(0, 3, 3)
    X[3:6] = rng.normal(0, [1, 5, 30][i % 3], 3)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, a, b, c = q
    R = np.array([[1 - 2 * (b * b + c * c), 2 * (a * b - c * w), 2 * (a * c + b * w)],
                  [2 * (a * b + c * w), 1 - 2 * (a * a + c * c), 2 * (b * c - a * w)],
                  [2 * (a * c - b * w), 2 * (b * c + a * w), 1 - 2 * (a * a + b * b)]])
    if kind == 1:
        R = np.eye(3)
    X[6:15] = R.ravel()
    X[15:18] = rng.normal(0, [0.1, 3, 50][i % 3], 3)
    if kind == 2:
        X[6:15] += rng.normal(0, 10 ** rng.uniform(-9, -1), 9)
    xd = X[0:3] + rng.normal(0, [0.1, 2, 100][i % 3], 3)
    ad = rng.normal(0, [0.1, 3, 50][i % 3], 3)
    if kind == 4:
        ad = np.array([0.0, 0.0, -9.81])  # zero thrust vector demanded
    if kind == 5:
        ad = np.array([1e3, 0.0, -9.81])  # thrust vector horizontal, along the heading
    ref = Reference(x=xd, v=rng.normal(0, 2, 3), a=ad, yaw=0.0 if kind == 5 else rng.uniform(-4, 4))
    n = int(rng.integers(0, n_max + 1)) if kind != 6 else int(rng.integers(n_max, 3 * n_max))
    rows = np.zeros((n, 12))
    if n:
        rows[:, 0:3] = X[0:3] + rng.normal(0, 1.5, (n, 3))
        rows[:, 3:6] = rng.normal(0, [0, 1, 10][i % 3], (n, 3))
        rows[:, 6:9] = rng.normal(0, [0, 1, 10][i % 3], (n, 3))
        rows[:, 9] = 10 ** rng.uniform(-4, 1, n)
        if kind == 7:
            rows[0, 0:3] = X[0:3]  # vehicle at a centre
        if kind == 8:
            rows[:, 10] = rng.normal(0, 1, n)
            rows[:, 11] = rng.normal(0, 1, n)
    if kind == 3 and rng.random() < 0.5:
        X[rng.integers(18)] = rng.choice([np.nan, np.inf, -np.inf])
    return X, ref, rows


def _random_case(rng):
    """A plausible state near a reference with 0..12 sensed obstacles (mostly feasible)."""
    x = rng.uniform([-2, 0, 0.5], [2, 10, 4])
    X = np.zeros(18)
    X[0:3] = x
    X[3:6] = rng.normal(0, 0.5, 3)
    th = rng.normal(0, 0.2, 3)
    R = kernels.rk4_step(np.r_[np.zeros(6), np.eye(3).ravel(), th], 0.0, np.zeros(3), 1.0,
                         m=1.0, J=np.ones(3), g=0.0)[6:15]  # exp of a small rotation vector
    X[6:15] = R
    X[15:18] = rng.normal(0, 0.3, 3)
    ref = Reference(x=x + rng.normal(0, 0.3, 3), v=rng.normal(0, 0.5, 3), a=rng.normal(0, 0.3, 3),
                    yaw=rng.uniform(-np.pi, np.pi))
    n = int(rng.integers(0, 13))
    rows = np.zeros((n, 12))
    for j in range(n):
        r = rng.uniform(0.25, 1.0)
        d = rng.normal(size=3)
        rows[j, 0:3] = x + d / np.linalg.norm(d) * rng.uniform(r + 0.3, 2.0)
        rows[j, 9] = r * r
    return X, ref, rows


def test_never_nan_over_1e5_random_and_adversarial_calls():
    """100 000 calls: 3 of 4 random plausible states, 1 of 4 adversarial. Every command finite
    and inside the bounds; all three statuses occur."""
    rng = np.random.default_rng(2024)
    p = Params.paper()
    ctl = SequentialController(p)
    F_max, M_max = p.vehicle.F_max, p.vehicle.M_max
    adversarial = [_adversarial_case(rng, i, p.solver.max_obstacles) for i in range(1000)]
    plausible = [_random_case(rng) for _ in range(3000)]
    n_calls = 100_000
    counts = {"optimal": 0, "relaxed": 0, "fallback": 0}
    t0 = time.perf_counter()
    for i in range(n_calls):
        X, ref, rows = adversarial[(i // 4) % 1000] if i % 4 == 3 else plausible[i % 3000]
        cmd = ctl.step(i * 1e-3, X, ref, rows)
        F, M = cmd.F, cmd.M
        assert F == F and 0.0 <= F <= F_max, (i, F)
        assert np.all(np.abs(M) <= M_max), (i, M)  # NaN fails this too
        counts[cmd.status] += 1
    elapsed = time.perf_counter() - t0
    assert counts["optimal"] > 0 and counts["relaxed"] > 0 and counts["fallback"] > 0, counts
    assert elapsed < 60.0
