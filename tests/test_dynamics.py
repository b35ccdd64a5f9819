"""Plant integrator: stays on SO(3), conserves energy torque-free, matches an adaptive reference."""
import numpy as np
import pytest

from quadgen import kernels
from quadgen.dynamics import (Plant, angular_momentum_world, energy, flat_state, integrate_reference,
                              orthogonality_error, rhs_numpy, simulate_fixed)

M_ = 0.52
J_ = np.diag([2.32e-3, 2.32e-3, 7.60e-3])
G_ = 9.81


def _random_state(rng):
    a = rng.normal(size=3)
    th = np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]]) / th
    R = np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K
    return flat_state(rng.normal(size=3), rng.normal(size=3), R, 3 * rng.normal(size=3))


def test_rhs_kernel_matches_numpy():
    rng = np.random.default_rng(0)
    p = Plant(m=M_, J=J_, g=G_)
    for _ in range(20):
        X = _random_state(rng)
        F, M = rng.uniform(0, 20), rng.normal(size=3) * 0.03
        assert np.allclose(p.rhs(X, F, M), rhs_numpy(X, F, M, m=M_, J=J_, g=G_), rtol=1e-12, atol=1e-12)


def test_rotation_stays_on_so3():
    # a fast tumble for 100 s of plant time (1e5 steps at 1 kHz)
    X = flat_state([0, 0, 0], [0, 0, 0], np.eye(3), [8.0, -5.0, 3.0])
    p = Plant(m=M_, J=J_, g=G_, dt=1e-3)
    worst = 0.0
    for _ in range(100_000):
        p.advance(X, 0.0, (0.0, 0.0, 0.0))
        worst = max(worst, orthogonality_error(X)) if _ % 1000 == 0 else worst
    worst = max(worst, orthogonality_error(X))
    assert worst < 1e-13
    assert np.isclose(np.linalg.det(X[6:15].reshape(3, 3)), 1.0, atol=1e-13)


def test_energy_and_momentum_conserved_torque_free():
    X = flat_state([0, 0, 10], [1.0, -0.5, 2.0], np.eye(3), [4.0, 0.3, -2.0])
    E0, L0 = energy(X, m=M_, J=J_, g=G_), angular_momentum_world(X, J=J_)
    p = Plant(m=M_, J=J_, g=G_, dt=1e-3, substeps=2)
    Es, Ls = [], []
    for _ in range(10_000):  # 10 s
        p.advance(X, 0.0, np.zeros(3))
        Es.append(energy(X, m=M_, J=J_, g=G_))
        Ls.append(angular_momentum_world(X, J=J_))
    assert np.max(np.abs(np.array(Es) - E0)) < 1e-9 * max(1.0, abs(E0))
    assert np.max(np.abs(np.array(Ls) - L0)) < 1e-10
    # ballistic translation is exact for RK4 (polynomial of degree 2)
    assert np.allclose(X[0:3], [10.0, -5.0, 10 + 20 - 0.5 * G_ * 100], atol=1e-9)


def test_substeps_and_positions_buffer():
    X = flat_state([0, 0, 1], [0.3, 0, 0], np.eye(3), [0.2, 0.1, 0])
    p1 = Plant(m=M_, J=J_, g=G_, dt=1e-2, substeps=1)
    p4 = Plant(m=M_, J=J_, g=G_, dt=1e-2, substeps=4)
    pos = np.zeros((4, 3))
    Y1 = p1.advance(X.copy(), 6.0, np.array([1e-3, 0, 0]))
    Y4 = p4.advance(X.copy(), 6.0, np.array([1e-3, 0, 0]), positions=pos)
    assert np.allclose(pos[-1], Y4[0:3])
    assert np.all(np.diff(pos[:, 0]) > 0)
    assert np.abs(Y1 - Y4).max() < 1e-7
    with pytest.raises(ValueError):
        Plant(m=M_, J=J_, dt=0.0)


def _standin_policy(xd_fun, kx=2.0, kv=1.8, kR=0.3, kW=0.06):
    """A Lee-style geometric tracking controller (test stand-in), inputs clipped to the bounds."""
    def policy(t, X):
        xd, vd, ad = xd_fun(t)
        x, v, R, W = X[0:3], X[3:6], X[6:15].reshape(3, 3), X[15:18]
        f = -kx * (x - xd) - kv * (v - vd) + M_ * (ad + [0, 0, G_])
        F = float(np.clip(f @ R[:, 2], 0.0, 50.0))
        b3 = f / np.linalg.norm(f)
        b2 = np.cross(b3, [1.0, 0, 0]); b2 /= np.linalg.norm(b2)
        Rc = np.column_stack([np.cross(b2, b3), b2, b3])
        E = Rc.T @ R - R.T @ Rc
        eR = 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])
        M = -kR * eR - kW * W + np.cross(W, J_ @ W)
        return F, np.clip(M, -0.038, 0.038)
    return policy


def _real_controller_policy():
    """The static scenario's controller, seed-0 field with the 2 m sensor, as a policy (or None)."""
    try:
        from quadgen import scenario as scn
        from quadgen.controller import SequentialController
    except ImportError:
        return None
    sc = scn.load("static")
    rows = sc.make_field(0).rows(0.0)
    ctl = SequentialController(sc.params())

    def policy(t, X):
        seen = np.ascontiguousarray(rows[((rows[:, 0:3] - X[0:3]) ** 2).sum(1) <= 4.0])
        cmd = ctl.step(t, X, sc.trajectory(t), seen)
        return cmd.F, cmd.M
    return policy, sc.initial_state()


def test_fixed_step_matches_adaptive_reference_closed_loop():
    """5 s closed loop, RK4 at 1 kHz vs DOP853 (rtol 1e-10): the paper's controller on the static
    scenario (seed 0, obstacles sensed and CBF rows active) when it is available, else a
    stand-in geometric tracker from a 0.5 m / 0.6 rad offset. Measured: ~1e-12 m."""
    n = 5000
    real = _real_controller_policy()
    if real is not None:
        make = lambda: _real_controller_policy()[0]  # noqa: E731 - one controller per integrator
        X0 = real[1]
    else:
        def xd_fun(t):
            return np.array([0.0, 0.75 * t, 1.5]), np.array([0.0, 0.75, 0.0]), np.zeros(3)
        a = 0.6
        R0 = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
        X0 = flat_state([0.5, -0.3, 1.2], [0, 0, 0], R0, [0.5, -0.5, 0.2])
        make = lambda: _standin_policy(xd_fun)  # noqa: E731
    fixed = simulate_fixed(Plant(m=M_, J=J_, g=G_, dt=1e-3), X0, make(), n)
    ref = integrate_reference(X0, make(), n, m=M_, J=J_, g=G_, dt=1e-3, rtol=1e-10, atol=1e-12)
    err = np.linalg.norm(fixed[:, 0:3] - ref[:, 0:3], axis=1).max()
    assert err < 1e-3, err
    assert err < 1e-6, err  # in practice far below the 1 mm requirement
    assert np.linalg.norm(fixed[-1, 0:3] - [0.0, 3.75, 1.5]) < 0.3  # the loop tracked the line
