"""Each system's contract: port names and sizes, state, and its arithmetic through FixValue."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.tree import BodyIndex

from conftest import ports
from drake_leap.systems.controller import make_controller
from drake_leap.systems.estimator import EstimatorSettings, StiffnessEstimator
from drake_leap.systems.finger_model import FingerGeometry, hand_pose, make_finger_plant, squeeze_axis
from drake_leap.systems.simulated_finger import make_simulated_finger, prime_hold
from drake_leap.systems.observer import MomentumObserver
from drake_leap.scenario import Scenario
from drake_leap.station import make_diagram
from drake_leap.systems.spring_object import SpringContact, spring_force, stable_plant_step
from drake_leap.systems.trajectory import make_squeeze_trajectory

Q0 = np.array(Scenario().contact_configuration_rad)
X_WH = hand_pose(squeeze_axis(Q0))


@pytest.fixture(scope="module")
def plant():
    return make_finger_plant(X_WH)


@pytest.fixture(scope="module")
def geometry(plant):
    return FingerGeometry.from_plant(plant)


def test_simulated_finger_ports_follow_the_swap_contract():
    finger, plant = make_simulated_finger(X_WH=X_WH, contact_configuration=Q0, stiffness=34.0, diameter=0.046, period=0.02)
    inputs, outputs = ports(finger)
    assert inputs == {"actuation": 3}
    assert outputs == {"state": 6, "torque_measured": 3, "true_contact_force": 1, "true_deformation": 1}
    drawable, _ = make_simulated_finger(X_WH=X_WH, contact_configuration=Q0, stiffness=34.0, diameter=0.046, period=0.02,
                                        drawable=True)
    assert ports(drawable)[1] == outputs | {"query_object": 0}
    context = finger.CreateDefaultContext()
    np.testing.assert_allclose(finger.GetOutputPort("state").Eval(context), np.concatenate([Q0, np.zeros(3)]))
    # torque_measured is the applied torque: the command held at the tick, after saturation
    finger.GetInputPort("actuation").FixValue(context, [0.1, 2.0, -3.0])
    np.testing.assert_allclose(finger.GetOutputPort("torque_measured").Eval(context), 0.0)
    prime_hold(finger, context)
    np.testing.assert_allclose(finger.GetOutputPort("torque_measured").Eval(context), [0.1, 0.52, -0.52])
    assert finger.GetOutputPort("true_deformation").Eval(context)[0] == pytest.approx(0, abs=1e-12)


def test_a_recorded_finger_plays_its_rows_back_through_the_contracts_ports():
    from drake_leap.systems.recorded_finger import RecordedFinger

    state, torque = np.arange(18.0).reshape(3, 6), -np.arange(9.0).reshape(3, 3)
    finger = RecordedFinger(state, torque, period=0.02)
    assert ports(finger) == ({"actuation": 3}, {"state": 6, "torque_measured": 3}) and finger.end_time == 0.04
    context = finger.CreateDefaultContext()
    for t, row in ((0.0, 0), (0.02, 1), (0.04 - 1e-9, 2), (1.0, 2)):  # the tick's row; after the last, the last
        context.SetTime(t)
        np.testing.assert_array_equal(finger.GetOutputPort("state").Eval(context), state[row])
        np.testing.assert_array_equal(finger.GetOutputPort("torque_measured").Eval(context), torque[row])
    with pytest.raises(ValueError, match="a recording needs rows of 6 states and 3 torques"):
        RecordedFinger(state[:, :5], torque, period=0.02)


def test_spring_contact_is_unilateral():
    n_W = np.array([0.0, 0.0, -1.0])
    spring = SpringContact(stiffness=100.0, body_index=BodyIndex(1), p_BTip=np.zeros(3), p_WContact=np.zeros(3), squeeze_axis_W=n_W)
    assert ports(spring) == ({"body_poses": 0, "body_spatial_velocities": 0}, {"spatial_force": 0, "contact_force": 1, "deformation": 1})
    context = spring.CreateDefaultContext()
    spring.GetInputPort("body_spatial_velocities").FixValue(context, [SpatialVelocity(), SpatialVelocity()])
    for z, expected in ((-0.004, 0.4), (0.003, 0.0)):
        spring.GetInputPort("body_poses").FixValue(context, [RigidTransform(), RigidTransform([0, 0, z])])
        assert spring.GetOutputPort("deformation").Eval(context)[0] == pytest.approx(-z)
        assert spring.GetOutputPort("contact_force").Eval(context)[0] == pytest.approx(expected)
        (force,) = spring.GetOutputPort("spatial_force").Eval(context)
        np.testing.assert_allclose(force.F_Bq_W.translational(), -expected * n_W)
        assert int(force.body_index) == 1
    assert spring_force(10.0, -1.0) == 0.0 and spring_force(10.0, 0.5) == 5.0


def test_object_damping_pushes_while_pressed_and_never_pulls():
    n_W = np.array([0.0, 0.0, -1.0])
    spring = SpringContact(stiffness=100.0, damping=2.0, body_index=BodyIndex(1), p_BTip=np.zeros(3),
                           p_WContact=np.zeros(3), squeeze_axis_W=n_W)
    context = spring.CreateDefaultContext()
    spring.GetInputPort("body_poses").FixValue(context, [RigidTransform(), RigidTransform([0, 0, -0.004])])
    for vz, expected in ((-0.1, 0.4 + 0.2), (0.1, 0.4 - 0.2), (1.0, 0.0)):  # pressing, releasing, leaving fast
        velocities = [SpatialVelocity(), SpatialVelocity(np.zeros(3), np.array([0, 0, vz]))]
        spring.GetInputPort("body_spatial_velocities").FixValue(context, velocities)
        assert spring.GetOutputPort("contact_force").Eval(context)[0] == pytest.approx(expected)


def test_plant_step_divides_the_period_and_shrinks_for_stiff_objects():
    assert stable_plant_step(34.0, 0.17, 0.033, 0.02, 2e-3) == pytest.approx(2e-3)
    step = stable_plant_step(1e5, 114.0, 0.033, 0.02, 2e-3)
    assert step * np.sqrt(1e5 / 0.033) <= 0.3 and step * 114.0 / 0.033 <= 0.5
    assert 0.02 / step == pytest.approx(round(0.02 / step))


def test_trajectory_ports(geometry):
    trajectory = make_squeeze_trajectory(contact_configuration=Q0, depth=0.005, duration=4.0, hold=1.0,
                                         geometry=geometry, knot_period=0.02)
    assert ports(trajectory) == ({}, {"desired_state": 6, "desired_acceleration": 3, "desired_squeeze_speed": 1})
    context = trajectory.CreateDefaultContext()
    np.testing.assert_allclose(trajectory.GetOutputPort("desired_state").Eval(context), np.concatenate([Q0, np.zeros(3)]), atol=1e-12)


def test_controller_ports_and_feedback_linearisation(plant):
    controller = make_controller(plant, kp=900.0, kd=60.0, compensation=True, effort=np.full(3, 0.52), period=0.02,
                                 delay=0.0)
    assert ports(controller) == (
        {"state": 6, "desired_state": 6, "desired_acceleration": 3, "external_torque": 3}, {"actuation": 3})
    context = controller.CreateDefaultContext()
    x = np.concatenate([Q0, [0.1, -0.2, 0.3]])
    xd = np.concatenate([Q0 + 0.01, np.zeros(3)])
    ad = np.array([1.0, -2.0, 0.5])
    tau_ext = np.array([0.01, -0.02, 0.005])
    for name, value in (("state", x), ("desired_state", xd), ("desired_acceleration", ad), ("external_torque", tau_ext)):
        controller.GetInputPort(name).FixValue(context, value)
    # Expected: M (a_d + kp e + kd ė) + C v − τ_g − τ_ext (eq. 8-9)
    pc = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(pc, x)
    a = ad + 900.0 * (xd[:3] - x[:3]) + 60.0 * (xd[3:] - x[3:])
    expected = plant.CalcMassMatrix(pc) @ a + plant.CalcBiasTerm(pc) - plant.CalcGravityGeneralizedForces(pc) - tau_ext
    np.testing.assert_allclose(controller.GetOutputPort("actuation").Eval(context), np.clip(expected, -0.52, 0.52), rtol=1e-9)


def test_the_controller_acts_on_the_state_predicted_for_when_its_command_arrives(plant):
    # Read δ before the command acts, the joints meanwhile at the acceleration the last tick commanded.
    kp, kd, delay = 900.0, 60.0, 0.008
    controller = make_controller(plant, kp=kp, kd=kd, compensation=False, effort=np.full(3, 10.0), period=0.02, delay=delay)
    context = controller.CreateDefaultContext()
    x, xd, ad = np.concatenate([Q0, [0.1, -0.2, 0.3]]), np.concatenate([Q0 + 0.01, np.zeros(3)]), np.array([1.0, -2.0, 0.5])
    for name, value in (("state", x), ("desired_state", xd), ("desired_acceleration", ad), ("external_torque", np.zeros(3))):
        controller.GetInputPort(name).FixValue(context, value)
    prediction = controller.GetSubsystemByName("state_prediction")
    own = prediction.GetMyMutableContextFromRoot(context)
    held = np.array([3.0, -1.0, 2.0])
    own.SetDiscreteState(held)
    q = x[:3] + delay * x[3:] + 0.5 * delay**2 * held
    v = x[3:] + delay * held
    a = ad + kp * (xd[:3] - q) + kd * (xd[3:] - v)
    pc = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(pc, np.concatenate([q, v]))
    expected = plant.CalcMassMatrix(pc) @ a + plant.CalcBiasTerm(pc) - plant.CalcGravityGeneralizedForces(pc)
    np.testing.assert_allclose(controller.GetOutputPort("actuation").Eval(context), expected, rtol=1e-9)
    # the tick keeps the acceleration it commanded, for the next tick's prediction
    np.testing.assert_allclose(prediction.EvalUniquePeriodicDiscreteUpdate(own).get_vector().get_value(), a, rtol=1e-12)


def test_observer_ports_and_state(plant):
    observer = MomentumObserver(plant, gain=25.0, period=0.02)
    outputs = {"external_torque": 3, "tip_force": 2, "external_torque_uncertainty": 3}
    # reading_interval: optional, the measured time since the last reading where a finger block gives one
    assert ports(observer) == ({"state": 6, "torque_measured": 3, "reading_interval": 1}, outputs)
    context = observer.CreateDefaultContext()
    assert context.num_discrete_state_groups() == 6 and context.num_continuous_states() == 0
    along = MomentumObserver(plant, gain=25.0, period=0.02, squeeze_axis=squeeze_axis(Q0))
    assert ports(along)[1] == {**outputs, "pressing_force": 1, "pressing_force_bound": 1}


def test_estimator_ports_and_state(geometry):
    estimator = StiffnessEstimator(contact_configuration=Q0, geometry=geometry, settings=EstimatorSettings(0.5, 25.0, 0.02))
    assert ports(estimator) == ({"state": 6, "tip_force": 2, "reading_interval": 1}, {"stiffness": 1, "covariance": 1, "deformation": 1,
                                                              "stiffness_standard_error": 1, "stiffness_interval": 2})
    context = estimator.CreateDefaultContext()
    assert context.num_discrete_state_groups() == 7 and context.num_continuous_states() == 0
    assert estimator.GetOutputPort("stiffness_standard_error").Eval(context)[0] == np.inf


def test_station_exports_estimation_and_cheat_ports():
    station = make_diagram(Scenario(object="lemon"))
    _, outputs = ports(station.diagram)
    assert outputs == {"state": 6, "torque_measured": 3, "true_contact_force": 1, "true_deformation": 1,
                       "external_torque": 3, "tip_force": 2, "stiffness": 1, "covariance": 1, "deformation": 1,
                       "stiffness_standard_error": 1, "stiffness_interval": 2, "press_phase": 1}
    assert station.diagram.num_input_ports() == 0
    assert station.target.stiffness == pytest.approx(79.0)


def test_station_takes_another_finger_block():
    """The finger block is swappable: any block with the contract's ports wires in (here a second
    simulated finger built by hand, without its cheat ports being required)."""
    scenario = Scenario(object="potato")
    block, _ = make_simulated_finger(X_WH=scenario.hand_pose(), contact_configuration=Q0, stiffness=119.0, diameter=0.037, period=0.02)
    block.set_name("my_finger")
    station = make_diagram(scenario, finger=block)
    assert station.diagram.GetSubsystemByName("my_finger") is block
