"""Each instruction through the real SDK (PortHandler, PacketHandler(2.0) and the group classes): ping,
sync, fast-sync and bulk reads and writes, REG_WRITE then ACTION."""

import dynamixel_sdk as dxl
import pytest

from drake_leap.emulator.control_table import (
    ADDR_GOAL_CURRENT, ADDR_GOAL_POSITION, ADDR_LED, ADDR_PRESENT_CURRENT, ADDR_PRESENT_POSITION,
    ADDR_PRESENT_VELOCITY, MODEL_NUMBER_XL330_M288,
)
from drake_leap.emulator.protocol import build_status
from emulator_bus import (  # noqa: F401 (bus: a fixture)
    IDS, OK, assert_quiet, bus, expect_no_reply, le, signed, wait_for_bytes,
)

pytestmark = pytest.mark.usefixtures("patient_sdk")


def test_ping_every_motor_and_missing_id_times_out(bus):
    for motor_id in IDS:
        assert bus.ph.ping(bus.port, motor_id) == (MODEL_NUMBER_XL330_M288, OK, 0)
    with expect_no_reply():
        _, result, _ = bus.ph.ping(bus.port, 5)
    assert result == dxl.COMM_RX_TIMEOUT
    assert_quiet(bus.port)


def test_broadcast_ping_answers_in_id_order(bus):
    found, result = bus.ph.broadcastPing(bus.port)
    assert result == OK
    assert list(found) == sorted(IDS)
    assert all(model == MODEL_NUMBER_XL330_M288 for model, _ in found.values())


def test_sync_read_current_velocity_position(bus):
    ids = [0, 1, 2, 12]
    for k, motor_id in enumerate(ids):
        motor = bus.emu.motors[motor_id]
        motor.present_current = -10 * k - 1
        motor.present_velocity = 5 - k
        motor.present_position = 1000 + k
    group = dxl.GroupSyncRead(bus.port, bus.ph, ADDR_PRESENT_CURRENT, 10)
    for motor_id in ids:
        assert group.addParam(motor_id)
    assert group.txRxPacket() == OK
    for k, motor_id in enumerate(ids):
        assert signed(group.getData(motor_id, ADDR_PRESENT_CURRENT, 2), 16) == -10 * k - 1
        assert signed(group.getData(motor_id, ADDR_PRESENT_VELOCITY, 4), 32) == 5 - k
        assert signed(group.getData(motor_id, ADDR_PRESENT_POSITION, 4), 32) == 1000 + k


def test_fast_sync_read(bus):
    ids = [0, 3, 13]
    for k, motor_id in enumerate(ids):
        bus.emu.motors[motor_id].present_position = -7 - k
        bus.emu.motors[motor_id].present_current = 20 + k
    group = dxl.GroupSyncRead(bus.port, bus.ph, ADDR_PRESENT_CURRENT, 10)
    for motor_id in ids:
        group.addParam(motor_id)
    for _ in range(2):  # the group is reusable
        assert group.fastSyncRead() == OK
        for k, motor_id in enumerate(ids):
            assert signed(group.getData(motor_id, ADDR_PRESENT_POSITION, 4), 32) == -7 - k
            assert group.getData(motor_id, ADDR_PRESENT_CURRENT, 2) == 20 + k
    # A silent motor leaves the combined packet truncated: the SDK reports it as corrupt.
    bus.emu.silence(3)
    with expect_no_reply():
        assert group.fastSyncRead() == dxl.COMM_RX_CORRUPT
    assert_quiet(bus.port)


def test_sync_write_goal_current(bus):
    goals = {0: 100, 1: -200, 2: 350, 3: -1750}
    group = dxl.GroupSyncWrite(bus.port, bus.ph, ADDR_GOAL_CURRENT, 2)
    for motor_id, goal in goals.items():
        assert group.addParam(motor_id, le(goal, 2))
    assert group.txPacket() == OK
    bus.barrier()
    assert {i: bus.emu.motors[i].goal_current for i in goals} == goals
    assert bus.emu.motors[12].goal_current == 0


def test_bulk_write_and_bulk_read(bus):
    writer = dxl.GroupBulkWrite(bus.port, bus.ph)
    assert writer.addParam(0, ADDR_GOAL_CURRENT, 2, le(-300, 2))
    assert writer.addParam(1, ADDR_GOAL_POSITION, 4, le(2500, 4))
    assert writer.addParam(14, ADDR_LED, 1, [1])
    assert writer.txPacket() == OK
    bus.barrier()
    motors = bus.emu.motors
    assert motors[0].goal_current == -300
    assert motors[1].goal_position == 2500
    assert motors[14].table[ADDR_LED] == 1

    motors[1].present_position = 1234
    motors[14].present_temperature = 41
    reader = dxl.GroupBulkRead(bus.port, bus.ph)
    assert reader.addParam(0, ADDR_GOAL_CURRENT, 2)
    assert reader.addParam(1, ADDR_PRESENT_POSITION, 4)
    assert reader.addParam(14, 146, 1)
    assert reader.txRxPacket() == OK
    assert signed(reader.getData(0, ADDR_GOAL_CURRENT, 2), 16) == -300
    assert reader.getData(1, ADDR_PRESENT_POSITION, 4) == 1234
    assert reader.getData(14, 146, 1) == 41


def test_reg_write_then_action(bus):
    assert bus.ph.regWriteTxRx(bus.port, 0, ADDR_GOAL_CURRENT, 2, le(123, 2)) == (OK, 0)
    assert bus.emu.motors[0].goal_current == 0
    assert bus.ph.action(bus.port, 0) == OK
    # The SDK does not wait for ACTION's status packet; collect it so no later read takes it.
    assert wait_for_bytes(bus.port, 11) == build_status(0, 0)
    assert bus.emu.motors[0].goal_current == 123
