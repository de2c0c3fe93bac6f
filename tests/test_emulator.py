"""The XL330 chain emulator speaks Protocol 2.0 well enough for the real dynamixel_sdk.

Everything except the pure packet arithmetic goes through the real SDK (PortHandler,
PacketHandler(2.0) and the group classes) over the emulator's pty.
"""

import contextlib
import os
import random
import statistics
import termios
import time

import dynamixel_sdk as dxl
import pytest

from conftest import sdk_latency
from drake_leap.emulator import (
    ADDR_GOAL_CURRENT, ADDR_GOAL_POSITION, ADDR_HARDWARE_ERROR_STATUS, ADDR_LED, ADDR_OPERATING_MODE, ADDR_PRESENT_CURRENT, ADDR_PRESENT_POSITION, ADDR_PRESENT_VELOCITY, ADDR_TORQUE_ENABLE, ERR_ACCESS, ERR_DATA_LENGTH, ERR_DATA_LIMIT, ERR_DATA_RANGE, ERR_INSTRUCTION, ERR_RESULT_FAIL, ERRBIT_ALERT, HW_ERROR_OVERLOAD, INST_PING, MODEL_NUMBER_XL330_M288, MotorChainEmulator, build_fast_sync_status, build_packet, build_status, crc16, split_packet, stuff, unstuff,
)

IDS = [0, 1, 2, 3, 12, 13, 14, 15]
OK = dxl.COMM_SUCCESS
SHORT_LATENCY_MS = 10  # where no reply is expected; `assert_quiet` checks no late reply
pytestmark = pytest.mark.usefixtures("patient_sdk")


def expect_no_reply():
    return sdk_latency(SHORT_LATENCY_MS)


def assert_quiet(port, wait=0.05):
    """No status bytes arrive late (a timed-out request was really unanswered)."""
    time.sleep(wait)
    assert port.getBytesAvailable() == 0


def wait_for_bytes(port, n, timeout=2.0):
    """Raw bytes from the port once ``n`` have arrived (or what came before the timeout)."""
    deadline = time.monotonic() + timeout
    while port.getBytesAvailable() < n and time.monotonic() < deadline:
        time.sleep(0.001)
    return bytes(port.readPort(port.getBytesAvailable()))


class Bus:
    """An emulator with an SDK port and packet handler open on it."""

    def __init__(self, emu):
        self.emu = emu
        self.port = dxl.PortHandler(emu.port_path)
        assert self.port.openPort()
        self.ph = dxl.PacketHandler(2.0)

    def close(self):
        with contextlib.suppress(OSError, termios.error):
            self.port.closePort()

    def read(self, motor_id, address, size):
        reader = {1: self.ph.read1ByteTxRx, 2: self.ph.read2ByteTxRx, 4: self.ph.read4ByteTxRx}
        return reader[size](self.port, motor_id, address)

    def write(self, motor_id, address, size, value):
        writer = {1: self.ph.write1ByteTxRx, 2: self.ph.write2ByteTxRx, 4: self.ph.write4ByteTxRx}
        return writer[size](self.port, motor_id, address, value)

    def barrier(self):
        """A round trip: every packet sent before it has been processed (the stream is ordered)."""
        assert self.ph.ping(self.port, IDS[0])[1] == OK


def make_bus(emu):
    emu.start()
    return Bus(emu)


@pytest.fixture
def bus():
    emu = MotorChainEmulator(IDS)
    b = make_bus(emu)
    yield b
    b.close()
    emu.stop()


def signed(value, bits):
    return value - (1 << bits) if value >= 1 << (bits - 1) else value


def le(value, size):
    return list((value & ((1 << 8 * size) - 1)).to_bytes(size, "little"))


# --- Pure packet arithmetic ---------------------------------------------------------------------


def test_crc_of_the_e_manual_ping_packet():
    packet = bytes.fromhex("FF FF FD 00 01 03 00 01 19 4E")
    assert crc16(packet[:-2]) == 0x4E19
    assert build_packet(1, INST_PING) == packet
    assert crc16(packet[4:-2], crc16(packet[:4])) == 0x4E19  # running CRC


def test_crc_agrees_with_the_sdk():
    rng = random.Random(1)
    ph = dxl.PacketHandler(2.0)
    for _ in range(50):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
        assert crc16(data) == ph.updateCRC(0, list(data), len(data))


def test_stuffing_round_trips_and_agrees_with_the_sdk():
    rng = random.Random(2)
    ph = dxl.PacketHandler(2.0)
    assert stuff(b"\x03\xff\xff\xfd\x01") == b"\x03\xff\xff\xfd\xfd\x01"
    assert stuff(b"\xff\xff\xfd\xfd") == b"\xff\xff\xfd\xfd\xfd"
    for _ in range(300):
        # Bodies rich in FF and FD so that header patterns, repeats and overlaps all occur.
        body = bytes([0x03, *(rng.choice([0xFF, 0xFD, 0x00]) for _ in range(rng.randrange(12)))])
        assert unstuff(stuff(body)) == body
        length = len(body) + 2
        sdk_packet = [0xFF, 0xFF, 0xFD, 0x00, 1, length & 0xFF, length >> 8, *body, 0, 0]
        assert bytes(ph.addStuffing(sdk_packet)[7:-2]) == stuff(body)


def test_split_packet_resyncs_and_drops_bad_crc():
    good = build_packet(1, INST_PING)
    bad = bytearray(build_packet(2, INST_PING))
    bad[-1] ^= 0x01
    buf = bytearray(b"\x00\xff\x12" + bytes(bad) + b"\xff\xff" + good + good[:5])
    packets = []
    while True:
        packet, n = split_packet(buf)
        del buf[:n]
        if packet:
            packets.append(packet)
        elif n == 0:
            break
    assert [(p.id, p.instruction, p.params) for p in packets] == [(1, INST_PING, b"")]
    assert bytes(buf) == good[:5]  # an incomplete packet waits for the rest


def test_status_packet_stuffing_and_fast_sync_running_crc():
    status = build_status(1, 0, b"\xff\xff\xfd\xff")
    assert b"\xff\xff\xfd\xfd\xff" in status and status[5] == 4 + 5  # LEN counts the stuffed body
    parts = [(0, 1, b"\x01\x02"), (0x80, 2, b"\x03\x04"), (0, 3, b"\x05\x06")]
    packet = build_fast_sync_status(parts, 2)
    assert packet[4] == 0xFE and packet[7] == 0x55
    assert packet[5] | packet[6] << 8 == len(packet) - 7
    for k in range(3):
        end = 8 + (k + 1) * 6  # after ERR ID d d CRC CRC of motor k
        assert packet[end - 2] | packet[end - 1] << 8 == crc16(packet[: end - 2])
    truncated = build_fast_sync_status(parts[:1], 2, n_expected=3)
    assert truncated == packet[:14]


# --- Over the pty, with the real SDK -------------------------------------------------------------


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


def test_byte_stuffing_in_request_and_reply(bus):
    # 0xFFFDFFFF = -131073 counts: little-endian bytes FF FF FD FF, a header pattern. It is a valid
    # goal in extended position mode (+-1,048,575), so the write must succeed end to end.
    value = 0xFFFDFFFF
    request_body = bytes([0x03, ADDR_GOAL_POSITION, 0]) + value.to_bytes(4, "little")
    assert stuff(request_body).count(b"\xfd\xfd") == 1
    assert bus.write(2, ADDR_OPERATING_MODE, 1, 4) == (OK, 0)
    assert bus.write(2, ADDR_GOAL_POSITION, 4, value) == (OK, 0)  # the SDK stuffs the request
    assert bus.emu.motors[2].goal_position == -131073
    assert bus.read(2, ADDR_GOAL_POSITION, 4) == (value, OK, 0)  # and unstuffs our reply
    bus.emu.motors[3].set(ADDR_PRESENT_POSITION, 4, value)
    group = dxl.GroupSyncRead(bus.port, bus.ph, ADDR_PRESENT_CURRENT, 10)
    group.addParam(3)
    group.addParam(2)
    assert group.txRxPacket() == OK
    assert group.getData(3, ADDR_PRESENT_POSITION, 4) == value
    assert group.fastSyncRead() == OK  # not stuffed (the SDK does not unstuff this one)
    assert group.getData(3, ADDR_PRESENT_POSITION, 4) == value


def test_corrupted_request_gets_no_reply(bus):
    good = build_packet(1, INST_PING)
    bad = bytearray(good)
    bad[-2] ^= 0x55
    bus.port.clearPort()
    bus.port.writePort(bytes(bad))
    assert_quiet(bus.port)
    # The same packet with its CRC intact, after garbage, is answered.
    bus.port.writePort(b"\x00\xff\xfd" + good)
    firmware = bus.emu.motors[1].table[6]
    assert wait_for_bytes(bus.port, 14) == build_status(1, 0, bytes([0xB0, 0x04, firmware]))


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


def test_reg_write_then_action(bus):
    assert bus.ph.regWriteTxRx(bus.port, 0, ADDR_GOAL_CURRENT, 2, le(123, 2)) == (OK, 0)
    assert bus.emu.motors[0].goal_current == 0
    assert bus.ph.action(bus.port, 0) == OK
    # The SDK does not wait for ACTION's status packet; collect it so no later read takes it.
    assert wait_for_bytes(bus.port, 11) == build_status(0, 0)
    assert bus.emu.motors[0].goal_current == 123


def test_drop_next_replies(bus):
    bus.emu.drop_next_replies(2)
    with expect_no_reply():
        assert bus.ph.ping(bus.port, 1)[1] == dxl.COMM_RX_TIMEOUT
        assert bus.read(1, ADDR_LED, 1)[1] == dxl.COMM_RX_TIMEOUT
    assert_quiet(bus.port)
    assert bus.read(1, ADDR_LED, 1) == (0, OK, 0)  # transient


def test_corrupt_next_replies(bus):
    bus.emu.corrupt_next_replies(1)
    assert bus.read(1, ADDR_GOAL_CURRENT, 2)[1] == dxl.COMM_RX_CORRUPT
    assert bus.read(1, ADDR_GOAL_CURRENT, 2) == (0, OK, 0)
    group = dxl.GroupSyncRead(bus.port, bus.ph, ADDR_PRESENT_CURRENT, 10)
    for motor_id in (0, 1, 2):
        group.addParam(motor_id)
    bus.emu.corrupt_next_replies(1)
    assert group.txRxPacket() == dxl.COMM_RX_CORRUPT
    assert group.txRxPacket() == OK


def test_silenced_motor_stops_answering_until_restored(bus):
    bus.emu.silence(13)
    with expect_no_reply():
        assert bus.ph.ping(bus.port, 13)[1] == dxl.COMM_RX_TIMEOUT
        assert bus.write(13, ADDR_LED, 1, 1)[0] == dxl.COMM_RX_TIMEOUT
    assert_quiet(bus.port)
    assert bus.emu.motors[13].table[ADDR_LED] == 0  # deaf as well as mute
    assert bus.ph.ping(bus.port, 12)[1] == OK
    bus.emu.silence(13, False)
    assert bus.ph.ping(bus.port, 13)[1] == OK


def test_vanished_port_makes_the_sdk_fail(bus):
    assert bus.ph.ping(bus.port, 0)[1] == OK
    bus.emu.vanish()
    # The SDK flushes, writes and reads the port: one of them fails with EIO, or nothing answers.
    with expect_no_reply():
        try:
            failed = bus.ph.ping(bus.port, 0)[1] != OK
        except (OSError, termios.error):
            failed = True
    assert failed
    assert not os.path.exists(bus.emu.port_path)
    with pytest.raises(OSError):
        bus.port.setBaudRate(4000000)


def test_set_baud_rate_and_reopen(bus):
    assert bus.port.setBaudRate(4_000_000)
    assert bus.ph.ping(bus.port, 0)[1] == OK
    bus.port.closePort()
    time.sleep(0.02)  # nobody holds the slave open but the emulator
    assert bus.port.openPort()
    assert bus.ph.ping(bus.port, 15)[1] == OK
    assert not bus.port.setBaudRate(12345)  # the SDK refuses rates outside its list


class CountingPhysics:
    """Records each physics call; moves every torqued motor one count towards its goal."""

    def __init__(self):
        self.dts = []

    def __call__(self, motors, dt):
        self.dts.append(dt)
        for motor in motors.values():
            if motor.torque_enabled:
                error = motor.goal_position - motor.present_position
                motor.present_position += (error > 0) - (error < 0)
            motor.present_current = motor.goal_current


def test_lockstep_advances_once_per_goal_current_command():
    physics = CountingPhysics()
    emu = MotorChainEmulator(IDS, physics=physics, lockstep=True, period=0.005)
    b = make_bus(emu)
    try:
        ids = [0, 1, 2, 3]
        group = dxl.GroupSyncWrite(b.port, b.ph, ADDR_GOAL_CURRENT, 2)
        for motor_id in ids:
            group.addParam(motor_id, le(50, 2))
        for _ in range(5):
            assert group.txPacket() == OK  # 4 motors, one packet: one tick
        b.barrier()
        assert physics.dts == [0.005] * 5 and emu.ticks == 5
        assert b.write(0, ADDR_GOAL_CURRENT, 2, 60) == (OK, 0)  # WRITE: ticks before replying
        assert len(physics.dts) == 6
        assert b.read(0, ADDR_PRESENT_CURRENT, 2) == (60, OK, 0)
        bulk = dxl.GroupBulkWrite(b.port, b.ph)
        bulk.addParam(1, ADDR_GOAL_CURRENT, 2, le(70, 2))
        bulk.addParam(2, ADDR_GOAL_POSITION, 4, le(2100, 4))
        assert bulk.txPacket() == OK
        b.barrier()
        assert len(physics.dts) == 7
        # Reads, pings and other writes do not advance time.
        assert b.write(0, ADDR_GOAL_POSITION, 4, 2100) == (OK, 0)
        assert b.write(0, ADDR_TORQUE_ENABLE, 1, 1) == (OK, 0)
        sync_read = dxl.GroupSyncRead(b.port, b.ph, ADDR_PRESENT_CURRENT, 10)
        for motor_id in ids:
            sync_read.addParam(motor_id)
        for _ in range(3):
            assert sync_read.txRxPacket() == OK
        assert len(physics.dts) == 7
        assert emu.motors[0].present_position == 2048
        for k in range(3):
            assert group.txPacket() == OK
            assert sync_read.txRxPacket() == OK
            assert sync_read.getData(0, ADDR_PRESENT_POSITION, 4) == 2049 + k
    finally:
        b.close()
        emu.stop()


def test_default_physics_holds_position():
    emu = MotorChainEmulator([0, 1])
    b = make_bus(emu)
    try:
        emu.motors[1].present_position = 1500
        assert b.write(1, ADDR_TORQUE_ENABLE, 1, 1) == (OK, 0)
        assert b.write(1, ADDR_GOAL_CURRENT, 2, 300) == (OK, 0)
        assert emu.ticks == 1
        assert b.read(1, ADDR_PRESENT_POSITION, 4) == (1500, OK, 0)
        assert b.read(1, ADDR_PRESENT_CURRENT, 2) == (0, OK, 0)
    finally:
        b.close()
        emu.stop()


def test_real_time_physics_runs_on_wall_clock():
    physics = CountingPhysics()
    emu = MotorChainEmulator([0], physics=physics, lockstep=False, period=0.01)
    b = make_bus(emu)
    try:
        assert b.write(0, ADDR_GOAL_CURRENT, 2, 10) == (OK, 0)
        time.sleep(0.3)
        ticks = len(physics.dts)
        assert 10 <= ticks <= 40  # ~30 at 100 Hz; loose for a busy machine
        assert set(physics.dts) == {0.01}
    finally:
        b.close()
        emu.stop()


def test_physics_exception_is_reported_by_stop():
    def broken(motors, dt):
        raise ValueError("boom")

    emu = MotorChainEmulator([0], physics=broken)
    b = make_bus(emu)
    with expect_no_reply():
        b.write(0, ADDR_GOAL_CURRENT, 2, 10)
    b.close()
    with pytest.raises(RuntimeError) as info:
        emu.stop()
    assert isinstance(info.value.__cause__, ValueError)


def test_sync_read_round_trip_time(bus):
    group = dxl.GroupSyncRead(bus.port, bus.ph, ADDR_PRESENT_CURRENT, 10)
    for motor_id in (0, 1, 2):
        group.addParam(motor_id)
    times = []
    for _ in range(300):
        start = time.perf_counter()
        assert group.txRxPacket() == OK
        times.append(time.perf_counter() - start)
    median_ms = statistics.median(times) * 1e3
    print(f"sync read 10 B x 3 IDs: median {median_ms:.3f} ms, max {max(times) * 1e3:.3f} ms")
    assert median_ms < 5.0  # ~0.2 ms expected; 500 Hz control needs well under 2 ms


def test_status_return_level_and_id_change(bus):
    assert bus.write(0, 68, 1, 1) == (OK, 0)  # Status Return Level 1: answer pings and reads only
    with expect_no_reply():
        assert bus.write(0, ADDR_LED, 1, 1)[0] == dxl.COMM_RX_TIMEOUT
    assert_quiet(bus.port)
    assert bus.read(0, ADDR_LED, 1) == (1, OK, 0)  # the write was applied all the same
    assert bus.write(3, 7, 1, 5) == (OK, 0)  # ID is EEPROM: allowed with torque off
    assert bus.ph.ping(bus.port, 5)[1] == OK
    assert 3 not in bus.emu.motors and bus.emu.motors[5].id == 5
