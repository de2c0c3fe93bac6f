"""One motor's control table through the real SDK: item sizes and signs, defaults, the EEPROM lock,
access, range and limit errors, hardware errors until reboot, Status Return Level and ID changes."""

import dynamixel_sdk as dxl
import pytest

from drake_leap.emulator.control_table import (
    ADDR_GOAL_CURRENT, ADDR_GOAL_POSITION, ADDR_HARDWARE_ERROR_STATUS, ADDR_LED, ADDR_OPERATING_MODE,
    ADDR_PRESENT_CURRENT, ADDR_PRESENT_POSITION, ADDR_TORQUE_ENABLE, HW_ERROR_OVERLOAD,
    MODEL_NUMBER_XL330_M288,
)
from drake_leap.emulator.protocol import (
    ERR_ACCESS, ERR_DATA_LENGTH, ERR_DATA_LIMIT, ERR_DATA_RANGE, ERR_INSTRUCTION, ERR_RESULT_FAIL,
    ERRBIT_ALERT,
)
from emulator_bus import OK, assert_quiet, bus, expect_no_reply, signed  # noqa: F401 (bus: a fixture)

pytestmark = pytest.mark.usefixtures("patient_sdk")


def test_read_and_write_1_2_4_bytes(bus):
    assert bus.write(1, ADDR_LED, 1, 1) == (OK, 0)
    assert bus.write(1, ADDR_GOAL_CURRENT, 2, 350) == (OK, 0)
    assert bus.write(1, ADDR_GOAL_POSITION, 4, 3000) == (OK, 0)
    assert bus.read(1, ADDR_LED, 1) == (1, OK, 0)
    assert bus.read(1, ADDR_GOAL_CURRENT, 2) == (350, OK, 0)
    assert bus.read(1, ADDR_GOAL_POSITION, 4) == (3000, OK, 0)
    motor = bus.emu.motors[1]
    assert (motor.table[ADDR_LED], motor.goal_current, motor.goal_position) == (1, 350, 3000)
    assert bus.emu.motors[2].goal_current == 0  # other motors untouched
    assert bus.read(2, 8, 1) == (1, OK, 0)  # factory Baud Rate value: 57,600
    assert bus.read(2, 38, 2) == (1750, OK, 0)  # Current Limit
    assert bus.read(2, 144, 2) == (50, OK, 0)  # 5.0 V


def test_signed_present_current(bus):
    bus.emu.motors[3].present_current = -123
    value, result, error = bus.read(3, ADDR_PRESENT_CURRENT, 2)
    assert (result, error) == (OK, 0)
    assert value == 65536 - 123 and signed(value, 16) == -123
    bus.emu.motors[3].set(ADDR_PRESENT_CURRENT, 2, -5)
    assert bus.emu.motors[3].get(ADDR_PRESENT_CURRENT, 2, signed=True) == -5


def test_eeprom_is_locked_while_torque_is_on(bus):
    assert bus.write(0, ADDR_TORQUE_ENABLE, 1, 1) == (OK, 0)
    assert bus.write(0, ADDR_OPERATING_MODE, 1, 5) == (OK, ERR_ACCESS)
    assert bus.emu.motors[0].operating_mode == 3
    assert bus.write(0, ADDR_TORQUE_ENABLE, 1, 0) == (OK, 0)
    assert bus.write(0, ADDR_OPERATING_MODE, 1, 5) == (OK, 0)
    assert bus.emu.motors[0].operating_mode == 5
    assert bus.write(0, ADDR_OPERATING_MODE, 1, 2) == (OK, ERR_DATA_RANGE)  # no mode 2


def test_access_range_length_limit_and_instruction_errors(bus):
    motor = bus.emu.motors[1]
    assert bus.write(1, 0, 2, 1190) == (OK, ERR_ACCESS)  # Model Number is read-only
    assert bus.write(1, ADDR_PRESENT_POSITION, 4, 7) == (OK, ERR_ACCESS)
    assert bus.write(1, ADDR_HARDWARE_ERROR_STATUS, 1, 0) == (OK, ERR_ACCESS)
    assert bus.write(1, ADDR_GOAL_CURRENT, 2, 1800) == (OK, ERR_DATA_LIMIT)  # > Current Limit
    assert bus.write(1, ADDR_GOAL_CURRENT, 2, -1751) == (OK, ERR_DATA_LIMIT)
    assert motor.goal_current == 0
    assert bus.write(1, ADDR_GOAL_POSITION, 2, 100) == (OK, ERR_DATA_LENGTH)  # half an item
    assert bus.write(1, ADDR_GOAL_POSITION, 4, 5000) == (OK, ERR_DATA_LIMIT)  # mode 3: 0..4095
    # Past the end of the table. An error reply carries no data: the SDK then hands back the
    # reply's CRC bytes as data (read1/2Byte) or raises IndexError (read4Byte).
    _, result, error = bus.ph.readTxRx(bus.port, 1, 146, 4)
    assert (result, error) == (OK, ERR_DATA_RANGE)
    packet = [0] * 10
    packet[4], packet[5], packet[7] = 1, 3, 0x7F  # ID 1, LEN 3, no such instruction
    _, result, error = bus.ph.txRxPacket(bus.port, packet)
    assert (result, error) == (OK, ERR_INSTRUCTION)


def test_hardware_error_sets_alert_until_reboot(bus):
    assert bus.write(2, ADDR_TORQUE_ENABLE, 1, 1) == (OK, 0)
    bus.emu.set_hardware_error(2, HW_ERROR_OVERLOAD)
    assert bus.ph.ping(bus.port, 2) == (MODEL_NUMBER_XL330_M288, OK, ERRBIT_ALERT)
    assert bus.read(2, ADDR_HARDWARE_ERROR_STATUS, 1) == (HW_ERROR_OVERLOAD, OK, ERRBIT_ALERT)
    # Overload is in the default Shutdown mask: torque went off and stays off.
    assert bus.read(2, ADDR_TORQUE_ENABLE, 1) == (0, OK, ERRBIT_ALERT)
    assert bus.write(2, ADDR_TORQUE_ENABLE, 1, 1) == (OK, ERRBIT_ALERT | ERR_RESULT_FAIL)
    assert bus.ph.ping(bus.port, 1)[2] == 0  # other motors are fine
    assert bus.ph.reboot(bus.port, 2) == (OK, ERRBIT_ALERT)  # replies before restarting
    assert bus.read(2, ADDR_HARDWARE_ERROR_STATUS, 1) == (0, OK, 0)
    assert bus.emu.motors[2].torque_enabled is False
    assert bus.write(2, ADDR_TORQUE_ENABLE, 1, 1) == (OK, 0)


def test_status_return_level_and_id_change(bus):
    assert bus.write(0, 68, 1, 1) == (OK, 0)  # Status Return Level 1: answer pings and reads only
    with expect_no_reply():
        assert bus.write(0, ADDR_LED, 1, 1)[0] == dxl.COMM_RX_TIMEOUT
    assert_quiet(bus.port)
    assert bus.read(0, ADDR_LED, 1) == (1, OK, 0)  # the write was applied all the same
    assert bus.write(3, 7, 1, 5) == (OK, 0)  # ID is EEPROM: allowed with torque off
    assert bus.ph.ping(bus.port, 5)[1] == OK
    assert 3 not in bus.emu.motors and bus.emu.motors[5].id == 5
