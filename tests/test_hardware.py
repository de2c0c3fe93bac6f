"""The hardware finger block and its bus, through the real dynamixel_sdk against the XL330 emulator.

Every bus test runs the SDK over the emulator's pty in lock-step mode (physics advances once per
packet that writes Goal Current). A Goal Current sync write has no reply, so the emulator may apply
it a moment after the SDK returns: checks of its effect poll (``eventually``).
"""

import math
import os
import time

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain

from conftest import ports, sdk_latency
from drake_leap.emulator import HW_ERROR_OVERLOAD, MotorChainEmulator
from drake_leap.systems.finger_model import hand_pose, squeeze_axis
from drake_leap.systems.simulated_finger import make_simulated_finger
from drake_leap.hardware import (
    RAD_PER_COUNT, VELOCITY_UNIT_RAD_S, DynamixelBus, HardwareConfig, HardwareFault, HardwareFinger, counts_to_model, current_to_torque, load_hardware_config, model_to_counts, model_to_velocity, torque_to_current, velocity_to_model,
)
from drake_leap.scenario import Scenario
from drake_leap.station import make_diagram

PRESSING = [1, 2, 3]
HELD = [0, 12, 13, 14, 15]
ALL_IDS = PRESSING + HELD
PERIOD = 0.02
KT = 0.354
CONTRACT = ({"actuation": 3}, {"state": 6, "torque_measured": 3})
SHORT_LATENCY_MS = 20  # where a timeout is expected (the retries also absorb unlucky scheduling)
pytestmark = pytest.mark.usefixtures("patient_sdk")


def short_timeouts():
    return sdk_latency(SHORT_LATENCY_MS)


@pytest.fixture
def emu():
    with MotorChainEmulator(ALL_IDS) as emulator:
        yield emulator


def config_for(emu, **overrides):
    return HardwareConfig(port=emu.port_path, **overrides)


def eventually(predicate, timeout=2.0):
    """Polls until ``predicate()`` holds (the emulator applies a sync write asynchronously)."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.002)
    return True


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


def torques_enabled(emu, ids):
    return {i: emu.motors[i].torque_enabled for i in ids}


# --- Config -------------------------------------------------------------------------------------


def test_config_loads_from_yaml_with_defaults(tmp_path):
    path = tmp_path / "hand.yaml"
    path.write_text("port: /dev/ttyUSB3\nsigns: [1, -1, 1]\nhold_positions_rad: [3.1, 3.2, 3.3, 3.4, 3.5]\n"
                    "current_limit_ma: 300\n")
    config = load_hardware_config(path)
    assert config.port == "/dev/ttyUSB3" and config.signs == [1.0, -1.0, 1.0]
    assert config.hold_positions_rad == [3.1, 3.2, 3.3, 3.4, 3.5] and config.current_limit_ma == 300.0
    assert config.pressing_ids == [1, 2, 3] and config.held_ids == [0, 12, 13, 14, 15]
    assert config.zero_offsets_rad == [math.pi] * 3 and config.baud_rate == 4_000_000
    empty = tmp_path / "empty.yaml"
    empty.write_text("# all defaults\n")
    assert load_hardware_config(empty) == HardwareConfig()


@pytest.mark.parametrize("text, key", [
    ("bogus: 1", "bogus"),
    ("signs: [1, 2, 1]", "signs"),
    ("signs: [1, 1]", "signs"),
    ("zero_offsets_rad: [1.0]", "zero_offsets_rad"),
    ("pressing_ids: [1, 2, 300]", "pressing_ids"),
    ("pressing_ids: [1, 2]", "pressing_ids"),
    ("held_ids: [0, 3]", "motor ID 3 appears more than once"),
    ("hold_positions_rad: [1.0]", "hold_positions_rad"),
    ("baud_rate: 1234", "baud_rate"),
    ("current_limit_ma: 2000", "current_limit_ma"),
    ("held_current_limit_ma: 0", "held_current_limit_ma"),
    ("torque_constant_nm_per_a: -0.1", "torque_constant_nm_per_a"),
    ("retries: -1", "retries"),
    ("retries: 1.5", "retries"),
])
def test_config_errors_name_the_file_and_key(tmp_path, text, key):
    path = tmp_path / "hand.yaml"
    path.write_text(text + "\n")
    with pytest.raises(ValueError, match=f"^hardware config {path}: ") as info:
        load_hardware_config(path)
    assert key in str(info.value) and "\n" not in str(info.value)


def test_config_file_must_exist(tmp_path):
    with pytest.raises(ValueError, match="hardware config .*missing.yaml: No such file"):
        load_hardware_config(tmp_path / "missing.yaml")


# --- Conversions --------------------------------------------------------------------------------


def test_leap_convention_motor_pi_is_model_zero():
    assert counts_to_model(2048, 1.0, math.pi) == 0.0
    assert model_to_counts(0.0, 1.0, math.pi) == 2048
    assert counts_to_model(2048 + 1024, 1.0, math.pi) == pytest.approx(math.pi / 2)  # curling closes
    assert counts_to_model(2048 + 1024, -1.0, math.pi) == pytest.approx(-math.pi / 2)
    assert RAD_PER_COUNT == 2 * math.pi / 4096


@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("offset", [math.pi, 1.234])
def test_conversions_round_trip(sign, offset):
    for counts in range(-5000, 9000, 7):
        assert model_to_counts(counts_to_model(counts, sign, offset), sign, offset) == counts
    for units in range(-2047, 2048):
        assert model_to_velocity(velocity_to_model(units, sign), sign) == units
    for ma in range(-350, 351):
        assert torque_to_current(current_to_torque(ma, sign, KT), sign, KT, 350.0) == ma


def test_conversion_units_and_clamp():
    assert velocity_to_model(1, 1.0) == pytest.approx(0.229 * 2 * math.pi / 60) == VELOCITY_UNIT_RAD_S
    assert current_to_torque(1000, 1.0, KT) == pytest.approx(KT)
    assert current_to_torque(1000, -1.0, KT) == pytest.approx(-KT)
    assert torque_to_current(0.1, 1.0, KT, 350.0) == 282  # 0.1 / 0.354 A
    assert torque_to_current(0.1, -1.0, KT, 350.0) == -282
    assert torque_to_current(10.0, 1.0, KT, 350.0) == 350
    assert torque_to_current(-10.0, 1.0, KT, 350.0) == -350
    assert torque_to_current(10.0, 1.0, KT, 350.7) == 350  # never beyond the limit
    with pytest.raises(ValueError, match="not finite"):
        torque_to_current(float("nan"), 1.0, KT, 350.0)


# --- Start-up -----------------------------------------------------------------------------------


def test_open_configures_the_motors_and_close_switches_them_off(emu):
    emu.motors[13].present_position = 1500  # held motors hold where they are
    emu.motors[1].goal_current = 100  # a previous session's command must not survive start-up
    bus = DynamixelBus(config_for(emu, held_current_limit_ma=200.0))
    with bus:
        for i in PRESSING:  # in current control, their torque off until the first command
            m = emu.motors[i]
            assert (m.operating_mode, m.goal_current, m.torque_enabled) == (0, 0, False)
        bus.write_torques([0.0, 0.0, 0.0])
        assert all(emu.motors[i].torque_enabled for i in PRESSING)
        for i in HELD:
            m = emu.motors[i]
            assert (m.operating_mode, m.goal_current, m.torque_enabled) == (5, 200, True)
            assert m.goal_position == m.present_position
        assert emu.motors[13].goal_position == 1500
        assert bus.is_open
    assert not bus.is_open and not bus.port_handler.is_open
    assert not any(torques_enabled(emu, ALL_IDS).values())
    bus.close()  # idempotent


def test_open_holds_the_configured_positions(emu):
    hold = [math.pi, math.pi / 2, 4.0, 2.5, -1.0]
    with DynamixelBus(config_for(emu, hold_positions_rad=hold)):
        assert [emu.motors[i].goal_position for i in HELD] == [round(a / RAD_PER_COUNT) for a in hold]


def refused(emu, match, config=None):
    """Opening is refused with a one-line HardwareFault; nothing is left on or busy."""
    bus = DynamixelBus(config or config_for(emu))
    with pytest.raises(HardwareFault, match=match) as info:
        with bus:
            pytest.fail("opened")
    assert "\n" not in str(info.value)
    assert not bus.is_open and not bus.port_handler.is_using
    if emu is not None:
        assert not any(torques_enabled(emu, emu.motors).values())
    return str(info.value)


def test_a_missing_motor_is_refused_by_id():
    with MotorChainEmulator([i for i in ALL_IDS if i != 13]) as emu, short_timeouts():
        refused(emu, r"^motor 13: no reply to ping", HardwareConfig(port=emu.port_path))


def test_a_wrong_model_is_refused_by_id(emu):
    emu.motors[2].set(0, 2, 1190)  # an XL330-M077
    refused(emu, r"^motor 2: model number 1190, expected 1200 \(XL330-M288-T\)$")


def test_a_motor_with_a_hardware_error_is_refused(emu):
    emu.set_hardware_error(14, HW_ERROR_OVERLOAD)
    refused(emu, r"^motor 14: hardware error: overload \(reboot the motor to clear it\)$")


def test_a_current_limit_below_the_config_is_refused(emu):
    emu.motors[2].current_limit = 300  # Goal Current above it would be refused silently
    refused(emu, r"^motor 2: its Current Limit register is 300 mA, below current_limit_ma 350$")


def test_a_path_that_does_not_exist_is_refused():
    config = HardwareConfig(port="/dev/no-such-u2d2")
    message = refused(None, r"^port /dev/no-such-u2d2: cannot open \(No such file or directory\)$", config)
    assert message.count(":") == 1


def test_a_file_that_is_not_a_serial_port_is_refused(tmp_path):
    path = tmp_path / "not_a_tty"
    path.write_text("")
    refused(None, rf"^port {path}: cannot open \(not a serial port", HardwareConfig(port=str(path)))


def test_a_pty_with_nothing_behind_it_is_refused():
    master, slave = os.openpty()
    try:
        with short_timeouts():
            refused(None, rf"^port {os.ttyname(slave)}: no Dynamixel motor answers at 4000000 baud",
                    HardwareConfig(port=os.ttyname(slave)))
    finally:
        os.close(master)
        os.close(slave)


# --- Reading and writing ------------------------------------------------------------------------


def test_read_state_converts_to_model_units(emu):
    signs, offsets = [1.0, -1.0, 1.0], [math.pi, math.pi, 3.0]
    with DynamixelBus(config_for(emu, signs=signs, zero_offsets_rad=offsets)) as bus:
        for i, (position, velocity, current) in zip(PRESSING, [(2048 + 512, 10, 100), (2048 - 256, -20, -50),
                                                               (3000, 0, 17)]):
            m = emu.motors[i]
            m.present_position, m.present_velocity, m.present_current = position, velocity, current
        state, torque = bus.read_state()
        np.testing.assert_allclose(state[:3], [math.pi / 4, math.pi / 8, 3000 * 2 * math.pi / 4096 - 3.0], rtol=1e-12)
        np.testing.assert_allclose(state[3:], np.array([10, 20, 0]) * 0.229 * 2 * math.pi / 60, rtol=1e-12)
        np.testing.assert_allclose(torque, np.array([0.100, 0.050, 0.017]) * KT, rtol=1e-12)
        assert not bus.port_handler.is_using


def test_write_torques_converts_and_clamps(emu):
    with DynamixelBus(config_for(emu, signs=[1.0, -1.0, 1.0])) as bus:
        for torques, expected in (([0.1, 0.1, 1.0], [282, -282, 350]), ([-1.0, -1.0, -0.05], [-350, 350, -141])):
            written = bus.write_torques(torques)
            assert list(written) == expected
            assert eventually(lambda: [emu.motors[i].goal_current for i in PRESSING] == expected)
        with pytest.raises(ValueError, match="not finite"):
            bus.write_torques([0.0, float("nan"), 0.0])
        bus.read_state()  # a round trip: any write would have been applied by now
        assert [emu.motors[i].goal_current for i in PRESSING] == expected
        assert all(emu.motors[i].goal_current == 350 for i in HELD)  # the held caps are untouched


# --- The Drake block ----------------------------------------------------------------------------


def test_hardware_block_has_exactly_the_simulated_blocks_contract_ports():
    q0 = np.array(Scenario().contact_configuration_rad)
    sim_finger, _ = make_simulated_finger(X_WH=hand_pose(squeeze_axis(q0)), contact_configuration=q0,
                                          stiffness=34.0, diameter=0.046, period=PERIOD)
    sim_inputs, sim_outputs = ports(sim_finger)
    contract = ({k: sim_inputs[k] for k in CONTRACT[0]}, {k: sim_outputs[k] for k in CONTRACT[1]})
    assert contract == CONTRACT
    finger = HardwareFinger(DynamixelBus(HardwareConfig()), PERIOD)  # built without I/O
    assert ports(finger) == contract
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
        # held at the open pose, far from the contact configuration: the controller saturates
        assert all(0 < abs(emu.motors[i].goal_current) <= 350 for i in PRESSING)
        logs = station.logs(simulator.get_context())
        np.testing.assert_allclose(logs["state"], 0.0)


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
