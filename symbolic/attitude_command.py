"""Commanded thrust and attitude from the virtual force (paper §5, DESIGN §4).

    F_c = |f* + m g e3|,  b3c = (f* + m g e3) / F_c
    b1d = [cos psi_d, sin psi_d, 0],  b1c = -hat(b3c)^2 b1d / |hat(b3c)^2 b1d|
    R_c = [b1c, b3c x b1c, b3c]
"""
import casadi as ca

from .so3 import E3, hat, rowmajor_from_mat


def attitude_command(f_star, yaw, m, g):
    """F_c and R_c (row-major 9-vector) for virtual force f* and yaw psi_d."""
    thrust = f_star + m * g * E3
    Fc = ca.norm_2(thrust)
    b3c = thrust / Fc
    b1d = ca.vertcat(ca.cos(yaw), ca.sin(yaw), 0)
    H = hat(b3c)
    w = -(H @ H) @ b1d
    b1c = w / ca.norm_2(w)
    Rc = ca.horzcat(b1c, ca.cross(b3c, b1c), b3c)
    return dict(F_c=Fc, R_c=rowmajor_from_mat(Rc))
