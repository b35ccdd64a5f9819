"""Hand-written numpy closed forms of the kernels: the independent oracle of the tests.

Nothing here imports ``symbolic/`` or CasADi. The CBF terms are derived by hand from
``h_hat = gamma g_hat + g_hat_dot`` (DESIGN §3, paper eqs. 6, 10, 12 with the typos fixed); the
generated kernels obtain the same quantities as Lie derivatives, so agreement is a real check.

Derivation (r = x - x_o, w = v - v_o, q = R e3, p = q' = R (Omega x e3), u = a2 s + a3)::

    s      = r.q,                 s'  = w.q + r.p
    sigma  = -a1 atan(u),         sigma' = -a1 a2 / (1 + u^2),  sigma'' = 2 a1 a2^2 u / (1 + u^2)^2
    g_hat  = r.r - beta b - sigma(s)
    g_hat' = 2 w.r - beta b' - sigma' s'
    h_hat  = gamma g_hat + g_hat'
    h_hat' = gamma g_hat' + 2 w'.r + 2 w.w - beta b'' - sigma'' s'^2 - sigma' s''
    s''    = w'.q + 2 w.p + r.q''
    w'     = (F/m) q - g e3 - a_o
    q''    = R hat(Omega)^2 e3 - R hat(e3) Omega',   Omega' = J^-1 (M - Omega x J Omega)

Collecting the F and M terms (q.q = 1, r.(R hat(e3) J^-1 M) = ((R^T r) x e3) . J^-1 M)::

    Gamma1 = (2 s - sigma') / m
    Gamma2 = sigma' J^-T ((R^T r) x e3)                       (= sigma' ((R^T r)^T hat(e3) J^-1)^T)
    Gamma3 = gamma g_hat' + 2 a0.r + 2 w.w - beta b'' - sigma'' s'^2
             - sigma' (a0.q + 2 w.p + r.(R (Omega x (Omega x e3)) - R (e3 x Omega0')))
    with a0 = -g e3 - a_o and Omega0' = -J^-1 (Omega x J Omega) (the drift parts).

Every function broadcasts over leading axes (N obstacles, or N states, or both): vectors are
``(..., 3)``, matrices ``(..., 3, 3)``, scalars ``(...)``. ``J`` (and ``K2``) may also be a (3,)
diagonal.
"""
import types

import numpy as np

E1 = np.array([1.0, 0.0, 0.0])
E3 = np.array([0.0, 0.0, 1.0])


# ---- small batched linear algebra -------------------------------------------------------------

def mv(A, x):
    """Batched matrix-vector product A @ x over leading axes."""
    return np.einsum("...ij,...j->...i", A, x)


def mtv(A, x):
    """Batched A^T @ x."""
    return np.einsum("...ji,...j->...i", A, x)


def dot(a, b):
    return np.sum(a * b, axis=-1)


def norm(a):
    return np.sqrt(dot(a, a))


def hat(w):
    """Hat map (..., 3) -> (..., 3, 3): hat(w) @ y = w x y."""
    w = np.asarray(w, dtype=float)
    z = np.zeros(w.shape[:-1])
    return np.stack([
        np.stack([z, -w[..., 2], w[..., 1]], -1),
        np.stack([w[..., 2], z, -w[..., 0]], -1),
        np.stack([-w[..., 1], w[..., 0], z], -1),
    ], -2)


def vee(S):
    """Vee map (..., 3, 3) -> (..., 3), the inverse of hat on skew matrices."""
    return np.stack([S[..., 2, 1], S[..., 0, 2], S[..., 1, 0]], -1)


def matrix3(A):
    """A (..., 3, 3) matrix, or the diagonal matrix of a (3,) vector."""
    A = np.asarray(A, dtype=float)
    if A.shape == (3,):
        return np.diag(A)
    if A.shape[-2:] != (3, 3):
        raise ValueError(f"expected a (..., 3, 3) matrix or a (3,) diagonal, got shape {A.shape}")
    return A


def sym(A):
    return 0.5 * (A + np.swapaxes(A, -1, -2))


def sigma_derivatives(s, a1, a2, a3):
    """sigma(s) = -a1 atan(a2 s + a3) and its first two derivatives in s."""
    u = a2 * s + a3
    d = 1.0 + u * u
    return -a1 * np.arctan(u), -a1 * a2 / d, 2.0 * a1 * a2 * a2 * u / (d * d)


# ---- the augmented CBF (DESIGN §3) ------------------------------------------------------------

def cbf(x, v, R, Omega, xo, vo, ao, b, bdot, bddot, m, J, g, beta, gamma, a1, a2, a3):
    """Closed-form s, g_hat, g_hat_dot, h, Gamma1, Gamma2 (..., 3), Gamma3 (plus s_dot).

    Returns a SimpleNamespace (``s_dot`` is extra: the time derivative of s along eq. 5).
    """
    x, v, R, Omega = (np.asarray(a, dtype=float) for a in (x, v, R, Omega))
    xo, vo, ao = (np.asarray(a, dtype=float) for a in (xo, vo, ao))
    b, bdot, bddot, m, g, beta, gamma, a1, a2, a3 = (
        np.asarray(a, dtype=float) for a in (b, bdot, bddot, m, g, beta, gamma, a1, a2, a3))
    J = matrix3(J)
    Jinv = np.linalg.inv(J)

    r = x - xo
    w = v - vo
    q = R[..., :, 2]                                   # R e3
    We3 = np.cross(Omega, E3)                          # Omega x e3 = hat(Omega) e3
    p = mv(R, We3)                                     # q' = R hat(Omega) e3
    s = dot(r, q)
    s_dot = dot(w, q) + dot(r, p)
    sig, dsig, ddsig = sigma_derivatives(s, a1, a2, a3)

    g_hat = dot(r, r) - beta * b - sig
    g_hat_dot = 2.0 * dot(w, r) - beta * bdot - dsig * s_dot
    h = gamma * g_hat + g_hat_dot

    JW = mv(J, Omega)
    Wdot0 = -mv(Jinv, np.cross(Omega, JW))             # drift part of Omega'
    a0 = -g[..., None] * E3 - ao                       # drift part of w' (no thrust)
    qdd0 = mv(R, np.cross(Omega, We3)) - mv(R, np.cross(E3, Wdot0))
    sdd0 = dot(a0, q) + 2.0 * dot(w, p) + dot(r, qdd0)

    Gamma1 = (2.0 * s - dsig) / m
    Rtr = mtv(R, r)
    Gamma2 = dsig[..., None] * mtv(Jinv, np.cross(Rtr, E3))
    Gamma3 = (gamma * g_hat_dot + 2.0 * dot(a0, r) + 2.0 * dot(w, w) - beta * bddot
              - ddsig * s_dot ** 2 - dsig * sdd0)

    return types.SimpleNamespace(s=s, g_hat=g_hat, g_hat_dot=g_hat_dot, h=h, Gamma1=Gamma1,
                                 Gamma2=Gamma2, Gamma3=Gamma3, s_dot=s_dot)


def cbf_terms(x, v, R, Omega, xo, vo, ao, b, bdot, bddot, *, m, J, g, beta, gamma, a1, a2, a3):
    """Closed form with the signature of ``kernels.cbf_terms``."""
    return cbf(x, v, R, Omega, xo, vo, ao, b, bdot, bddot, m, J, g, beta, gamma, a1, a2, a3)


def cbf_terms_batch(x, v, R, Omega, obstacles, sigma, *, m, J, g, beta, gamma):
    """Closed form with the signature of ``kernels.cbf_terms_batch`` (vectorised over rows).

    ``obstacles`` (..., N, 12) rows [xo, vo, ao, b, bdot, bddot], ``sigma`` (..., N, 3); the state
    arrays broadcast against the rows (a single state, or one per leading index).
    """
    obstacles = np.asarray(obstacles, dtype=float)
    sigma = np.asarray(sigma, dtype=float)
    x, v, Omega = (np.asarray(a, dtype=float)[..., None, :] for a in (x, v, Omega))
    R = np.asarray(R, dtype=float)[..., None, :, :]
    J = matrix3(J)
    J = J[..., None, :, :]
    m, g, beta, gamma = (np.asarray(a, dtype=float)[..., None] for a in (m, g, beta, gamma))
    return cbf(x, v, R, Omega, obstacles[..., 0:3], obstacles[..., 3:6], obstacles[..., 6:9],
               obstacles[..., 9], obstacles[..., 10], obstacles[..., 11], m, J, g, beta, gamma,
               sigma[..., 0], sigma[..., 1], sigma[..., 2])


# ---- the position CLF (DESIGN §4, eq. 14) -----------------------------------------------------

def position_clf(x, v, xd, vd, ad, *, m, k1, eps1):
    """V = 1/2 m e_v.e_v + 1/2 k1 e_x.e_x + eps1 e_x.e_v on m v' = f, x_d' = v_d, v_d' = a_d.

    V' = m e_v.(f/m - a_d) + k1 e_x.e_v + eps1 (e_v.e_v + e_x.(f/m - a_d)) = LfV + LgV.f with
    LgV = e_v + (eps1/m) e_x and LfV = -m a_d.LgV + k1 e_x.e_v + eps1 |e_v|^2.
    """
    x, v, xd, vd, ad = (np.asarray(a, dtype=float) for a in (x, v, xd, vd, ad))
    m, k1, eps1 = (np.asarray(a, dtype=float) for a in (m, k1, eps1))
    ex, ev = x - xd, v - vd
    V = 0.5 * m * dot(ev, ev) + 0.5 * k1 * dot(ex, ex) + eps1 * dot(ex, ev)
    LgV = ev + (eps1 / m)[..., None] * ex
    LfV = -m * dot(ad, LgV) + k1 * dot(ex, ev) + eps1 * dot(ev, ev)
    return types.SimpleNamespace(V=V, LfV=LfV, LgV=LgV)


# ---- position-level barriers of the virtual system m v' = f (symbolic/position_barrier.py) -----

def position_cbf_batch(x, v, obstacles, *, m, beta, alpha1, alpha2):
    """h0 = r.r - beta b, psi1 = h0' + alpha1 h0, psi2 = psi1' + alpha2 psi1 = A.f + c, with
    r = x - x_o, w = v - v_o, w' = f/m - a_o::

        h0' = 2 r.w - beta b'
        A   = 2 r / m
        c   = 2 w.w - 2 r.a_o - beta b'' + alpha1 h0' + alpha2 (h0' + alpha1 h0)
    """
    obstacles = np.asarray(obstacles, dtype=float)
    x = np.asarray(x, dtype=float)[..., None, :]
    v = np.asarray(v, dtype=float)[..., None, :]
    m, beta, a1, a2 = (np.asarray(a, dtype=float)[..., None] for a in (m, beta, alpha1, alpha2))
    r = x - obstacles[..., 0:3]
    w = v - obstacles[..., 3:6]
    b, bdot, bddot = obstacles[..., 9], obstacles[..., 10], obstacles[..., 11]
    h = dot(r, r) - beta * b
    hd = 2.0 * dot(r, w) - beta * bdot
    A = (2.0 / m)[..., None] * r
    c = 2.0 * dot(w, w) - 2.0 * dot(r, obstacles[..., 6:9]) - beta * bddot + a1 * hd + a2 * (hd + a1 * h)
    return types.SimpleNamespace(h=h, h_dot=hd, A=A, c=c)


def speed_cbf(v, *, m, v_max, alpha):
    """h_v = v_max^2 - v.v, h_v' = -2 v.f/m = A.f, c = alpha h_v."""
    v = np.asarray(v, dtype=float)
    m, v_max, alpha = (np.asarray(a, dtype=float) for a in (m, v_max, alpha))
    h = v_max * v_max - dot(v, v)
    return types.SimpleNamespace(h=h, A=(-2.0 / m)[..., None] * v, c=alpha * h)


# ---- the geometric attitude CLFs (eq. 15 and eq. 3 forms) ---------------------------------------

def attitude_errors(R, Omega, R_c, Omega_c):
    """e_R = 1/2 (R_c^T R - R^T R_c)^vee, e_Omega = Omega - R^T R_c Omega_c."""
    E = np.swapaxes(R_c, -1, -2) @ R
    e_R = 0.5 * vee(E - np.swapaxes(E, -1, -2))
    e_W = Omega - mtv(E, Omega_c)
    return e_R, e_W


def _attitude_common(R, Omega, R_c, Omega_c, Omega_c_dot, J):
    R, Omega, R_c, Omega_c, Omega_c_dot = (
        np.asarray(a, dtype=float) for a in (R, Omega, R_c, Omega_c, Omega_c_dot))
    J = matrix3(J)
    Jinv = np.linalg.inv(J)
    e_R, e_W = attitude_errors(R, Omega, R_c, Omega_c)
    RtRc = np.swapaxes(R, -1, -2) @ R_c
    # e_R' = C e_Omega, C = 1/2 (tr(R^T R_c) I - R^T R_c)   (Lee et al.)
    C = 0.5 * (np.trace(RtRc, axis1=-2, axis2=-1)[..., None, None] * np.eye(3) - RtRc)
    eR_dot = mv(C, e_W)
    # e_Omega' = Omega' + Omega x (R^T R_c Omega_c) - R^T R_c Omega_c_dot, drift part:
    Wdot0 = -mv(Jinv, np.cross(Omega, mv(J, Omega)))
    eW_dot0 = Wdot0 + np.cross(Omega, mv(RtRc, Omega_c)) - mv(RtRc, Omega_c_dot)
    return J, Jinv, e_R, e_W, eR_dot, eW_dot0


def attitude_clf_eq15(R, Omega, R_c, Omega_c, Omega_c_dot, *, J, K2, eps2):
    """V = 1/2 e_R.J e_R + 1/2 e_W.K2 e_W + eps2 e_R.e_W with V' = LfV + LgV.M."""
    J, Jinv, e_R, e_W, eR_dot, eW_dot0 = _attitude_common(R, Omega, R_c, Omega_c, Omega_c_dot, J)
    K2 = matrix3(K2)
    eps2 = np.asarray(eps2, dtype=float)
    V = 0.5 * dot(e_R, mv(J, e_R)) + 0.5 * dot(e_W, mv(K2, e_W)) + eps2 * dot(e_R, e_W)
    dV_deR = mv(sym(J), e_R) + eps2[..., None] * e_W
    dV_deW = mv(sym(K2), e_W) + eps2[..., None] * e_R
    LfV = dot(dV_deR, eR_dot) + dot(dV_deW, eW_dot0)
    LgV = mtv(Jinv, dV_deW)
    return types.SimpleNamespace(V=V, LfV=LfV, LgV=LgV, e_R=e_R, e_Omega=e_W)


def attitude_clf_eq3(R, Omega, R_c, Omega_c, Omega_c_dot, *, J, kR, eps2):
    """V = kR Psi + 1/2 e_W.J e_W + eps2 e_R.e_W, Psi = 1/2 tr(I - R_c^T R), Psi' = e_R.e_W."""
    J, Jinv, e_R, e_W, eR_dot, eW_dot0 = _attitude_common(R, Omega, R_c, Omega_c, Omega_c_dot, J)
    kR, eps2 = np.asarray(kR, dtype=float), np.asarray(eps2, dtype=float)
    R, R_c = np.asarray(R, dtype=float), np.asarray(R_c, dtype=float)
    Psi = 0.5 * (3.0 - np.trace(np.swapaxes(R_c, -1, -2) @ R, axis1=-2, axis2=-1))
    V = kR * Psi + 0.5 * dot(e_W, mv(J, e_W)) + eps2 * dot(e_R, e_W)
    dV_deW = mv(sym(J), e_W) + eps2[..., None] * e_R
    LfV = kR * dot(e_R, e_W) + eps2 * dot(eR_dot, e_W) + dot(dV_deW, eW_dot0)
    LgV = mtv(Jinv, dV_deW)
    return types.SimpleNamespace(V=V, LfV=LfV, LgV=LgV, e_R=e_R, e_Omega=e_W)


# ---- attitude command and dynamics ------------------------------------------------------------

def attitude_command(f_star, yaw, *, m, g):
    """F_c = |f* + m g e3|, R_c = [b1c, b3c x b1c, b3c], b1c the unit projection of b1d on b3c^perp.

    (-hat(b3c)^2 b1d = b1d - (b1d.b3c) b3c for a unit b3c.)
    """
    f_star = np.asarray(f_star, dtype=float)
    yaw, m, g = (np.asarray(a, dtype=float) for a in (yaw, m, g))
    thrust = f_star + (m * g)[..., None] * E3
    F_c = norm(thrust)
    b3c = thrust / F_c[..., None]
    b1d = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], -1)
    w = b1d - dot(b1d, b3c)[..., None] * b3c
    b1c = w / norm(w)[..., None]
    R_c = np.stack([b1c, np.cross(b3c, b1c), b3c], -1)
    return types.SimpleNamespace(F_c=F_c, R_c=R_c)


def dynamics_rhs(X, F, M, *, m, J, g):
    """Eq. (5) on the flat state X = [x, v, R row-major, Omega] (..., 18)."""
    X = np.asarray(X, dtype=float)
    F, m, g = (np.asarray(a, dtype=float) for a in (F, m, g))
    M = np.asarray(M, dtype=float)
    J = matrix3(J)
    v = X[..., 3:6]
    R = X[..., 6:15].reshape(X.shape[:-1] + (3, 3))
    W = X[..., 15:18]
    vdot = (F / m)[..., None] * R[..., :, 2] - g[..., None] * E3
    Rdot = R @ hat(W)
    Wdot = np.linalg.solve(J, (M - np.cross(W, mv(J, W)))[..., None])[..., 0]
    return np.concatenate([v, vdot, Rdot.reshape(X.shape[:-1] + (9,)), Wdot], -1)


def rk4_step(X, F, M, dt, *, m, J, g, iterations=2):
    """One classical RK4 step of eq. (5) (zero-order-hold F, M), then ``iterations`` Newton-Schulz
    steps R <- R (3 I - R^T R) / 2 toward the nearest rotation: the documented kernel behaviour.
    """
    X = np.asarray(X, dtype=float)

    def f(Y):
        return dynamics_rhs(Y, F, M, m=m, J=J, g=g)

    k1 = f(X)
    k2 = f(X + 0.5 * dt * k1)
    k3 = f(X + 0.5 * dt * k2)
    k4 = f(X + dt * k3)
    Xn = X + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    R = Xn[..., 6:15].reshape(X.shape[:-1] + (3, 3))
    for _ in range(iterations):
        R = 0.5 * R @ (3.0 * np.eye(3) - np.swapaxes(R, -1, -2) @ R)
    return np.concatenate([Xn[..., 0:6], R.reshape(X.shape[:-1] + (9,)), Xn[..., 15:18]], -1)
