"""The bus through the real dynamixel_sdk against the XL330 emulator: start-up and its refusals, and
the control loop's read and write in the model's units."""

import math
import os
import time

import numpy as np
import pytest

from drake_leap.emulator import HW_ERROR_OVERLOAD, MotorChainEmulator
from drake_leap.emulator.protocol import build_status
from drake_leap.hardware.bus import TICK_READ_LENGTH, DynamixelBus, HardwareFault
from drake_leap.hardware.config import HardwareConfig
from drake_leap.hardware.units import RAD_PER_COUNT
from hardware_helpers import (  # noqa: F401 (emu: a fixture)
    ALL_IDS, HELD, KT, PRESSING, config_for, emu, eventually, short_timeouts, torques_enabled,
)

pytestmark = pytest.mark.usefixtures("patient_sdk")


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


def test_the_model_number_is_checked_against_the_configured_motor_type(emu):
    for motor in emu.motors.values():
        motor.set(0, 2, 1240)  # the full LEAP hand's XC330-M288-T
    refused(emu, r"^motor 1: model number 1240, expected 1200 \(XL330-M288-T\)$")
    with DynamixelBus(config_for(emu, motor="xc330")) as bus:
        assert bus.is_open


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


def test_a_tick_reads_once_and_believes_an_error_bit_only_when_it_reads_twice(emu):
    # One bulk read a tick: each read waits out the USB adapter's latency once. A byte that reads as
    # error bits once (a late reply of another request answering this one, once "hardware error: input
    # voltage, overload, unknown bits 0x80") blames no motor; a real error latches and is named.
    send, batches = emu._send, []

    def stray(replies):
        if replies and len(replies[0]) == 11 + TICK_READ_LENGTH:  # a tick's read: a pressing motor's first
            batches.append(replies)
            if len(batches) == 5:
                data = bytes([0xA1]) + replies[0][10:9 + TICK_READ_LENGTH]  # its first data byte, at 9
                replies = [build_status(PRESSING[0], 0, data)] + replies[1:]
        send(replies)

    emu._send = stray
    with DynamixelBus(config_for(emu)) as bus:
        for _ in range(10):
            state, _ = bus.read_state()
            bus.write_torques(np.zeros(3))
        assert len(batches) == 11 and np.all(np.isfinite(state))  # 10 ticks, the 5th read again
        emu.set_hardware_error(PRESSING[0], HW_ERROR_OVERLOAD)
        with pytest.raises(HardwareFault, match=rf"^motor {PRESSING[0]}: hardware error: overload"):
            bus.read_state()


def test_a_bus_too_slow_for_the_loop_is_refused_at_start_up_naming_the_fix():
    # In real time (paced), as a hand: replies 16 ms late (the FTDI default) are 80 % of a 50 Hz period.
    with MotorChainEmulator(ALL_IDS, lockstep=False, period=0.001) as emulator:
        with DynamixelBus(config_for(emulator), rate_hz=50.0, check_read_time=True) as bus:
            assert bus.paced and bus.read_time_s < 0.5 * 0.020
        emulator.set_usb_adapter(16.0)
        with pytest.raises(HardwareFault, match=r"^port /dev/pts/\d+: a read takes \d+\.\d ms, \d+ % of the 20 ms control "
                                                r"period \(max_read_delay_periods 0.5\): .*latency timer to 1 ms .* or run "
                                                r"at a lower --rate$"):
            with DynamixelBus(config_for(emulator), rate_hz=50.0, check_read_time=True):
                pass
        assert not any(m.torque_enabled for m in emulator.motors.values())
        # the user's own bound: a whole period, at 25 Hz (40 ms: room for a loaded machine's slower reads)
        with DynamixelBus(config_for(emulator, max_read_delay_periods=1.0), rate_hz=25.0, check_read_time=True) as bus:
            assert 0.016 <= bus.read_time_s < 0.040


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



# --- What protects the motors when the host dies ----------------------------------------------


def test_the_watchdog_is_long_while_the_run_is_set_up_then_the_configured_value_then_off(emu):
    bus = DynamixelBus(config_for(emu, bus_watchdog_ms=100.0))
    with bus:
        assert {emu.motors[i].bus_watchdog for i in ALL_IDS} == {127}  # 2.54 s until the first tick
        bus.write_torques([0.0, 0.0, 0.0])  # a sync write: applied a moment after it returns
        assert eventually(lambda: {emu.motors[i].bus_watchdog for i in ALL_IDS} == {5})  # 100 ms from then on
    assert {emu.motors[i].bus_watchdog for i in ALL_IDS} == {0}


def test_a_watchdog_tripped_by_a_dead_run_is_cleared_at_start_up(emu):
    for i in ALL_IDS:
        emu.motors[i].bus_watchdog = -1  # goals are read-only until this is cleared
    with DynamixelBus(config_for(emu)) as bus:
        bus.write_torques([0.01, 0.0, 0.0])
        assert eventually(lambda: emu.motors[1].goal_current != 0)


def test_return_delay_time_is_written_when_the_config_asks(emu):
    with DynamixelBus(config_for(emu, return_delay_time_us=0.0)):
        assert {emu.motors[i].get(9, 1) for i in ALL_IDS} == {0}
    emu.motors[1].set(9, 1, 250)
    with DynamixelBus(config_for(emu)):  # not asked: left as it is
        assert emu.motors[1].get(9, 1) == 250


def test_a_second_process_on_the_port_is_refused(emu):
    with DynamixelBus(config_for(emu)) as first:
        first.write_torques([0.0, 0.0, 0.0])
        with pytest.raises(HardwareFault, match=f"port {emu.port_path}: in use by another process"):
            DynamixelBus(config_for(emu)).open()
        assert all(torques_enabled(emu, ALL_IDS).values())  # the refused one sent nothing
    with DynamixelBus(config_for(emu)):  # the lock goes with the port
        pass


def test_torque_off_leaves_motors_outside_the_config_alone():
    with MotorChainEmulator(ALL_IDS + [4]) as emulator:  # 4: another finger of a full hand
        emulator.motors[4].torque_enabled = True
        with DynamixelBus(config_for(emulator)) as bus:
            bus.write_torques([0.0, 0.0, 0.0])
        assert not any(emulator.motors[i].torque_enabled for i in ALL_IDS)
        assert emulator.motors[4].torque_enabled


def test_a_slow_usb_adapter_is_named_with_the_command_that_fixes_it(tmp_path):
    from drake_leap.hardware.startup import latency_timer_warning

    (tmp_path / "ttyUSB0").mkdir()
    (tmp_path / "ttyUSB0" / "latency_timer").write_text("16\n")
    warning = latency_timer_warning("/dev/ttyUSB0", sysfs=tmp_path)
    assert "latency timer is 16 ms" in warning and warning.endswith(f"echo 1 | sudo tee {tmp_path}/ttyUSB0/latency_timer")
    (tmp_path / "ttyUSB0" / "latency_timer").write_text("1\n")
    assert latency_timer_warning("/dev/ttyUSB0", sysfs=tmp_path) is None
    assert latency_timer_warning("/dev/pts/3", sysfs=tmp_path) is None  # no adapter: nothing to say
