"""The augmented control barrier function of paper §4, derived as Lie derivatives.

Extended state ``Z = [X(18), x_o(3), v_o(3), b, b_dot]`` joins the quadrotor (eq. 5) and one
spherical obstacle of centre x_o and radius sqrt(b), which moves as
``x_o' = v_o, v_o' = a_o, b' = b_dot, b_dot' = b_ddot`` (a_o, b_ddot given).

    s = r . R e3,  r = x - x_o                                   (Remark 3)
    sigma(s) = -a1 atan(a2 s + a3)                               (§6)
    g_hat = |r|^2 - beta b - sigma(s)                            (6)
    h_hat = gamma g_hat + g_hat_dot                              (10), alpha(g) = g
    h_hat_dot = Gamma1 F + Gamma2 . M + Gamma3                   (12)

g_hat_dot and Gamma1..3 are L_{f0} g_hat, L_{gF} h_hat, L_{gM} h_hat and L_{f0} h_hat along the
extended flow; eq. (12) is never typed in here (the tests check it against the closed form).
"""
import casadi as ca

from .quadrotor import NX, QuadState, vector_fields
from .so3 import E3

NO = 12  # obstacle row: x_o(3), v_o(3), a_o(3), b, b_dot, b_ddot


def sigma(s, a1, a2, a3):
    """sigma(s) = -a1 atan(a2 s + a3) (paper §6)."""
    return -a1 * ca.atan(a2 * s + a3)


def extended_fields(X, obstacle, m, J, g):
    """Drift and input fields of the quadrotor-plus-obstacle system on Z (26 entries)."""
    xo, vo, ao = obstacle[0:3], obstacle[3:6], obstacle[6:9]
    b, bdot, bddot = obstacle[9], obstacle[10], obstacle[11]
    Z = ca.vertcat(X, xo, vo, b, bdot)
    f0, gF, gM = vector_fields(X, m, J, g)
    fz = ca.vertcat(f0, vo, ao, bdot, bddot)
    gFz = ca.vertcat(gF, ca.SX.zeros(8, 1))
    gMz = ca.vertcat(gM, ca.SX.zeros(8, 3))
    return Z, fz, gFz, gMz


def cbf_terms(X, obstacle, sig, m, J, g, beta, gamma):
    """s, g_hat, g_hat_dot, h_hat and Gamma1 (F), Gamma2 (M, 3), Gamma3 for one obstacle."""
    st = QuadState(X)
    xo, b = obstacle[0:3], obstacle[9]
    Z, fz, gFz, gMz = extended_fields(X, obstacle, m, J, g)
    r = st.x - xo
    s = ca.dot(r, st.R @ E3)
    g_hat = ca.dot(r, r) - beta * b - sigma(s, sig[0], sig[1], sig[2])
    dg = ca.jacobian(g_hat, Z)
    g_hat_dot = dg @ fz  # inputs do not enter: g_hat has relative degree 2
    h = gamma * g_hat + g_hat_dot
    dh = ca.jacobian(h, Z)
    Gamma1 = dh @ gFz
    Gamma2 = (dh @ gMz).T
    Gamma3 = dh @ fz
    assert NX + 8 == Z.shape[0]
    return dict(s=s, g_hat=g_hat, g_hat_dot=g_hat_dot, h=h, Gamma1=Gamma1, Gamma2=Gamma2, Gamma3=Gamma3)
