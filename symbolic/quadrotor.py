"""The quadrotor on TSE(3) and the vector fields of paper eq. (5).

State buffer ``X = [x(3), v(3), R(9, row-major), Omega(3)]`` (18 entries), R maps body to
world, Omega is the body angular velocity, z is up and gravity acts along -e3.

    x' = v,   m v' = F R e3 - m g e3,   R' = R hat(Omega),   J Omega' + Omega x J Omega = M   (5)

The dynamics are control affine, ``X' = f0(X) + gF(X) F + gM(X) M``; the three fields are
returned separately so barrier and Lyapunov derivatives can be taken as Lie derivatives.
"""
import casadi as ca

from .so3 import E3, hat, inv3, mat_from_rowmajor, rowmajor_from_mat

NX = 18


class QuadState:
    """Symbolic views of a flat state X: x, v, R (3x3), Omega."""

    def __init__(self, X):
        self.X = X
        self.x = X[0:3]
        self.v = X[3:6]
        self.R = mat_from_rowmajor(X[6:15])
        self.Omega = X[15:18]


def pack_state(x, v, R, Omega):
    """Flat 18-vector from its parts (R stored row-major)."""
    return ca.vertcat(x, v, rowmajor_from_mat(R), Omega)


def vector_fields(X, m, J, g):
    """Drift f0, thrust field gF (18x1) and moment field gM (18x3) of eq. (5)."""
    s = QuadState(X)
    Jinv = inv3(J)
    zero3 = ca.SX.zeros(3, 1)
    Rdot = s.R @ hat(s.Omega)
    f0 = ca.vertcat(
        s.v,
        -g * E3,
        rowmajor_from_mat(Rdot),
        -Jinv @ ca.cross(s.Omega, J @ s.Omega),
    )
    gF = ca.vertcat(zero3, s.R @ E3 / m, ca.SX.zeros(9, 1), zero3)
    gM = ca.vertcat(ca.SX.zeros(15, 3), Jinv)
    return f0, gF, gM


def rhs(X, F, M, m, J, g):
    """X' of eq. (5) for thrust F and body moment M."""
    f0, gF, gM = vector_fields(X, m, J, g)
    return f0 + gF * F + gM @ M


def orthonormalize(R, iterations=2):
    """Newton-Schulz steps R <- R (3I - R^T R)/2 toward the polar factor (stays on SO(3))."""
    for _ in range(iterations):
        R = 0.5 * R @ (3 * ca.DM.eye(3) - R.T @ R)
    return R


def rk4_step(X, F, M, dt, m, J, g):
    """One classical RK4 step of eq. (5) with zero-order-hold inputs, then R re-orthonormalised."""
    k1 = rhs(X, F, M, m, J, g)
    k2 = rhs(X + 0.5 * dt * k1, F, M, m, J, g)
    k3 = rhs(X + 0.5 * dt * k2, F, M, m, J, g)
    k4 = rhs(X + dt * k3, F, M, m, J, g)
    Xn = X + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    Rn = orthonormalize(mat_from_rowmajor(Xn[6:15]))
    return ca.vertcat(Xn[0:6], rowmajor_from_mat(Rn), Xn[15:18])
