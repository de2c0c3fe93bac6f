"""The press governor's latch and held reference, and the interval's arithmetic."""

import numpy as np
import pytest

from drake_leap.systems.estimator import EstimatorSettings, estimator_step, initial_estimate, relative_half_width, t975
from drake_leap.systems.press_governor import FORCE_LIMIT, PRECISION, PRESSING, GovernorSettings, held_reference, latch


def test_latch_on_force_first_then_precision_and_it_stays():
    settings = GovernorSettings(force_limit=1.5, precision=0.02)
    assert latch(PRESSING, 1.0, 100.0, 90.0, 110.0, settings) == PRESSING  # ±10 %: not sure yet
    assert latch(PRESSING, 1.0, 100.0, 99.0, 101.0, settings) == PRECISION
    assert latch(PRESSING, 1.5, 100.0, 99.0, 101.0, settings) == FORCE_LIMIT
    assert latch(FORCE_LIMIT, 0.0, 100.0, 99.0, 101.0, settings) == FORCE_LIMIT
    assert latch(PRESSING, 1.0, 100.0, 99.0, 101.0, GovernorSettings(force_limit=1.5)) == PRESSING  # no precision asked


def test_held_reference_holds_then_releases_to_contact():
    settings = GovernorSettings(force_limit=1.0, precision=0.02, settle=0.2, release=0.5)
    q_hold, q0 = np.array([0.5, 0.6, 0.3]), np.array([0.4, 0.5, 0.4])
    for phase in (FORCE_LIMIT, PRECISION):
        q, v, a = held_reference(phase, 1.1, 1.0, q_hold, q0, settings)
        np.testing.assert_allclose(q, q_hold) and np.testing.assert_allclose(v, 0.0)
    q, v, _ = held_reference(PRECISION, 1.0 + 0.2 + 0.25, 1.0, q_hold, q0, settings)
    np.testing.assert_allclose(q, 0.5 * (q_hold + q0)) and (v != 0).all()
    q, v, _ = held_reference(PRECISION, 3.0, 1.0, q_hold, q0, settings)
    np.testing.assert_allclose(q, q0) and np.testing.assert_allclose(v, 0.0)
    q, _, _ = held_reference(FORCE_LIMIT, 3.0, 1.0, q_hold, q0, settings)
    np.testing.assert_allclose(q, q_hold)


def test_t_quantiles():
    assert t975(1) == pytest.approx(12.706) and t975(2) == pytest.approx(4.303) and t975(1e9) == pytest.approx(1.96, abs=1e-3)


@pytest.mark.parametrize("forgetting", [0.5, 0.95])
def test_interval_covers_the_truth_under_white_noise(forgetting):
    """A static spring seen through white force noise: the 95 % interval holds the truth ~95 % of the time."""
    rng = np.random.default_rng(1)
    settings = EstimatorSettings(forgetting, 25.0, 0.02, model_time=0.0)
    K, x, sigma = 100.0, 3e-3, 0.01
    inside = total = 0
    for trial in range(400):
        theta, P, phi, stats, interval = initial_estimate(settings)
        phi = np.array([x])
        for _ in range(60):
            theta, P, phi, stats, interval = estimator_step(theta, P, phi, stats, interval, x, x, K * x + sigma * rng.standard_normal(), settings)
        inside += interval[1] <= K <= interval[2]
        total += 1
    assert inside / total >= 0.90
    if forgetting == 0.95:  # a long memory: close to its nominal 95 % (at λ = 0.5, 3 samples, it is wider)
        assert inside / total <= 0.99


def test_interval_is_infinite_until_learnt_and_half_width_relative():
    settings = EstimatorSettings(0.5, 25.0, 0.02)
    theta, P, phi, stats, interval = initial_estimate(settings)
    assert interval[0] == np.inf and relative_half_width(theta[0], interval[1], interval[2]) == np.inf
    assert relative_half_width(100.0, 98.0, 102.0) == pytest.approx(0.02)
