"""Bad inputs to the compiled kernels: TypeError or ValueError whose message names the argument,
never a crash or a silently wrong result.

Covers, for every argument of every kernel: wrong shapes, wrong dtypes (int, float32, complex,
object, byte-swapped float64, list, None, str), non-contiguous and unaligned arrays, NaN / inf,
and the physical domain (R not orthonormal or a reflection, J / K2 not symmetric positive
definite, b <= 0, m <= 0, dt <= 0), plus missing / unknown / duplicate keywords and too many
positionals; then a hypothesis fuzz of garbage arguments.
"""
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadgen import kernels

K = kernels.get_backend("compiled")

R0 = np.array([[0.36, 0.48, -0.8], [-0.8, 0.6, 0.0], [0.48, 0.64, 0.6]])  # a non-symmetric rotation
J0 = np.array([[3e-3, 2e-4, 0.0], [2e-4, 2.5e-3, 1e-4], [0.0, 1e-4, 7e-3]])
X0 = np.concatenate([[0.1, 0.2, 1.5], [0.3, -0.2, 0.1], R0.reshape(9), [0.2, -0.1, 0.4]])


def good():
    """kernel -> (positional names, positional values, keyword values); fresh arrays every call."""
    v3 = lambda *a: np.array(a, dtype=float)  # noqa: E731
    obs = np.array([[1.0, 2.0, 0.5, 0.1, 0.0, 0.0, 0.0, 0.1, 0.0, 0.25, 0.01, 0.0],
                    [-1.0, 0.5, 2.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.3, 0.5, 0.0, 0.02]])
    return {
        "cbf_terms": (["x", "v", "R", "Omega", "xo", "vo", "ao", "b", "bdot", "bddot"],
                      [v3(0.1, 0.2, 1.5), v3(0.3, 0.0, 0.1), R0.copy(), v3(0.2, -0.1, 0.4), v3(1.0, 2.0, 0.5),
                       v3(0.1, 0.0, 0.0), v3(0.0, 0.1, 0.0), 0.25, 0.01, 0.0],
                      dict(m=0.52, J=J0.copy(), g=9.81, beta=1.5, gamma=2.0, a1=0.2, a2=2.0, a3=0.1)),
        "cbf_terms_batch": (["x", "v", "R", "Omega", "obstacles", "sigma"],
                            [v3(0.1, 0.2, 1.5), v3(0.3, 0.0, 0.1), R0.copy(), v3(0.2, -0.1, 0.4), obs,
                             np.array([[0.2, 2.0, 0.1], [0.3, 1.0, 0.0]])],
                            dict(m=0.52, J=J0.copy(), g=9.81, beta=1.5, gamma=2.0)),
        "position_clf": (["x", "v", "xd", "vd", "ad"],
                         [v3(0.1, 0.2, 1.5), v3(0.3, 0.0, 0.1), v3(0.0, 0.0, 1.5), v3(0.0, 0.75, 0.0),
                          v3(0.0, 0.0, 0.0)],
                         dict(m=0.52, k1=4.0, eps1=0.3)),
        "position_cbf_batch": (["x", "v", "obstacles"], [v3(0.1, 0.2, 1.5), v3(0.3, 0.0, 0.1), obs.copy()],
                               dict(m=0.52, beta=1.5, alpha1=2.0, alpha2=2.0)),
        "speed_cbf": (["v"], [v3(0.3, 0.0, 0.1)], dict(m=0.52, v_max=1.5, alpha=5.0)),
        "attitude_clf_eq15": (["R", "Omega", "R_c", "Omega_c", "Omega_c_dot"],
                              [R0.copy(), v3(0.2, -0.1, 0.4), np.eye(3), v3(0.0, 0.1, 0.0), v3(0.0, 0.0, 0.1)],
                              dict(J=J0.copy(), K2=np.array([0.01, 0.01, 0.02]), eps2=1e-3)),
        "attitude_clf_eq3": (["R", "Omega", "R_c", "Omega_c", "Omega_c_dot"],
                             [R0.copy(), v3(0.2, -0.1, 0.4), np.eye(3), v3(0.0, 0.1, 0.0), v3(0.0, 0.0, 0.1)],
                             dict(J=J0.copy(), kR=0.5, eps2=1e-3)),
        "attitude_command": (["f_star", "yaw"], [v3(0.3, -0.2, 0.1), 0.4], dict(m=0.52, g=9.81)),
        "dynamics_rhs": (["X", "F", "M"], [X0.copy(), 5.0, v3(0.01, 0.0, -0.01)], dict(m=0.52, J=J0.copy(), g=9.81)),
        "rk4_step": (["X", "F", "M", "dt"], [X0.copy(), 5.0, v3(0.01, 0.0, -0.01), 1e-3],
                     dict(m=0.52, J=J0.copy(), g=9.81)),
    }


def call(name, pos, kw):
    return getattr(K, name)(*pos, **kw)


def all_args():
    """(kernel, argument name, is positional, good value) for every argument of every kernel."""
    out = []
    for name, (pnames, pos, kw) in good().items():
        out += [(name, n, True, v) for n, v in zip(pnames, pos)]
        out += [(name, n, False, v) for n, v in kw.items()]
    return out


ARGS = all_args()
ARRAY_ARGS = [a for a in ARGS if isinstance(a[3], np.ndarray)]
SCALAR_ARGS = [a for a in ARGS if not isinstance(a[3], np.ndarray)]


def with_arg(name, arg, value):
    pnames, pos, kw = good()[name]
    if arg in pnames:
        pos[pnames.index(arg)] = value
    else:
        kw[arg] = value
    return pos, kw


def expect_error(name, arg, value, exc=(TypeError, ValueError)):
    pos, kw = with_arg(name, arg, value)
    with pytest.raises(exc) as info:
        call(name, pos, kw)
    msg = str(info.value)
    assert re.search(r"(?<![A-Za-z_])" + re.escape(arg) + r"(?![A-Za-z_])", msg), (name, arg, msg)
    assert name in msg, (name, msg)
    return info


def _id(a):
    return f"{a[0]}:{a[1]}"


def test_good_inputs_work():
    for name, (pnames, pos, kw) in good().items():
        call(name, pos, kw)
        # positional-or-keyword parameters may also be passed by keyword
        call(name, [], dict(zip(pnames, pos), **kw))


# ---- arrays ------------------------------------------------------------------------------------

def _wrong_shapes(a):
    shapes = [a.reshape(-1)[:-1], a[None], np.zeros(a.shape + (1,)), np.zeros(())]
    if a.ndim == 2:
        shapes += [a.reshape(-1), a[:, :-1]]
    else:
        shapes += [np.zeros(a.size + 1), a.reshape(1, -1)]
    return shapes


@pytest.mark.parametrize("case", ARRAY_ARGS, ids=_id)
def test_wrong_shape(case):
    name, arg, _, a = case
    for bad in _wrong_shapes(a):
        if arg in ("J", "K2") and bad.shape in ((3,), (3, 3)):
            continue
        if arg in ("obstacles", "sigma") and bad.ndim == 2 and bad.shape[1] == a.shape[1]:
            continue  # another number of rows is a valid batch (sigma then mismatches, tested below)
        expect_error(name, arg, np.ascontiguousarray(bad, dtype=float) if bad.size else bad, ValueError)


@pytest.mark.parametrize("case", ARRAY_ARGS, ids=_id)
def test_wrong_dtype(case):
    name, arg, _, a = case
    for bad in (a.astype(np.int64), a.astype(np.float32), a.astype(np.complex128), a.astype(object),
                a.astype(">f8" if np.little_endian else "<f8"), a.tolist(), None, "1.0", 1.0):
        expect_error(name, arg, bad, TypeError)


@pytest.mark.parametrize("case", ARRAY_ARGS, ids=_id)
def test_non_contiguous_and_unaligned(case):
    name, arg, _, a = case
    wide = np.zeros(a.shape[:-1] + (2 * a.shape[-1],))
    wide[..., ::2] = a
    strided = wide[..., ::2]
    assert not strided.flags.c_contiguous
    expect_error(name, arg, strided, ValueError)
    if a.ndim == 2 and a.shape[0] == a.shape[1]:
        expect_error(name, arg, np.asfortranarray(a) if a.shape[0] > 1 else a, ValueError)
    raw = np.zeros(a.nbytes + 1, dtype=np.uint8)
    unaligned = np.frombuffer(raw.data, dtype=np.float64, count=a.size, offset=1).reshape(a.shape)
    unaligned = unaligned.copy() if unaligned.flags.aligned else unaligned
    if not unaligned.flags.aligned:
        expect_error(name, arg, unaligned, ValueError)


@pytest.mark.parametrize("case", ARRAY_ARGS, ids=_id)
def test_non_finite_array_entries(case):
    name, arg, _, a = case
    for idx in {0, a.size // 2, a.size - 1}:
        for bad_value in (np.nan, np.inf, -np.inf):
            bad = a.copy()
            bad.reshape(-1)[idx] = bad_value
            expect_error(name, arg, bad, ValueError)


# ---- scalars -----------------------------------------------------------------------------------

@pytest.mark.parametrize("case", SCALAR_ARGS, ids=_id)
def test_bad_scalars(case):
    name, arg, _, value = case
    for bad in (np.nan, np.inf, -np.inf, np.float32("nan"), 10 ** 400):
        expect_error(name, arg, bad, ValueError)
    for bad in ("1.0", None, 1j, True, [1.0], np.ones(2), np.array([1.0]), object()):
        expect_error(name, arg, bad, TypeError)


@pytest.mark.parametrize("case", SCALAR_ARGS, ids=_id)
def test_numpy_scalars_accepted(case):
    name, arg, _, value = case
    for ok in (np.float64(value), np.float32(value), np.array(value)):
        pos, kw = with_arg(name, arg, ok)
        call(name, pos, kw)


# ---- the physical domain -----------------------------------------------------------------------

ROTATION_ARGS = [a for a in ARRAY_ARGS if a[1] in ("R", "R_c")]
SPD_ARGS = [a for a in ARRAY_ARGS if a[1] in ("J", "K2")]


@pytest.mark.parametrize("case", ROTATION_ARGS, ids=_id)
def test_rotation_domain(case):
    name, arg, _, R = case
    expect_error(name, arg, R * 1.001, ValueError)                      # not orthonormal
    expect_error(name, arg, R + 1e-5 * np.arange(9.0).reshape(3, 3), ValueError)
    info = expect_error(name, arg, -R, ValueError)                    # reflection, det = -1
    assert "reflection" in str(info.value)
    expect_error(name, arg, np.zeros((3, 3)), ValueError)
    pos, kw = with_arg(name, arg, R + 1e-9 * np.arange(9.0).reshape(3, 3))  # within the 1e-6 tolerance
    call(name, pos, kw)


@pytest.mark.parametrize("case", SPD_ARGS, ids=_id)
def test_spd_domain(case):
    name, arg, _, A = case
    for bad in (np.array([1e-3, -1e-3, 1e-3]), np.array([0.0, 1e-3, 1e-3]),
                np.diag([1e-3, 1e-3, -1e-3]), -np.eye(3) * 1e-3,
                np.array([[1e-3, 2e-3, 0], [2e-3, 1e-3, 0], [0, 0, 1e-3]]),      # symmetric, indefinite
                np.array([[1e-3, 1e-4, 0], [0, 1e-3, 0], [0, 0, 1e-3]]),         # not symmetric
                np.zeros((3, 3))):
        expect_error(name, arg, bad, ValueError)


def test_radius_squared_positive():
    for b in (0.0, -0.25, -1e-300):
        expect_error("cbf_terms", "b", b, ValueError)
    pnames, pos, kw = good()["cbf_terms_batch"]
    for b in (0.0, -0.5):
        pos[4][1, 9] = b
        with pytest.raises(ValueError, match=r"obstacles\[1, 9\]"):
            call("cbf_terms_batch", pos, kw)


def test_positive_parameters():
    for name in ("cbf_terms", "cbf_terms_batch", "position_clf", "attitude_command", "dynamics_rhs", "rk4_step"):
        for m in (0.0, -0.52):
            expect_error(name, "m", m, ValueError)
    for dt in (0.0, -1e-3):
        expect_error("rk4_step", "dt", dt, ValueError)
    for kR in (0.0, -1.0):
        expect_error("attitude_clf_eq3", "kR", kR, ValueError)


def test_position_barrier_domain():
    pnames, pos, kw = good()["position_cbf_batch"]
    for b in (0.0, -0.5):
        pos[2][1, 9] = b
        with pytest.raises(ValueError, match=r"obstacles\[1, 9\]"):
            call("position_cbf_batch", pos, kw)
    for key in ("m", "beta"):
        for bad in (0.0, -1.0):
            expect_error("position_cbf_batch", key, bad, ValueError)
    for key in ("m", "v_max"):
        for bad in (0.0, -1.0):
            expect_error("speed_cbf", key, bad, ValueError)
    for n in (0, 1, 5):  # any number of rows, including none
        r = K.position_cbf_batch(pos[0], pos[1], np.tile(good()["position_cbf_batch"][1][2][:1], (n, 1)), **kw)
        assert r.h.shape == r.h_dot.shape == r.c.shape == (n,) and r.A.shape == (n, 3)
    with pytest.raises(ValueError, match="'obstacles'"):
        K.position_cbf_batch(pos[0], pos[1], np.zeros((2, 11)), **kw)


def test_batch_sigma_rows_must_match():
    pnames, pos, kw = good()["cbf_terms_batch"]
    pos[5] = np.array([[0.2, 2.0, 0.1]])
    with pytest.raises(ValueError, match="'sigma'"):
        call("cbf_terms_batch", pos, kw)


def test_attitude_command_singular():
    # zero net thrust, and thrust parallel to the yaw direction
    with pytest.raises(ValueError, match="attitude_command"):
        K.attitude_command(np.array([0.0, 0.0, -0.52 * 9.81]), 0.0, m=0.52, g=9.81)
    with pytest.raises(ValueError, match="attitude_command"):
        K.attitude_command(np.array([1.0, 0.0, -0.52 * 9.81]), 0.0, m=0.52, g=9.81)


# ---- rk4_step's out= ---------------------------------------------------------------------------

def test_rk4_out():
    pnames, pos, kw = good()["rk4_step"]
    ref = call("rk4_step", pos, kw)
    out = np.empty(18)
    assert call("rk4_step", pos, dict(kw, out=out)) is out
    np.testing.assert_array_equal(out, ref)
    X = pos[0].copy()
    pos2 = [X] + pos[1:]
    call("rk4_step", pos2, dict(kw, out=X))          # out may alias X
    np.testing.assert_array_equal(X, ref)
    ro = np.empty(18)
    ro.flags.writeable = False
    for bad, exc in ((np.empty(17), ValueError), (np.empty(18, dtype=np.float32), TypeError),
                     (np.empty(36)[::2], ValueError), (ro, ValueError), ([0.0] * 18, TypeError)):
        with pytest.raises(exc, match="'out'"):
            call("rk4_step", pos, dict(kw, out=bad))
    call("rk4_step", pos, dict(kw, out=None))


# ---- the call protocol -------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(good()))
def test_call_protocol(name):
    pnames, pos, kw = good()[name]
    for k in kw:                                              # missing keyword
        kw2 = dict(kw)
        del kw2[k]
        with pytest.raises(TypeError, match=f"'{k}'"):
            call(name, pos, kw2)
    for i in range(len(pos)):                                 # missing positional
        with pytest.raises(TypeError, match=f"'{pnames[i]}'"):
            call(name, pos[:i], {})
    with pytest.raises(TypeError, match="'bogus'"):           # unknown keyword
        call(name, pos, dict(kw, bogus=1.0))
    with pytest.raises(TypeError, match=f"multiple values for argument '{pnames[0]}'"):
        call(name, pos, dict(kw, **{pnames[0]: pos[0]}))      # duplicate
    with pytest.raises(TypeError, match="positional"):        # keyword-only passed positionally
        call(name, pos + list(kw.values()), {})
    with pytest.raises(TypeError, match="positional"):
        call(name, pos + [pos[0]], kw)
    with pytest.raises(TypeError):
        getattr(K, name)()


# ---- fuzz: any garbage in any argument raises TypeError / ValueError, never anything else ------

def _cast(a, dtype):
    with np.errstate(invalid="ignore", over="ignore"):
        return a.astype(dtype)


_garbage = st.one_of(
    st.none(), st.booleans(), st.integers(-10 ** 30, 10 ** 30), st.floats(), st.complex_numbers(),
    st.text(max_size=3), st.lists(st.floats(), max_size=4),
    st.builds(lambda shape, dt, fill: _cast(np.full(shape, fill), dt),
              st.lists(st.integers(0, 4), max_size=3).map(tuple),
              st.sampled_from([np.float64, np.float32, np.int32, np.bool_, object, np.complex64]),
              st.floats(width=32)),
)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=st.sampled_from(ARGS), junk=_garbage)
def test_fuzz_never_crashes(case, junk):
    name, arg, _, _ = case
    pos, kw = with_arg(name, arg, junk)
    try:
        res = call(name, pos, kw)
    except (TypeError, ValueError) as e:
        assert arg in str(e) or name in str(e)
    else:
        # accepted: then it was a valid value, and every output is finite
        for v in (res if isinstance(res, tuple) else [res]):
            assert np.all(np.isfinite(v))


def test_overflowing_results_raise():
    """Finite but huge inputs whose result overflows: ValueError, not a silent inf."""
    z = np.zeros(3)
    with pytest.raises(ValueError, match="position_clf.*not finite"):
        K.position_clf(np.full(3, 1e200), z, z, z, z, m=1.0, k1=1.0, eps1=0.0)
    for f, gain in ((K.attitude_clf_eq3, dict(kR=1.0)), (K.attitude_clf_eq15, dict(K2=np.ones(3)))):
        with pytest.raises(ValueError, match="attitude_clf.*not finite"):
            f(np.eye(3), np.full(3, 1e200), np.eye(3), z, z, J=np.ones(3), eps2=0.0, **gain)
    with pytest.raises(ValueError, match="cbf_terms.*not finite"):
        K.cbf_terms(np.full(3, 1e200), z, np.eye(3), z, z, z, z, 0.25, 0.0, 0.0, m=1.0, J=np.ones(3), g=9.81,
                    beta=1.5, gamma=1.0, a1=0.1, a2=1.0, a3=0.0)


def test_rk4_step_that_leaves_so3_raises_instead_of_returning_garbage():
    """Newton-Schulz only converges for small per-step rotations: a huge dt is an error."""
    J = np.array([2.32e-3, 2.32e-3, 7.6e-3])
    X = np.concatenate([np.zeros(6), np.eye(3).ravel(), [14.0, 3.0, 1.0]])
    with pytest.raises(ValueError, match=r"left SO\(3\).*dt = 0\.3 is too large"):
        kernels.rk4_step(X, 5.0, np.zeros(3), 0.3, m=0.52, J=J, g=9.81)
    X1 = kernels.rk4_step(X, 5.0, np.zeros(3), 1e-3, m=0.52, J=J, g=9.81)
    R = X1[6:15].reshape(3, 3)
    assert np.abs(R.T @ R - np.eye(3)).max() < 1e-12


def test_error_messages_carry_the_offending_numbers():
    J = np.array([2.32e-3, 2.32e-3, 7.6e-3])
    z = np.zeros(3)
    with pytest.raises(ValueError, match=r"\|R\^T R - I\| = 0\.21 > 1e-06"):
        kernels.cbf_terms(z, z, 1.1 * np.eye(3), z, np.ones(3), z, z, 0.25, 0.0, 0.0, m=0.52, J=J, g=9.81,
                          beta=1.5, gamma=1.0, a1=0.1, a2=1.0, a3=0.0)
    with pytest.raises(ValueError, match=r"b = radius\^2 must be > 0, got -0\.2"):
        kernels.cbf_terms(z, z, np.eye(3), z, np.ones(3), z, z, -0.2, 0.0, 0.0, m=0.52, J=J, g=9.81,
                          beta=1.5, gamma=1.0, a1=0.1, a2=1.0, a3=0.0)
