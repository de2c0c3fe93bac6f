"""The hardware finger block on the emulated chain: its contract ports, each tick's read then write,
the scenario diagram on it, and faults stopping the run with torque off."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain

from conftest import ports
from drake_leap.emulator import HW_ERROR_OVERLOAD, MotorChainEmulator
from drake_leap.hardware.bus import DynamixelBus, HardwareFault
from drake_leap.hardware.config import HardwareConfig
from drake_leap.hardware.finger import HardwareFinger
from drake_leap.hardware.units import RAD_PER_COUNT, counts_to_model, current_to_torque, velocity_to_model
from drake_leap.scenario import Scenario
from drake_leap.station import make_diagram
from drake_leap.systems.finger_model import hand_pose, squeeze_axis
from drake_leap.systems.simulated_finger import make_simulated_finger
from hardware_helpers import (  # noqa: F401 (emu: a fixture)
    ALL_IDS, KT, PRESSING, config_for, emu, eventually, short_timeouts, torques_enabled,
)

PERIOD = 0.02
CONTRACT = ({"actuation": 3}, {"state": 6, "torque_measured": 3})
pytestmark = pytest.mark.usefixtures("patient_sdk")


def finger_simulator(bus, command):
    """A HardwareFinger whose actuation comes from ``command`` (a system with one input, the finger's
    state, or a source); returns (simulator, finger)."""
    builder = DiagramBuilder()
    finger = builder.AddSystem(HardwareFinger(bus, PERIOD))
    command = builder.AddSystem(command)
    if command.num_input_ports():
        builder.Connect(finger.GetOutputPort("state"), command.get_input_port())
    builder.Connect(command.get_output_port(), finger.GetInputPort("actuation"))
    return Simulator(builder.Build()), finger



# --- The Drake block ----------------------------------------------------------------------------


def test_hardware_block_has_exactly_the_simulated_blocks_contract_ports():
    q0 = np.array(Scenario().contact_configuration_rad)
    sim_finger, _ = make_simulated_finger(X_WH=hand_pose(squeeze_axis(q0)), contact_configuration=q0,
                                          stiffness=34.0, diameter=0.046, period=PERIOD)
    sim_inputs, sim_outputs = ports(sim_finger)
    contract = ({k: sim_inputs[k] for k in CONTRACT[0]}, {k: sim_outputs[k] for k in CONTRACT[1]})
    assert contract == CONTRACT
    finger = HardwareFinger(DynamixelBus(HardwareConfig()), PERIOD)  # built without I/O
    inputs, outputs = ports(finger)
    # the contract exactly, plus its own diagnostic (as simulation adds its truth) and the measured
    # time between readings, which the observer and estimators take where a block offers it
    assert (inputs, {k: v for k, v in outputs.items() if k not in ("lateness", "reading_interval")}) == contract
    assert outputs["lateness"] == outputs["reading_interval"] == 1
    assert finger.get_name() == "hardware_finger"
    assert not finger.HasAnyDirectFeedthrough()  # state output ports: no algebraic loop
    # and it wires into the one factory in place of the simulated block
    station = make_diagram(Scenario(), finger=finger)
    assert station.diagram.GetSubsystemByName("hardware_finger") is finger


def ramp(motors, dt):
    """Test physics: each step moves a powered pressing motor 10 counts at 5 units and draws the goal current."""
    del dt
    for i in PRESSING:
        m = motors[i]
        if m.torque_enabled:
            m.present_position += 10
            m.present_velocity = 5
            m.present_current = m.goal_current


def test_each_tick_reads_the_motors_then_writes_the_command_computed_from_that_read():
    """With actuation = g·q and g = 1 mA per count of deflection from the open pose, the Goal Current
    written at a tick equals the deflection read at that same tick (not the previous one)."""
    signs = [1.0, -1.0, 1.0]
    gain = KT * 1e-3 / RAD_PER_COUNT  # N·m/rad: 1 mA per count
    feedback = MatrixGain(np.hstack([gain * np.eye(3), np.zeros((3, 3))]))
    start = [2048, 2148, 1948]
    with MotorChainEmulator(ALL_IDS, physics=ramp) as emu:
        for i, counts in zip(PRESSING, start):
            emu.motors[i].present_position = counts
        with DynamixelBus(config_for(emu, signs=signs)) as bus:
            simulator, finger = finger_simulator(bus, feedback)
            context = finger.GetMyContextFromRoot(simulator.get_context())
            simulator.Initialize()  # outputs are valid at t = 0: read once
            np.testing.assert_allclose(finger.GetOutputPort("state").Eval(context)[:3],
                                       [counts_to_model(c, s, math.pi) for c, s in zip(start, signs)])
            ticks0 = emu.ticks
            simulator.AdvanceTo(0.09)  # ticks at 0, 0.02, ..., 0.08
            n = 5
            assert eventually(lambda: emu.ticks - ticks0 == n)
            last_read = np.array(start) + 10 * (n - 1)  # counts at the last tick's read
            expected_ma = last_read - 2048  # whatever the sign: it cancels between read and write
            np.testing.assert_array_equal(finger.current_written(context), expected_ma)
            assert [emu.motors[i].goal_current for i in PRESSING] == list(expected_ma)
            state = finger.GetOutputPort("state").Eval(context)
            np.testing.assert_allclose(state[:3], [counts_to_model(c, s, math.pi) for c, s in zip(last_read, signs)])
            np.testing.assert_allclose(state[3:], [velocity_to_model(5, s) for s in signs])
            # the current read at the last tick is the one written at the tick before
            previous_ma = expected_ma - 10
            np.testing.assert_allclose(finger.GetOutputPort("torque_measured").Eval(context),
                                       [current_to_torque(ma, s, KT) for ma, s in zip(previous_ma, signs)])


def test_a_constant_command_is_written_every_tick(emu):
    with DynamixelBus(config_for(emu)) as bus:
        simulator, _ = finger_simulator(bus, ConstantVectorSource([0.05, 0.0, -10.0]))
        ticks0 = emu.ticks
        simulator.AdvanceTo(0.19)
        assert eventually(lambda: emu.ticks - ticks0 == 10)
        assert [emu.motors[i].goal_current for i in PRESSING] == [141, 0, -350]


def test_the_scenario_diagram_runs_on_the_emulated_hand(emu):
    scenario = Scenario()
    with DynamixelBus(config_for(emu)) as bus:
        station = make_diagram(scenario, finger=HardwareFinger(bus, scenario.period))
        simulator = Simulator(station.diagram)
        ticks0 = emu.ticks
        simulator.AdvanceTo(0.09)
        assert eventually(lambda: emu.ticks - ticks0 == 5)
        assert all(abs(emu.motors[i].goal_current) <= 350 for i in PRESSING)
        logs = station.logs(simulator.get_context())
        np.testing.assert_allclose(logs["state"], 0.0)
        # This emulator has no physics: held at the open pose, far from the contact configuration, the
        # finger does not move, so the observer reads the (saturated) command as an external force, and
        # through the straight finger's near-singular Jacobian an enormous one: the governor holds.
        assert logs["press_phase"][-1, 0] == 1.0


# --- Faults -------------------------------------------------------------------------------------


@pytest.mark.parametrize("fault", ["drop", "corrupt"])
def test_a_lost_or_corrupt_reply_is_retried_within_the_tick(emu, fault):
    with short_timeouts(), DynamixelBus(config_for(emu)) as bus:
        simulator, _ = finger_simulator(bus, ConstantVectorSource([0.05, 0.0, -0.05]))
        ticks0 = emu.ticks
        simulator.AdvanceTo(0.05)
        if fault == "drop":
            emu.drop_next_replies(1)
        else:
            emu.corrupt_next_replies(1)
        simulator.AdvanceTo(0.15)  # ticks at 0, ..., 0.14: the run goes on
        assert eventually(lambda: emu.ticks - ticks0 == 8)
        assert not bus.port_handler.is_using
        assert [emu.motors[i].goal_current for i in PRESSING] == [141, 0, -141]


FAULTS = {
    "silent pressing motor": (lambda emu: emu.silence(2), r"^motor 2: no reply \(persistent\)$", {2}),
    "silent held motor": (lambda emu: emu.silence(13), r"^motor 13: no reply \(persistent\)$", {13}),
    "overload": (lambda emu: emu.set_hardware_error(3, HW_ERROR_OVERLOAD), r"^motor 3: hardware error: overload$", set()),
    "port vanishes": (lambda emu: emu.vanish(), r"^port /dev/pts/\d+: gone \(", set(ALL_IDS)),
}


@pytest.mark.parametrize("fault", list(FAULTS))
def test_a_persistent_fault_stops_the_run_within_one_tick_and_torque_goes_off(emu, fault):
    inject, match, unreachable = FAULTS[fault]
    with short_timeouts(), DynamixelBus(config_for(emu)) as bus:
        simulator, _ = finger_simulator(bus, ConstantVectorSource([0.05, 0.0, -0.05]))
        simulator.AdvanceTo(0.05)  # ticks at 0, 0.02, 0.04
        bus.read_state()  # a round trip: the last tick's write has been applied
        ticks = emu.ticks
        inject(emu)
        with pytest.raises(HardwareFault, match=match) as info:
            simulator.AdvanceTo(1.0)
        assert "\n" not in str(info.value)
        assert simulator.get_context().get_time() == pytest.approx(0.06)  # the next tick
        assert not bus.port_handler.is_using
    assert not bus.is_open
    assert emu.ticks == ticks  # no command after the fault
    answering = [i for i in ALL_IDS if i not in unreachable]
    assert not any(torques_enabled(emu, answering).values())


def test_a_fault_or_ctrl_c_raised_in_the_run_leaves_through_the_with_and_turns_torque_off(emu):
    class CtrlC(LeafSystem):
        """Raises KeyboardInterrupt at t = 0.04, as Ctrl-C does inside a Drake callback."""

        def __init__(self):
            super().__init__()
            self.DeclarePeriodicPublishEvent(PERIOD, 0.0, self._publish)

        def _publish(self, context):
            if context.get_time() >= 0.039:
                raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        with DynamixelBus(config_for(emu)) as bus:
            builder = DiagramBuilder()
            finger = builder.AddSystem(HardwareFinger(bus, PERIOD))
            source = builder.AddSystem(ConstantVectorSource([0.05, 0.0, -0.05]))
            builder.Connect(source.get_output_port(), finger.GetInputPort("actuation"))
            builder.AddSystem(CtrlC())
            simulator = Simulator(builder.Build())
            simulator.AdvanceTo(1.0)
    assert simulator.get_context().get_time() == pytest.approx(0.04)
    assert not bus.is_open and not bus.port_handler.is_using
    assert not any(torques_enabled(emu, ALL_IDS).values())


@pytest.mark.parametrize("paced, read_time, delay", [(True, 0.005, 0.005), (True, 0.05, PERIOD), (False, 0.005, 0.0),
                                                     (True, None, 0.0)])
def test_the_observer_is_told_a_command_acts_a_timed_read_after_its_reading(paced, read_time, delay):
    """Replies held by a slow USB adapter: the motors answer at the request, the command decided from
    that reading goes out after the reply, so the observer takes the torque measured a tick earlier
    as held for the read's time (``MomentumObserver``'s actuation delay); a lock-step bus has none."""
    from types import SimpleNamespace

    from drake_leap.station import with_actuation_delay

    finger = HardwareFinger(SimpleNamespace(paced=paced, read_time_s=read_time), PERIOD)
    assert finger.actuation_delay_s == pytest.approx(delay)
    scenario = with_actuation_delay(Scenario(rate_hz=50.0, kp=900.0, kd=60.0), finger)
    assert scenario.actuation_delay_ms == pytest.approx(1e3 * delay)
