"""The emulated motors behave as motors when the host misbehaves: the Bus Watchdog stops a motor the
host has gone quiet on, absurd packets and random bytes are survived, and the real-time physics
follows the wall clock, not the client's writes."""

import os
import time

import pytest

from drake_leap.emulator import MotorChainEmulator
from drake_leap.emulator.control_table import ADDR_BUS_WATCHDOG, ADDR_GOAL_CURRENT, ADDR_TORQUE_ENABLE
from drake_leap.emulator.protocol import INST_FAST_SYNC_READ, build_packet
from conftest import flood
from emulator_bus import IDS, OK, bus, make_bus, signed  # noqa: F401 (bus: a fixture)

pytestmark = pytest.mark.usefixtures("patient_sdk")


@pytest.fixture
def realtime_bus():
    emu = MotorChainEmulator(IDS, lockstep=False, period=0.002)
    b = make_bus(emu)
    yield b
    b.close()
    emu.stop()


def test_the_bus_watchdog_stops_a_motor_the_host_went_quiet_on(realtime_bus):
    bus = realtime_bus
    assert bus.write(1, ADDR_TORQUE_ENABLE, 1, 1)[0] == OK
    assert bus.write(1, ADDR_BUS_WATCHDOG, 1, 5)[0] == OK  # 100 ms
    assert bus.write(1, ADDR_GOAL_CURRENT, 2, 40)[0] == OK
    assert bus.emu.motors[1].driving
    time.sleep(0.25)  # no packet for longer than the watchdog
    value, result, _ = bus.read(1, ADDR_BUS_WATCHDOG, 1)
    assert result == OK and signed(value, 8) == -1
    assert not bus.emu.motors[1].driving and bus.emu.motors[1].torque_enabled
    # its goals are read-only until the watchdog is cleared
    assert bus.write(1, ADDR_GOAL_CURRENT, 2, 10) == (OK, 4)  # data range error
    assert bus.write(1, ADDR_BUS_WATCHDOG, 1, 0)[0] == OK
    assert bus.write(1, ADDR_GOAL_CURRENT, 2, 10) == (OK, 0) and bus.emu.motors[1].driving


def test_traffic_keeps_the_watchdog_quiet_and_torque_off_disarms_it(realtime_bus):
    bus = realtime_bus
    assert bus.write(2, ADDR_TORQUE_ENABLE, 1, 1)[0] == OK
    assert bus.write(2, ADDR_BUS_WATCHDOG, 1, 5)[0] == OK
    for _ in range(15):  # 0.3 s of packets every 20 ms
        bus.barrier()
        time.sleep(0.02)
    assert signed(bus.read(2, ADDR_BUS_WATCHDOG, 1)[0], 8) == 5
    assert bus.write(2, ADDR_TORQUE_ENABLE, 1, 0)[0] == OK
    time.sleep(0.25)
    assert signed(bus.read(2, ADDR_BUS_WATCHDOG, 1)[0], 8) == 5  # it watches only with torque on


def test_in_lock_step_the_watchdog_never_trips(bus):
    """Lock-step time stands still between packets: a host paused by its scheduler changes nothing."""
    assert bus.write(1, ADDR_TORQUE_ENABLE, 1, 1)[0] == OK
    assert bus.write(1, ADDR_BUS_WATCHDOG, 1, 1)[0] == OK  # 20 ms
    time.sleep(0.1)
    assert bus.read(1, ADDR_BUS_WATCHDOG, 1)[0] == 1 and bus.emu.motors[1].driving


def test_an_absurd_fast_sync_read_gets_an_error_not_a_dead_emulator(bus):
    params = (0).to_bytes(2, "little") + (0xFFFF).to_bytes(2, "little") + bytes([1, 2, 3])
    os.write(bus.port.ser.fileno(), build_packet(0xFE, INST_FAST_SYNC_READ, params))
    time.sleep(0.1)
    bus.port.clearPort()
    bus.barrier()  # still serving
    assert bus.emu.failure() is None


def test_random_bytes_never_stop_the_emulator():
    emu = MotorChainEmulator(IDS)
    b = make_bus(emu)
    try:
        flood(b.port, seed=1)
        time.sleep(0.5)  # the last incomplete packet goes stale and is dropped
        b.port.clearPort()
        assert emu.failure() is None
        assert b.ph.ping(b.port, 1)[:2] == (1200, OK)
    finally:
        b.close()
        emu.stop()


def test_real_time_physics_follows_the_wall_clock():
    emu = MotorChainEmulator(IDS, lockstep=False, period=0.002)
    b = make_bus(emu)
    try:
        # Both ends brought up to now by a packet: the clock thread steps every 10 ms, and on a busy
        # machine it may be several steps behind when read unsynchronised (then catching up looks fast).
        start = time.monotonic()
        b.barrier()
        ticks0 = emu.ticks  # at least the steps due at ``start``
        time.sleep(0.3)
        b.barrier()  # a packet brings the physics up to now before it is answered
        elapsed, steps = time.monotonic() - start, emu.ticks - ticks0
        assert 0.8 * elapsed / 0.002 <= steps <= elapsed / 0.002 + 2
    finally:
        b.close()
        emu.stop()
