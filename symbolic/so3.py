"""SO(3) helpers on CasADi SX: hat/vee maps, row-major R <-> flat buffers, 3x3 inverse."""
import casadi as ca

E3 = ca.DM([0.0, 0.0, 1.0])


def hat(w):
    """Hat map R^3 -> so(3): hat(w) @ y = w x y (paper §2.2)."""
    return ca.vertcat(
        ca.horzcat(0, -w[2], w[1]),
        ca.horzcat(w[2], 0, -w[0]),
        ca.horzcat(-w[1], w[0], 0),
    )


def vee(S):
    """Vee map so(3) -> R^3, the inverse of :func:`hat`."""
    return ca.vertcat(S[2, 1], S[0, 2], S[1, 0])


def mat_from_rowmajor(flat):
    """(3,3) matrix from a 9-vector stored row-major (the quadgen buffer convention)."""
    return ca.vertcat(*[ca.horzcat(flat[3 * i], flat[3 * i + 1], flat[3 * i + 2]) for i in range(3)])


def rowmajor_from_mat(M):
    """9-vector, row-major, of a (3,3) matrix."""
    return ca.vertcat(*[M[i, j] for i in range(3) for j in range(3)])


def inv3(A):
    """Inverse of a 3x3 matrix by cofactors (symbolic, no pivoting branches)."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    c10 = A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]
    c11 = A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]
    c12 = A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]
    c20 = A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]
    c21 = A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]
    c22 = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    adj = ca.vertcat(ca.horzcat(c00, c10, c20), ca.horzcat(c01, c11, c21), ca.horzcat(c02, c12, c22))
    return adj / det
