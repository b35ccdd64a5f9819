"""Position-level barriers of the virtual system m v' = f (paper eq. 13, DESIGN §4), derived as
Lie derivatives.

Not in the paper: the paper puts its only barrier (§4) on the orientation level, which can act
on a newly sensed obstacle only through thrust and torque limits. These barriers let the
position QP itself brake or steer f*; ``position.cbf = "none"`` recovers the paper's scheme.

Obstacle barrier (exponential / second-order CBF). Extended state ``Z = [x, v, x_o, v_o, b,
b_dot]`` with the virtual flow ``x' = v, v' = f/m`` and the obstacle flow ``x_o' = v_o,
v_o' = a_o, b' = b_dot, b_dot' = b_ddot``::

    h0   = |x - x_o|^2 - beta_p b
    psi1 = h0_dot + alpha1 h0                      (h0_dot = L_f0 h0; f does not enter)
    psi2 = psi1_dot + alpha2 psi1 = A . f + c      (A = L_gf psi1, c = L_f0 psi1 + alpha2 psi1)

The row ``A . f + c >= 0`` keeps psi1 >= 0 and then h0 >= 0 forward invariant for the virtual
system (roots -alpha1, -alpha2).

Speed barrier (first order): ``h_v = v_max^2 - |v|^2``, row ``A_v . f + c_v >= 0`` with
``A_v = L_gf h_v``, ``c_v = alpha_v h_v``: bounds the speed at which an obstacle can enter the
sensing range (paper Remark 4 asks for a bounded relative entry velocity).
"""
import casadi as ca

NO = 12  # obstacle row: x_o(3), v_o(3), a_o(3), b, b_dot, b_ddot


def _virtual_fields(x, v, obstacle, m):
    xo, vo, ao = obstacle[0:3], obstacle[3:6], obstacle[6:9]
    b, bdot, bddot = obstacle[9], obstacle[10], obstacle[11]
    Z = ca.vertcat(x, v, xo, vo, b, bdot)
    fz = ca.vertcat(v, ca.SX.zeros(3, 1), vo, ao, bdot, bddot)
    gz = ca.vertcat(ca.SX.zeros(3, 3), ca.SX.eye(3) / m, ca.SX.zeros(8, 3))
    return Z, fz, gz


def position_cbf(x, v, obstacle, m, beta, alpha1, alpha2):
    """h0, h0_dot, A (3, coefficient of f in psi2), c (drift part of psi2) for one obstacle."""
    Z, fz, gz = _virtual_fields(x, v, obstacle, m)
    r = x - obstacle[0:3]
    h0 = ca.dot(r, r) - beta * obstacle[9]
    h0_dot = ca.jacobian(h0, Z) @ fz  # relative degree 2: f does not enter
    psi1 = h0_dot + alpha1 * h0
    dpsi = ca.jacobian(psi1, Z)
    A = (dpsi @ gz).T
    c = dpsi @ fz + alpha2 * psi1
    return dict(h=h0, h_dot=h0_dot, A=A, c=c)


def speed_cbf(v, m, v_max, alpha):
    """h_v = v_max^2 - |v|^2, A (3), c of the speed row A . f + c >= 0."""
    Z = v
    h = v_max * v_max - ca.dot(v, v)
    A = (ca.jacobian(h, Z) @ (ca.SX.eye(3) / m)).T  # v' = f/m
    c = alpha * h
    return dict(h=h, A=A, c=c)
