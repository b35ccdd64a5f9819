"""Shared fixtures for the kernel tests: backends, a reference parameter set, random cases."""
import numpy as np
import pytest

from quadgen import kernels, verify

PAPER_J = np.diag([2.32e-3, 2.32e-3, 7.60e-3])


@pytest.fixture(scope="session")
def compiled():
    return kernels.get_backend("compiled")


@pytest.fixture(scope="session")
def casadi_backend():
    pytest.importorskip("casadi")
    return kernels.get_backend("casadi")


@pytest.fixture(scope="session")
def cases_1000():
    """1000 random states x 5 obstacles (hard cases included), see verify.random_cases."""
    return verify.random_cases(1000, seed=1, n_obstacles=5)


@pytest.fixture(scope="session")
def cases_200():
    return verify.random_cases(200, seed=2, n_obstacles=5)


@pytest.fixture
def rng():
    return np.random.default_rng(20240601)


@pytest.fixture
def nonsym_rotation():
    """A rotation far from symmetric (|R - R^T| ~ 1), so a transpose changes every result."""
    R = verify._axis_angle(np.array([0.3, -0.5, 0.8]), np.array(1.1))
    assert np.abs(R - R.T).max() > 0.5
    return np.ascontiguousarray(R)


# CI runs hypothesis derandomized so a green run is reproducible; locally examples vary.
try:
    import os

    from hypothesis import settings as _hyp_settings

    _hyp_settings.register_profile("ci", derandomize=True, print_blob=True)
    if os.environ.get("CI"):
        _hyp_settings.load_profile("ci")
except ImportError:  # pragma: no cover
    pass
