"""The R row-major convention (DESIGN §2): X = [x, v, R.reshape(9), Omega], and every (3, 3)
matrix that crosses the API means what numpy means by it. A non-symmetric R catches a transpose
anywhere between numpy, the flat C buffers and CasADi's column-major storage.
"""
import numpy as np
import pytest

from quadgen import closed_form as cf
from quadgen import kernels, verify

M_, G_ = 0.52, 9.81
J_DIAG = np.array([2.32e-3, 2.32e-3, 7.6e-3])


def test_pack_state_is_row_major(nonsym_rotation):
    R = nonsym_rotation
    X = kernels.pack_state([1, 2, 3], [4, 5, 6], R, [7, 8, 9])
    np.testing.assert_array_equal(X[6:15], [R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2],
                                            R[2, 0], R[2, 1], R[2, 2]])
    x, v, R2, W = kernels.unpack_state(X)
    np.testing.assert_array_equal(R2, R)


def test_dynamics_rhs_layout(compiled, nonsym_rotation):
    R = nonsym_rotation
    W = np.array([0.3, -0.8, 1.2])
    X = kernels.pack_state([0, 0, 1], [1, 0, 0], R, W)
    F = 7.0
    Xd = compiled.dynamics_rhs(X, F, np.zeros(3), m=M_, J=J_DIAG, g=G_)
    # v' uses the third COLUMN of R (body z axis in the world), not the third row
    np.testing.assert_allclose(Xd[3:6], F / M_ * R[:, 2] - G_ * np.array([0, 0, 1]), rtol=1e-14)
    assert np.abs(F / M_ * R[2, :] - G_ * np.array([0, 0, 1]) - Xd[3:6]).max() > 1.0
    # R' = R hat(Omega), stored row-major
    Rdot = R @ cf.hat(W)
    np.testing.assert_allclose(Xd[6:15], Rdot.reshape(9), rtol=1e-14, atol=1e-15)
    for wrong in (Rdot.T.reshape(9), (cf.hat(W) @ R).reshape(9), (R.T @ cf.hat(W)).reshape(9)):
        assert np.abs(wrong - Xd[6:15]).max() > 0.1


def test_rk4_step_layout(compiled, nonsym_rotation):
    """Torque-free isotropic body: R(dt) = R exp(dt hat(Omega)), row-major in X_next."""
    R = nonsym_rotation
    W = np.array([0.5, -1.0, 2.0])
    X = kernels.pack_state([0, 0, 1], [0, 0, 0], R, W)
    dt = 1e-3
    Xn = compiled.rk4_step(X, 0.0, np.zeros(3), dt, m=M_, J=np.full(3, 3e-3), g=G_)
    Rt = R @ verify._axis_angle(W, np.array(np.linalg.norm(W) * dt))
    np.testing.assert_allclose(Xn[6:15], Rt.reshape(9), atol=1e-14)
    assert np.abs(Xn[6:15] - Rt.T.reshape(9)).max() > 0.5
    np.testing.assert_allclose(Xn[15:18], W, atol=1e-15)


def test_cbf_terms_row_major(compiled, nonsym_rotation):
    R = nonsym_rotation
    x, xo = np.array([0.2, 0.1, 1.0]), np.array([1.0, -0.5, 2.0])
    W = np.array([0.4, 0.2, -0.9])
    z = np.zeros(3)
    kw = dict(m=M_, J=J_DIAG, g=G_, beta=1.5, gamma=2.0, a1=0.2, a2=2.0, a3=0.0)
    t = compiled.cbf_terms(x, z, R, W, xo, z, z, 0.25, 0.0, 0.0, **kw)
    r = x - xo
    assert t.s == pytest.approx(r @ R[:, 2], rel=1e-14)            # s = r . R e3
    assert abs(t.s - r @ R[2, :]) > 0.1
    ref, wrong = (cf.cbf_terms(x, z, A, W, xo, z, z, 0.25, 0.0, 0.0, **kw) for A in (R, R.T))
    np.testing.assert_allclose(t.Gamma2, ref.Gamma2, rtol=1e-12)
    assert np.abs(t.Gamma2 - wrong.Gamma2).max() > 1e-2 * np.abs(ref.Gamma2).max()


def test_attitude_clf_row_major(compiled, nonsym_rotation):
    R = nonsym_rotation
    Rc = verify._axis_angle(np.array([1.0, 0.2, -0.3]), np.array(0.7))
    W, Wc, dWc = np.array([0.1, 0.2, 0.3]), np.array([-0.3, 0.1, 0.0]), np.zeros(3)
    a = compiled.attitude_clf_eq3(R, W, Rc, Wc, dWc, J=J_DIAG, kR=1.0, eps2=0.0)
    e_R = 0.5 * cf.vee(Rc.T @ R - R.T @ Rc)
    np.testing.assert_allclose(a.e_R, e_R, atol=1e-15)
    np.testing.assert_allclose(a.e_Omega, W - R.T @ Rc @ Wc, atol=1e-15)
    assert a.V == pytest.approx(0.5 * np.trace(np.eye(3) - Rc.T @ R) + 0.5 * a.e_Omega @ (J_DIAG * a.e_Omega),
                                rel=1e-13)
    for A, B in ((R.T, Rc), (R, Rc.T)):
        assert np.abs(0.5 * cf.vee(B.T @ A - A.T @ B) - a.e_R).max() > 1e-2


def test_attitude_command_columns(compiled):
    f = np.array([1.0, -2.0, 0.5])
    yaw = 0.7
    c = compiled.attitude_command(f, yaw, m=M_, g=G_)
    thrust = f + M_ * G_ * np.array([0, 0, 1])
    np.testing.assert_allclose(c.R_c[:, 2], thrust / np.linalg.norm(thrust), rtol=1e-14)  # b3c is a column
    assert c.F_c == pytest.approx(np.linalg.norm(thrust), rel=1e-15)
    assert np.abs(c.R_c[2, :] - thrust / np.linalg.norm(thrust)).max() > 0.1
    b1d = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    assert c.R_c[:, 0] @ b1d > 0 and abs(c.R_c[:, 1] @ b1d) < 1e-15


def test_symmetric_J_matrix_equals_diagonal(compiled, nonsym_rotation):
    """J as a (3, 3) matrix and as its (3,) diagonal give identical results (J travels row-major)."""
    R = nonsym_rotation
    X = kernels.pack_state([0, 0, 1], [1, 0, 0], R, [0.3, -0.2, 0.5])
    M = np.array([0.01, -0.02, 0.005])
    a = compiled.dynamics_rhs(X, 3.0, M, m=M_, J=J_DIAG, g=G_)
    b = compiled.dynamics_rhs(X, 3.0, M, m=M_, J=np.diag(J_DIAG), g=G_)
    np.testing.assert_array_equal(a, b)
    # a full symmetric J: Omega' = J^-1 (M - Omega x J Omega)
    J = np.array([[3e-3, 4e-4, -2e-4], [4e-4, 2.5e-3, 1e-4], [-2e-4, 1e-4, 7e-3]])
    W = X[15:18]
    Xd = compiled.dynamics_rhs(X, 3.0, M, m=M_, J=J, g=G_)
    np.testing.assert_allclose(Xd[15:18], np.linalg.solve(J, M - np.cross(W, J @ W)), rtol=1e-13)


def test_casadi_backend_same_convention(compiled, casadi_backend, nonsym_rotation):
    R = nonsym_rotation
    X = kernels.pack_state([0, 0, 1], [1, 0, 0], R, [0.3, -0.2, 0.5])
    for be in (compiled, casadi_backend):
        Xd = be.dynamics_rhs(X, 7.0, np.zeros(3), m=M_, J=J_DIAG, g=G_)
        np.testing.assert_allclose(Xd[3:6], 7.0 / M_ * R[:, 2] - G_ * np.array([0, 0, 1]), rtol=1e-14)
        c = be.attitude_command(np.array([1.0, -2.0, 0.5]), 0.7, m=M_, g=G_)
        assert c.R_c[2, 2] > 0.5 and np.allclose(c.R_c.T @ c.R_c, np.eye(3), atol=1e-15)
