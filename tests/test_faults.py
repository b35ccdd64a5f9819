"""Fault models: latency, drops, noise, mismatch, actuator lag (quadgen.faults)."""
import numpy as np
import pytest

from quadgen.faults import ActuatorLag, Faults


def _rows(n, t=0.0):
    rows = np.zeros((n, 12))
    rows[:, 0] = np.arange(n) + t  # the x coordinate encodes the tick time
    rows[:, 9] = 0.25
    return np.arange(n), rows


def test_clean_faults_build_nothing():
    f = Faults()
    assert f.sensor(1e-3, 0) is None and f.actuator(1e-3, 5.0) is None
    m, J = f.true_vehicle(0.52, np.diag([1.0, 2.0, 3.0]))
    assert m == 0.52 and np.array_equal(J, np.diag([1.0, 2.0, 3.0]))


def test_latency_delivers_the_detections_of_tau_ago():
    s = Faults(latency_s=0.01).sensor(1e-3, seed=0)
    seen = []
    for k in range(30):
        idx, rows = s(*_rows(2, t=k))
        seen.append(rows[0, 0] if len(idx) else None)
    assert seen[:10] == [None] * 10  # nothing reported during the first τ
    assert seen[10:] == [float(k - 10) for k in range(10, 30)]


def test_drop_probability_is_respected_and_seeded():
    f = Faults(drop_probability=0.3)
    a, b = f.sensor(1e-3, seed=4), f.sensor(1e-3, seed=4)
    kept_a = [len(a(*_rows(10))[0]) for _ in range(2000)]
    kept_b = [len(b(*_rows(10))[0]) for _ in range(2000)]
    assert kept_a == kept_b
    assert np.mean(kept_a) / 10 == pytest.approx(0.7, abs=0.02)


def test_noise_has_the_stated_standard_deviation_and_spares_the_truth():
    s = Faults(position_noise_m=0.05, velocity_noise_mps=0.2).sensor(1e-3, seed=1)
    idx, truth = _rows(1)
    pos, vel = [], []
    for _ in range(4000):
        _, rows = s(idx, truth)
        pos.append(rows[0, 0:3] - truth[0, 0:3])
        vel.append(rows[0, 3:6] - truth[0, 3:6])
    assert np.std(pos) == pytest.approx(0.05, rel=0.05)
    assert np.std(vel) == pytest.approx(0.2, rel=0.05)
    assert np.all(truth[:, 0:3] == _rows(1)[1][:, 0:3])  # the true rows are not modified


def test_actuator_lag_matches_the_exact_first_order_response():
    tau, dt = 0.02, 1e-3
    lag = ActuatorLag(tau, dt, F0=5.0, M0=np.zeros(3))
    means = [lag(10.0, np.array([0.01, 0.0, -0.01]))[0] for _ in range(100)]
    t_end = 100 * dt
    assert lag.u[0] == pytest.approx(10.0 - 5.0 * np.exp(-t_end / tau), rel=1e-12)
    # the tick average is the integral of the exact response over the tick
    k = 3
    exact = 10.0 - 5.0 * tau / dt * (np.exp(-k * dt / tau) - np.exp(-(k + 1) * dt / tau))
    assert means[k] == pytest.approx(exact, rel=1e-12)
    assert all(5.0 < v < 10.0 for v in means)  # inside the convex hull of past commands


@pytest.mark.parametrize("bad", [dict(latency_s=-1.0), dict(drop_probability=1.0), dict(mass_factor=0.0),
                                 dict(position_noise_m=float("nan")), dict(speling=1.0)])
def test_bad_fault_tables_are_rejected(bad):
    with pytest.raises(ValueError, match="faults"):
        Faults.from_dict(bad)
