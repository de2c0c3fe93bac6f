"""The momentum observer recovers known external torques and forces applied to the plant."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, ExternallyAppliedSpatialForce
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from drake_leap.systems.estimator import lag_step
from drake_leap.systems.finger_model import add_finger, hand_pose, make_finger_plant, squeeze_axis
from drake_leap.systems.observer import (
    MomentumObserver, axis_coefficients, axis_force, observer_step, residual_spread, stuck_bound, tip_force,
)
from drake_leap.systems.torque_model import TorqueModel
from drake_leap.scenario import Scenario
from drake_leap.trials import simulate

Q0 = np.array(Scenario().contact_configuration_rad)
X_WH = hand_pose(squeeze_axis(Q0))
PERIOD = 0.02


def finger_without_controller():
    """(builder, the simulated plant in it at Q0, the observer's model plant, its context at Q0)."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=1e-3)
    add_finger(plant, X_WH)
    plant.Finalize()
    plant.SetDefaultPositions(Q0)
    model = make_finger_plant(X_WH)
    context = model.CreateDefaultContext()
    model.SetPositions(context, Q0)
    return builder, plant, model, context


def run_observer(tau_ext=None, tip_force_H=None, t_end=0.31, gain=50.0):
    """A finger with no controller under constant motor torque and a known constant disturbance
    (ending between ticks: at a tick the plant and observer updates could be split by rounding).

    The motors cancel gravity and the disturbance at the start, plus a small offset so the finger
    keeps moving (and momentum, Coriolis and gravity terms all change). Deadbeat gain (K_O h = 1):
    r is the external torque averaged over the last tick, without lag.
    """
    builder, plant, model, context = finger_without_controller()
    expected = np.zeros(3) if tau_ext is None else np.asarray(tau_ext, float)
    if tip_force_H is not None:
        from drake_leap.systems.finger_model import FingerDynamics
        expected = expected + FingerDynamics(model).terms(Q0, np.zeros(3))[2].T @ tip_force_H
    motor = -model.CalcGravityGeneralizedForces(context) - expected + np.array([0.0036, -0.0024, 0.0012])  # (the armature is 1.8e-3 kg·m² a joint)
    torque = builder.AddSystem(ConstantVectorSource(motor))
    builder.Connect(torque.get_output_port(), plant.get_actuation_input_port())
    if tau_ext is not None:
        disturbance = builder.AddSystem(ConstantVectorSource(tau_ext))
        builder.Connect(disturbance.get_output_port(), plant.get_applied_generalized_force_input_port())
    if tip_force_H is not None:
        force = ExternallyAppliedSpatialForce()
        tip = plant.GetFrameByName("fingertip")
        force.body_index = tip.body().index()
        force.p_BoBq_B = tip.GetFixedPoseInBodyFrame().translation()
        force.F_Bq_W = SpatialForce(np.zeros(3), X_WH.rotation() @ np.append(tip_force_H, 0.0))
        source = builder.AddSystem(ConstantValueSource(AbstractValue.Make([force])))
        builder.Connect(source.get_output_port(), plant.get_applied_spatial_force_input_port())
    observer = builder.AddSystem(MomentumObserver(model, gain=gain, period=PERIOD))
    builder.Connect(plant.get_state_output_port(), observer.GetInputPort("state"))
    builder.Connect(torque.get_output_port(), observer.GetInputPort("torque_measured"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(t_end)
    c = observer.GetMyContextFromRoot(simulator.get_context())
    moved = np.linalg.norm(plant.GetPositions(plant.GetMyContextFromRoot(simulator.get_context())) - Q0)
    return observer.GetOutputPort("external_torque").Eval(c), observer.GetOutputPort("tip_force").Eval(c), moved


def test_recovers_known_external_joint_torque_while_moving():
    tau_ext = np.array([0.004, -0.003, 0.001])
    r, _, moved = run_observer(tau_ext=tau_ext)
    assert moved > 0.05  # the finger really moved: momentum and Coriolis terms are exercised
    # 2e-5 N·m (0.5 % of the largest component): discretisation, 1 ms plant against 20 ms observer.
    np.testing.assert_allclose(r, tau_ext, atol=2e-5)


def test_no_disturbance_gives_zero():
    r, _, moved = run_observer()
    assert moved > 0.05
    np.testing.assert_allclose(r, 0.0, atol=2e-5)


def test_recovers_known_fingertip_force():
    F = np.array([0.05, -0.12])
    _, f, moved = run_observer(tip_force_H=F)
    assert moved > 0.05
    np.testing.assert_allclose(f, F, atol=5e-4)


def test_residual_is_first_order_lag_of_external_torque():
    """With constant τ_ext and no motion, r_k = (1 − a) r_{k−1} + a τ_ext: e^-like convergence."""
    tau_ext, h, gain = np.array([1.0, -2.0, 0.5]), 0.02, 25.0
    r = np.zeros(3)
    beta = np.array([0.1, 0.2, 0.3])
    for k in range(1, 6):
        # momentum unchanged: motor torque balances β and τ_ext
        r = observer_step(r, np.zeros(3), np.zeros(3), -beta - tau_ext, beta, beta, gain, h)
        np.testing.assert_allclose(r, (1 - (1 - gain * h) ** k) * tau_ext)


def test_the_pressing_force_weighs_each_joint_by_how_well_it_is_known():
    J, n = np.array([[0.01, 0.02, 0.03], [0.04, -0.01, 0.02]]), squeeze_axis(Q0)
    r = -J.T @ n * 0.4
    # exact torques: the pressing force, and pinv(Jᵀ)'s along the axis, whatever the weights
    assert axis_force(r, J, n, np.zeros(3)) == pytest.approx(0.4) == -n @ tip_force(r, J)
    assert axis_force(r, J, n, np.array([0.02, 0.001, 0.003])) == pytest.approx(0.4)
    stuck = r + np.array([0.02, 0.0, 0.0])  # friction stuck on the first joint, the others known
    assert abs(-n @ tip_force(stuck, J) - 0.4) > 0.1
    assert axis_force(stuck, J, n, np.array([0.02, 1e-4, 1e-4])) == pytest.approx(0.4, abs=2e-3)


def test_a_stuck_joint_bounds_the_pressing_force_through_its_coefficient():
    model = TorqueModel(gain_drive=(0.8,) * 3, gain_backdrive=(1.2,) * 3, offset=(0.01,) * 3, coulomb=(0.01, 0.03, 0.01))
    bound = stuck_bound([0.11, 0.11, 0.11], [0.0, 0.0, 0.2], model, 0.025)
    # the breakaway allowed for (or a higher Coulomb level), and half the gap of the gains on the reading
    np.testing.assert_allclose(bound, [1.5 * 0.025 + 0.2 * 0.1, 1.5 * 0.03 + 0.2 * 0.1, 0.0])  # breakaway: 1.5x
    J, n = np.array([[0.01, 0.02, 0.03], [0.04, -0.01, 0.02]]), squeeze_axis(Q0)
    spread = np.array([0.02, 1e-3, 1e-3])
    c = axis_coefficients(J, n, spread)
    r = -J.T @ n * 0.4 + np.array([0.015, 0.0, 0.0])  # the stuck joint's friction, within its bound
    assert abs(axis_force(r, J, n, spread) - 0.4) <= abs(c[0]) * 0.015 + 1e-15


def test_a_joint_keeps_its_stuck_band_for_the_observer_lag():
    spread, lagged = residual_spread(np.array([0.02, 0.0, 0.0]), np.zeros(3), np.zeros(3), np.zeros(3), 25.0, 0.01)
    np.testing.assert_allclose(lagged, [0.25 * 0.02, 0, 0])
    np.testing.assert_allclose(spread, lagged)
    for _ in range(3):  # broken free: the band fades as r forgets it
        spread, lagged = residual_spread(np.zeros(3), lagged, np.zeros(3), np.zeros(3), 25.0, 0.01)
    assert lagged[0] == pytest.approx(0.75 ** 3 * 0.25 * 0.02)
    # white noise of the reading through the lag: its steady standard deviation
    spread, _ = residual_spread(np.zeros(3), np.zeros(3), np.zeros(3), np.full(3, 0.01), 25.0, 0.01)
    assert spread[0] == pytest.approx(0.01 * np.sqrt(0.25 / 1.75))


def test_tip_force_is_pseudo_inverse_of_jacobian_transpose():
    J = np.array([[0.01, 0.02, 0.03], [0.04, -0.01, 0.02]])
    F = np.array([0.3, -0.7])
    np.testing.assert_allclose(tip_force(J.T @ F, J), F)
    np.testing.assert_allclose(tip_force(J.T @ F, J), np.linalg.pinv(J.T) @ (J.T @ F))


def test_observer_refuses_unstable_gain():
    with pytest.raises(ValueError, match="observer gain"):
        MomentumObserver(make_finger_plant(X_WH), gain=150.0, period=PERIOD)


def test_observed_force_follows_true_force_in_the_squeeze():
    """In the full diagram the observed pressing force equals the true force passed through the
    observer's own lag, and the true force itself once the finger holds still."""
    result, logs, station = simulate(Scenario(object="orange"))
    observed = -(logs["tip_force"] @ station.squeeze_axis)
    true = logs["true_contact_force"][:, 0]
    lagged = np.zeros_like(true)
    for k in range(1, len(true)):
        lagged[k] = lag_step(lagged[k - 1], true[k], true[k - 1], 25.0, PERIOD)
    # The log at tick k shows the observer's update of tick k−1.
    # Within 0.5 %: the reference lags the true force sampled at the ticks (the force over the plant
    # step after each), not its mean over the tick; measured 0.25 % at most once the force is a tenth
    # of its peak.
    pressed = true[:-1] > 0.1 * true.max()
    np.testing.assert_allclose(observed[1:][pressed], lagged[:-1][pressed], rtol=0.005)
    hold = logs["time"] > 4.5
    np.testing.assert_allclose(observed[hold], true[hold], rtol=1e-3)


def test_the_observer_models_the_motors_actuation_delay():
    """The simulated motors act one plant step after the tick; the observer takes that (the scenario
    records it for offline replay); the torque over a tick is the previous one for that long."""
    from drake_leap.station import make_diagram
    from drake_leap.systems.observer import held_torque

    station = make_diagram(Scenario(object="orange"))
    assert station.scenario.actuation_delay_ms == pytest.approx(2.0)
    np.testing.assert_allclose(held_torque(np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.0, 1.0]), 0.005, 0.02),
                               [0.75, 1.5, 2.5])
    with pytest.raises(ValueError, match="actuation delay must be in"):
        Scenario(object="orange", actuation_delay_ms=25.0).validate()


def test_the_fits_force_is_the_lag_of_the_tick_mean_force_while_the_finger_turns():
    """lagged_tip_force, on a force that J maps into torques which change tick by tick, is exactly the
    first-order lag of that force (pinv(J_kᵀ) r_k, mixing the ticks' Jacobians, is not)."""
    from drake_leap.systems.finger_model import planar_jacobian
    from drake_leap.systems.observer import lagged_tip_force

    gain, n = 25.0, 60
    q = np.column_stack([np.linspace(0.4, 0.9, n), np.linspace(0.5, 0.2, n), np.full(n, 0.4)])
    geometry = Scenario().geometry()
    J = np.array([planar_jacobian(qk, geometry) for qk in q])
    F = np.column_stack([np.linspace(0.0, 1.0, n), np.linspace(0.0, -0.5, n)])
    a, residuals, lagged = gain * PERIOD, np.zeros((n, 3)), np.zeros((n, 2))
    for k in range(1, n):  # the residual of the tick's mean external torque, and the force's own lag
        residuals[k] = (1 - a) * residuals[k - 1] + a * 0.5 * (J[k] + J[k - 1]).T @ (0.5 * (F[k] + F[k - 1]))
        lagged[k] = (1 - a) * lagged[k - 1] + a * 0.5 * (F[k] + F[k - 1])
    np.testing.assert_allclose(lagged_tip_force(residuals, J, gain, PERIOD), lagged, atol=1e-12)
    assert np.max(np.abs(np.array([tip_force(r, j) for r, j in zip(residuals, J)]) - lagged)) > 1e-3


def test_uneven_ticks_integrated_over_their_measured_time_leave_no_bias():
    """A hand's ticks are uneven on a busy computer (late, then back to back). Sampling the moving
    finger at uneven times, the observer fed each tick's measured interval recovers the external
    torque within 1 %; taking every tick to be the period, it is off by the momentum's change times the
    error in time, here ten times as much."""
    builder, plant, model, context = finger_without_controller()
    tau_ext = np.array([0.004, -0.003, 0.001])
    motor = -model.CalcGravityGeneralizedForces(context) - tau_ext + np.array([0.0036, -0.0024, 0.0012])
    builder.Connect(builder.AddSystem(ConstantVectorSource(motor)).get_output_port(), plant.get_actuation_input_port())
    builder.Connect(builder.AddSystem(ConstantVectorSource(tau_ext)).get_output_port(),
                    plant.get_applied_generalized_force_input_port())
    simulator = Simulator(builder.Build())
    plant_context = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    rng = np.random.default_rng(3)
    intervals = PERIOD * rng.choice([0.5, 1.0, 2.0], size=14)  # late ticks and those run to catch up
    times = np.concatenate([[0.0], np.cumsum(intervals)])
    states = []
    for t in times:
        simulator.AdvanceTo(t)
        states.append(plant.GetPositionsAndVelocities(plant_context).copy())

    def observe(measured):
        observer = MomentumObserver(model, gain=1.0 / (2 * PERIOD), period=PERIOD)  # K_O·h ≤ 1 for every tick
        c = observer.CreateDefaultContext()
        observer.GetInputPort("torque_measured").FixValue(c, motor)
        for k, x in enumerate(states):
            observer.GetInputPort("state").FixValue(c, x)
            if measured:
                observer.GetInputPort("reading_interval").FixValue(c, [intervals[k - 1] if k else PERIOD])
            c.SetDiscreteState(observer.EvalUniquePeriodicDiscreteUpdate(c))
        return observer.GetOutputPort("external_torque").Eval(c)

    measured, assumed = (np.linalg.norm(observe(m) - tau_ext) / np.linalg.norm(tau_ext) for m in (True, False))
    assert measured < 0.01 and assumed > 5 * measured  # 0.6 % against 6.2 % (seeded)
