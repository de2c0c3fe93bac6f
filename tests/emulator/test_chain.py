"""The chain emulator itself: injected faults, the pty's life (baud rate, reopen, vanishing), lock-step
and real-time physics, and the round-trip time."""

import os
import statistics
import termios
import time

import dynamixel_sdk as dxl
import pytest

from drake_leap.emulator import MotorChainEmulator
from drake_leap.emulator.control_table import (
    ADDR_GOAL_CURRENT, ADDR_GOAL_POSITION, ADDR_LED, ADDR_PRESENT_CURRENT, ADDR_PRESENT_POSITION,
    ADDR_TORQUE_ENABLE,
)
from emulator_bus import (  # noqa: F401 (bus: a fixture)
    IDS, OK, assert_quiet, bus, expect_no_reply, le, make_bus,
)

pytestmark = pytest.mark.usefixtures("patient_sdk")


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


def test_a_usb_adapter_delays_each_instructions_replies_by_its_latency_and_jitter(bus):
    group = dxl.GroupSyncRead(bus.port, bus.ph, ADDR_PRESENT_CURRENT, 10)
    for motor_id in (0, 1, 2):
        group.addParam(motor_id)

    def round_trips(n=20):
        times = []
        for _ in range(n):
            start = time.perf_counter()
            assert group.txRxPacket() == OK
            times.append(time.perf_counter() - start)
        return times

    bus.emu.set_usb_adapter(8.0, 4.0, seed=3)
    delayed = round_trips()
    assert min(delayed) >= 0.008  # the three replies come in one batch: one delay, not three
    assert max(delayed) - min(delayed) > 0.001 and statistics.median(delayed) < 0.012 + 0.010
    bus.emu.set_usb_adapter(0.0)
    assert statistics.median(round_trips()) < 0.005
    with pytest.raises(ValueError, match=r"^--usb-latency-ms -1: a delay in milliseconds from 0 to 100$"):
        bus.emu.set_usb_adapter(-1.0)
