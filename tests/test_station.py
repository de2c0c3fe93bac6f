"""The station composes as a Drake user expects: a finger block of one's own built from Drake
primitives, a press from one's own command source, a plain Simulator, logs from any context, and a
summary that judges a swapped block only against what the block says it holds."""

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import LinearSpringDamper
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, PassThrough, ZeroOrderHold

from drake_leap.scenario import Scenario
from drake_leap.station import make_diagram
from drake_leap.summary import summarize
from drake_leap.systems.finger_model import FingerGeometry, add_finger, forward_kinematics, squeeze_axis
from drake_leap.systems.spring_object import SpringObject
from drake_leap.trials import simulate

SHORT = Scenario(object=None, duration_s=1.5, hold_s=0.2)


def primitive_finger(scenario, stiffness_n_per_m=40.0, feedthrough=False):
    """The contract's block from Drake's own systems: the finger URDF in a discrete plant (SAP), a
    zero-order hold on the command (a motor holding its goal), and a LinearSpringDamper from the
    fingertip to a point beyond it on the squeeze axis: an object of ``stiffness_n_per_m``."""
    q0 = np.asarray(scenario.contact_configuration_rad)
    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(1e-3))
    finger = add_finger(plant, scenario.hand_pose())
    tip = plant.GetFrameByName("fingertip")
    X_WH = scenario.hand_pose()
    geometry_plant = MultibodyPlant(0.0)
    add_finger(geometry_plant, X_WH)
    geometry_plant.Finalize()
    geometry = FingerGeometry.from_plant(geometry_plant)
    far = 0.05  # the anchor 50 mm beyond the contact point: the spring pushes along the squeeze axis
    p_W = X_WH @ np.append(forward_kinematics(q0, geometry) + far * squeeze_axis(q0), 0.0)
    plant.AddForceElement(LinearSpringDamper(tip.body(), tip.GetFixedPoseInBodyFrame().translation(), plant.world_body(),
                                             p_W, far, stiffness_n_per_m, 0.2))
    plant.Finalize()
    plant.SetDefaultPositions(finger, q0)
    hold = builder.AddSystem(PassThrough(3) if feedthrough else ZeroOrderHold(scenario.period, 3))
    builder.Connect(hold.get_output_port(), plant.get_actuation_input_port(finger))
    builder.ExportInput(hold.get_input_port(), "actuation")
    builder.ExportOutput(plant.get_state_output_port(finger), "state")
    builder.ExportOutput(hold.get_output_port(), "torque_measured")
    diagram = builder.Build()
    diagram.set_name("primitive_finger")
    return diagram


def test_a_finger_block_of_drake_primitives_goes_through_make_diagram_simulate_and_summarize():
    block = primitive_finger(SHORT)
    block.target = SpringObject("foam block", 0.04, 50.0)  # what the block says it holds
    summary, logs, station = simulate(SHORT, finger=block)
    assert summary["object"] == "foam block" and summary["true_stiffness_n_per_mm"] == 0.04
    assert abs(summary["error_percent"]) < 5, summary
    # the same station and logs, judged again: the documented summarize
    assert summarize(station, logs, 0.0)["estimated_stiffness_n_per_mm"] == summary["estimated_stiffness_n_per_mm"]
    # a block that tells nothing is judged against nothing
    unknown, _, _ = simulate(SHORT, finger=primitive_finger(SHORT))
    assert unknown["object"] is None and unknown["true_stiffness_n_per_mm"] is None and unknown["error_percent"] is None
    assert unknown["estimated_stiffness_n_per_mm"] == pytest.approx(summary["estimated_stiffness_n_per_mm"])


def test_a_block_that_feeds_its_command_straight_through_is_refused_by_name():
    with pytest.raises(ValueError, match="feeds 'actuation' straight through to 'torque_measured'"):
        make_diagram(SHORT, finger=primitive_finger(SHORT, feedthrough=True))
    builder = DiagramBuilder()
    builder.ExportOutput(builder.AddSystem(ConstantVectorSource(np.zeros(6))).get_output_port(), "state")
    with pytest.raises(ValueError, match="has no input port 'actuation'"):
        make_diagram(SHORT, finger=builder.Build())


def test_the_press_from_a_command_source_of_ones_own_and_logs_from_any_context():
    """``press="input"`` exports the press ports; a plain Simulator needs no priming; logs are read
    from the root context of a larger diagram or from the station's own."""
    scenario = Scenario(object="mango", duration_s=1.0, hold_s=0.2)
    reference = make_diagram(scenario)
    ours = make_diagram(scenario, press="input")
    assert {ours.diagram.get_input_port(i).get_name() for i in range(ours.diagram.num_input_ports())} == {
        "desired_state", "desired_acceleration", "desired_squeeze_speed"}
    # the user's source: here the scenario's own trajectory, held in the outer diagram
    builder = DiagramBuilder()
    station = builder.AddSystem(ours.diagram)
    press = builder.AddSystem(_trajectory_of(scenario))
    for name in ("desired_state", "desired_acceleration", "desired_squeeze_speed"):
        builder.Connect(press.GetOutputPort(name), station.GetInputPort(name))
    outer = builder.Build()
    simulator = Simulator(outer)
    simulator.AdvanceTo(scenario.end_time)
    root = simulator.get_context()
    from_root = ours.logs(root)
    from_own = ours.logs(station.GetMyContextFromRoot(root))
    np.testing.assert_array_equal(from_root["stiffness"], from_own["stiffness"])
    plain = Simulator(reference.diagram)
    plain.AdvanceTo(scenario.end_time)
    np.testing.assert_allclose(reference.logs(plain.get_context())["stiffness"][-1], from_root["stiffness"][-1], rtol=1e-12)
    with pytest.raises(ValueError, match="press must be None, a system or 'input'"):
        make_diagram(scenario, press="joystick")


def _trajectory_of(scenario):
    from drake_leap.systems.trajectory import make_squeeze_trajectory

    q0 = np.asarray(scenario.contact_configuration_rad)
    return make_squeeze_trajectory(contact_configuration=q0, depth=scenario.depth_mm * 1e-3, duration=scenario.duration_s,
                                   hold=scenario.hold_s, geometry=scenario.geometry(), knot_period=scenario.period,
                                   protocol=scenario.press_protocol, cycles=scenario.press_cycles)
