"""RLS with forgetting: recovers K on synthetic data, and never winds up without contact."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_leap.systems.estimator import EstimatorSettings, StiffnessEstimator, lag_step, rls_update
from drake_leap.systems.finger_model import (
    FingerGeometry, forward_kinematics, hand_pose, inverse_kinematics, make_finger_plant, squeeze_axis,
)
from drake_leap.scenario import Scenario

Q0 = np.array(Scenario().contact_configuration_rad)


@pytest.fixture(scope="module")
def geometry():
    return FingerGeometry.from_plant(make_finger_plant(hand_pose(squeeze_axis(Q0))))


@pytest.mark.parametrize("forgetting", [0.5, 0.95, 1.0])
def test_rls_recovers_stiffness_from_noisy_synthetic_data(forgetting):
    rng = np.random.default_rng(3)
    K = 75.0  # N/m
    theta, P = np.zeros(1), np.array([[1e12]])
    x = np.linspace(1e-4, 5e-3, 200)
    for xi in x:
        theta, P = rls_update(theta, P, np.array([xi]), K * xi + rng.normal(0, 1e-4), forgetting)
    # noise 0.1 mN on forces of up to 0.375 N; less memory, more noise in the estimate
    assert theta[0] == pytest.approx(K, rel=2e-3 if forgetting == 0.5 else 5e-4)


def test_rls_with_almost_no_memory_is_the_last_sample_and_stays_finite():
    """λ → 0 forgets all but the last sample: K̂ = F/x, P = 1/x². ((P − gφP)/λ computed as written
    divides rounding by λ: P became 0, or overflowed.)"""
    theta, P = np.zeros(1), np.array([[1e12]])
    for xi, force in ((1e-3, 0.07), (2.3e-3, 0.1), (3.1e-3, 0.25)):
        theta, P = rls_update(theta, P, np.array([xi]), force, 1e-308)
        assert theta[0] == pytest.approx(force / xi) and P[0, 0] == pytest.approx(1.0 / xi**2)


def test_rls_affine_regressor_recovers_offset():
    theta, P = np.zeros(2), 1e14 * np.eye(2)
    for xi in np.linspace(1e-3, 5e-3, 50):
        theta, P = rls_update(theta, P, np.array([xi, 1.0]), 40.0 * xi + 0.02, 1.0)
    np.testing.assert_allclose(theta, [40.0, 0.02], rtol=1e-6)


def test_lag_step_is_the_observer_lag():
    """A constant input reaches (1 − (1 − a)^k) of itself after k ticks, as the residual does."""
    y = 0.0
    for k in range(1, 6):
        y = lag_step(y, 2.0, 2.0, 25.0, 0.02)
        assert y == pytest.approx(2.0 * (1 - 0.5**k))


def run_estimator(geometry, phases, period=0.02, forgetting=0.5):
    """Feeds the estimator a force that a spring of K would give, in phases of (seconds, depth m, K)."""
    estimator = StiffnessEstimator(contact_configuration=Q0, geometry=geometry,
                                   settings=EstimatorSettings(forgetting, 50.0, period))  # deadbeat: no lag to model
    simulator = Simulator(estimator)
    context = simulator.get_mutable_context()
    n, tip0 = squeeze_axis(Q0), forward_kinematics(Q0, geometry)
    state_port, force_port = estimator.GetInputPort("state"), estimator.GetInputPort("tip_force")
    t = 0.0
    for seconds, depth, K in phases:
        q = inverse_kinematics(tip0 + depth * n, np.sum(Q0), geometry)
        state_port.FixValue(context, np.concatenate([q, np.zeros(3)]))
        force_port.FixValue(context, -K * max(depth, 0.0) * n)
        t += seconds
        simulator.AdvanceTo(t)
    return (estimator.GetOutputPort("stiffness").Eval(context)[0], estimator.GetOutputPort("covariance").Eval(context)[0],
            estimator.GetOutputPort("deformation").Eval(context)[0])


def test_estimator_recovers_stiffness_from_held_deformation(geometry):
    K, _, x = run_estimator(geometry, [(0.5, 0.003, 50.0)])
    assert K == pytest.approx(50.0, rel=1e-9)
    assert x == pytest.approx(0.003, rel=1e-9)


def test_no_wind_up_through_minutes_without_contact(geometry):
    """Ten minutes released (no deformation, no force): nothing drifts, the covariance stays finite,
    and the next contact is estimated at once."""
    released = [(1.0, 0.002, 80.0), (1.0, 0.0, 80.0)]
    K_1s, P_1s, _ = run_estimator(geometry, released)
    K, P, _ = run_estimator(geometry, released[:1] + [(600.0, 0.0, 80.0)])
    assert np.isfinite(K) and np.isfinite(P)
    assert (K, P) == (K_1s, P_1s)
    K, P, _ = run_estimator(geometry, released[:1] + [(600.0, -0.001, 80.0), (0.5, 0.003, 30.0)])
    assert np.isfinite(P) and K == pytest.approx(30.0, rel=1e-6)


def test_estimator_refuses_bad_forgetting(geometry):
    for bad in (0.0, -0.1, 1.5):
        with pytest.raises(ValueError, match="forgetting factor"):
            StiffnessEstimator(contact_configuration=Q0, geometry=geometry, settings=EstimatorSettings(bad, 25.0, 0.02))
