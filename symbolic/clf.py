"""Control Lyapunov functions: position (eq. 14) and the two geometric attitude CLFs.

Position, on the virtual system m v' = f (eq. 13) with x_d' = v_d, v_d' = a_d:
    V_x = 1/2 m e_v.e_v + 1/2 k1 e_x.e_x + eps1 e_x.e_v                       (14)
    V_x' = LfV + LgV . f

Attitude, with e_R = 1/2 (R_c^T R - R^T R_c)^vee, e_Omega = Omega - R^T R_c Omega_c, along
R' = R hat(Omega), J Omega' + Omega x J Omega = M, R_c' = R_c hat(Omega_c), Omega_c' = Omega_c_dot:
    eq15:  V_R = 1/2 e_R^T J e_R + 1/2 e_Omega^T K2 e_Omega + eps2 e_R.e_Omega     (15)
    eq3:   V_R = k_R Psi + 1/2 e_Omega^T J e_Omega + eps2 e_R.e_Omega,
           Psi = 1/2 tr(I - R_c^T R)                                          (3)
    V_R' = LfV + LgV . M
All derivatives are Lie derivatives (jacobian times vector field), not typed in.
"""
import casadi as ca

from .so3 import hat, inv3, mat_from_rowmajor, rowmajor_from_mat, vee


def position_clf(x, v, xd, vd, ad, m, k1, eps1):
    """V_x, LfV, LgV (3) of eq. (14) for the virtual double integrator m v' = f."""
    ex, ev = x - xd, v - vd
    V = 0.5 * m * ca.dot(ev, ev) + 0.5 * k1 * ca.dot(ex, ex) + eps1 * ca.dot(ex, ev)
    Z = ca.vertcat(x, v, xd, vd)
    drift = ca.vertcat(v, ca.SX.zeros(3, 1), vd, ad)
    gf = ca.vertcat(ca.SX.zeros(3, 3), ca.SX.eye(3) / m, ca.SX.zeros(6, 3))
    dV = ca.jacobian(V, Z)
    return dict(V=V, LfV=dV @ drift, LgV=(dV @ gf).T)


def attitude_errors(R, Omega, Rc, Omega_c):
    """e_R = 1/2 (R_c^T R - R^T R_c)^vee and e_Omega = Omega - R^T R_c Omega_c."""
    eR = 0.5 * vee(Rc.T @ R - R.T @ Rc)
    eW = Omega - R.T @ Rc @ Omega_c
    return eR, eW


def _attitude_lie(V, Rf, Omega, Rcf, Omega_c, Omega_c_dot, J):
    """LfV and LgV (w.r.t. M) of an attitude function V(R, Omega, R_c, Omega_c)."""
    R, Rc = mat_from_rowmajor(Rf), mat_from_rowmajor(Rcf)
    Jinv = inv3(J)
    Z = ca.vertcat(Rf, Omega, Rcf, Omega_c)
    drift = ca.vertcat(
        rowmajor_from_mat(R @ hat(Omega)),
        -Jinv @ ca.cross(Omega, J @ Omega),
        rowmajor_from_mat(Rc @ hat(Omega_c)),
        Omega_c_dot,
    )
    gM = ca.vertcat(ca.SX.zeros(9, 3), Jinv, ca.SX.zeros(12, 3))
    dV = ca.jacobian(V, Z)
    return dV @ drift, (dV @ gM).T


def attitude_clf_eq15(Rf, Omega, Rcf, Omega_c, Omega_c_dot, J, K2, eps2):
    """V_R of eq. (15) with its Lie derivatives, e_R and e_Omega."""
    eR, eW = attitude_errors(mat_from_rowmajor(Rf), Omega, mat_from_rowmajor(Rcf), Omega_c)
    V = 0.5 * ca.dot(eR, J @ eR) + 0.5 * ca.dot(eW, K2 @ eW) + eps2 * ca.dot(eR, eW)
    LfV, LgV = _attitude_lie(V, Rf, Omega, Rcf, Omega_c, Omega_c_dot, J)
    return dict(V=V, LfV=LfV, LgV=LgV, e_R=eR, e_Omega=eW)


def attitude_clf_eq3(Rf, Omega, Rcf, Omega_c, Omega_c_dot, J, kR, eps2):
    """V = k_R Psi + 1/2 e_Omega^T J e_Omega + eps2 e_R.e_Omega (eq. 3 form) with derivatives."""
    R, Rc = mat_from_rowmajor(Rf), mat_from_rowmajor(Rcf)
    eR, eW = attitude_errors(R, Omega, Rc, Omega_c)
    Psi = 0.5 * (3 - ca.trace(Rc.T @ R))
    V = kR * Psi + 0.5 * ca.dot(eW, J @ eW) + eps2 * ca.dot(eR, eW)
    LfV, LgV = _attitude_lie(V, Rf, Omega, Rcf, Omega_c, Omega_c_dot, J)
    return dict(V=V, LfV=LfV, LgV=LgV, e_R=eR, e_Omega=eW)
