"""An SDK port on an emulator, and the other helpers the emulator tests share.

A plain module, imported by name: a second conftest.py would take over the module name ``conftest``
that ``from conftest import ...`` finds.
"""

import contextlib
import termios
import time

import dynamixel_sdk as dxl
import pytest

from conftest import sdk_latency
from drake_leap.emulator import MotorChainEmulator

IDS = [0, 1, 2, 3, 12, 13, 14, 15]
OK = dxl.COMM_SUCCESS
SHORT_LATENCY_MS = 10  # where no reply is expected; `assert_quiet` checks no late reply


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
