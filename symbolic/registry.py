"""Every kernel that quadgen generates, as named CasADi Functions.

Each entry fixes the C calling convention: inputs and outputs are dense column vectors in
the order listed; 3x3 matrices (R, R_c, J, K2) travel as row-major 9-vectors.
"""
import casadi as ca

from . import attitude_command as _cmd
from . import barrier as _bar
from . import clf as _clf
from . import position_barrier as _pbar
from . import quadrotor as _quad
from .so3 import mat_from_rowmajor

PREFIX = "quadgen_"


def _sym(name, n):
    return ca.SX.sym(name, n)


def _function(name, inputs, build, output_names):
    """casadi.Function PREFIX+name from ordered (name, size) inputs and a builder."""
    syms = [_sym(n, k) for n, k in inputs]
    out = build(*syms)
    outs = ca.cse([out[k] for k in output_names])  # shared subexpressions computed once
    return ca.Function(PREFIX + name, syms, outs,
                       [n for n, _ in inputs], list(output_names))


def _cbf(X, obstacle, sig, m, J, g, beta, gamma):
    return _bar.cbf_terms(X, obstacle, sig, m, mat_from_rowmajor(J), g, beta, gamma)


def _position(x, v, xd, vd, ad, m, k1, eps1):
    return _clf.position_clf(x, v, xd, vd, ad, m, k1, eps1)


def _pcbf(x, v, obstacle, m, beta, alpha1, alpha2):
    return _pbar.position_cbf(x, v, obstacle, m, beta, alpha1, alpha2)


def _vcbf(v, m, v_max, alpha):
    return _pbar.speed_cbf(v, m, v_max, alpha)


def _eq15(R, Omega, Rc, Wc, dWc, J, K2, eps2):
    return _clf.attitude_clf_eq15(R, Omega, Rc, Wc, dWc, mat_from_rowmajor(J), mat_from_rowmajor(K2), eps2)


def _eq3(R, Omega, Rc, Wc, dWc, J, kR, eps2):
    return _clf.attitude_clf_eq3(R, Omega, Rc, Wc, dWc, mat_from_rowmajor(J), kR, eps2)


def _command(f_star, yaw, m, g):
    return _cmd.attitude_command(f_star, yaw, m, g)


def _rhs(X, F, M, m, J, g):
    return dict(X_dot=_quad.rhs(X, F, M, m, mat_from_rowmajor(J), g))


def _rk4(X, F, M, dt, m, J, g):
    return dict(X_next=_quad.rk4_step(X, F, M, dt, m, mat_from_rowmajor(J), g))


ATT_IN = [("R", 9), ("Omega", 3), ("R_c", 9), ("Omega_c", 3), ("Omega_c_dot", 3), ("J", 9)]
ATT_OUT = ("V", "LfV", "LgV", "e_R", "e_Omega")


def kernels():
    """The ordered list of generated kernels (name without prefix -> casadi.Function)."""
    return [
        ("cbf_terms", _function(
            "cbf_terms",
            [("X", 18), ("obstacle", _bar.NO), ("sigma", 3), ("m", 1), ("J", 9), ("g", 1),
             ("beta", 1), ("gamma", 1)],
            _cbf, ("s", "g_hat", "g_hat_dot", "h", "Gamma1", "Gamma2", "Gamma3"))),
        ("position_clf", _function(
            "position_clf",
            [("x", 3), ("v", 3), ("xd", 3), ("vd", 3), ("ad", 3), ("m", 1), ("k1", 1), ("eps1", 1)],
            _position, ("V", "LfV", "LgV"))),
        ("position_cbf", _function(
            "position_cbf",
            [("x", 3), ("v", 3), ("obstacle", _pbar.NO), ("m", 1), ("beta", 1), ("alpha1", 1),
             ("alpha2", 1)],
            _pcbf, ("h", "h_dot", "A", "c"))),
        ("speed_cbf", _function(
            "speed_cbf", [("v", 3), ("m", 1), ("v_max", 1), ("alpha", 1)], _vcbf, ("h", "A", "c"))),
        ("attitude_clf_eq15", _function(
            "attitude_clf_eq15", ATT_IN + [("K2", 9), ("eps2", 1)], _eq15, ATT_OUT)),
        ("attitude_clf_eq3", _function(
            "attitude_clf_eq3", ATT_IN + [("kR", 1), ("eps2", 1)], _eq3, ATT_OUT)),
        ("attitude_command", _function(
            "attitude_command", [("f_star", 3), ("yaw", 1), ("m", 1), ("g", 1)], _command,
            ("F_c", "R_c"))),
        ("dynamics_rhs", _function(
            "dynamics_rhs", [("X", 18), ("F", 1), ("M", 3), ("m", 1), ("J", 9), ("g", 1)], _rhs,
            ("X_dot",))),
        ("rk4_step", _function(
            "rk4_step", [("X", 18), ("F", 1), ("M", 3), ("dt", 1), ("m", 1), ("J", 9), ("g", 1)],
            _rk4, ("X_next",))),
    ]
