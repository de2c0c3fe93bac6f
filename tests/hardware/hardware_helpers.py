"""An emulated chain for the bus, and the other helpers the hardware tests share.

Every bus test runs the SDK over the emulator's pty in lock-step mode (physics advances once per
packet that writes Goal Current). A Goal Current sync write has no reply, so the emulator may apply
it a moment after the SDK returns: checks of its effect poll (``eventually``).

A plain module, imported by name: a second conftest.py would take over the module name ``conftest``
that ``from conftest import ...`` finds.
"""

import time

import pytest

from conftest import sdk_latency
from drake_leap.emulator import MotorChainEmulator
from drake_leap.hardware.config import HardwareConfig

PRESSING = [1, 2, 3]
HELD = [0, 12, 13, 14, 15]
ALL_IDS = PRESSING + HELD
KT = 0.354
SHORT_LATENCY_MS = 20  # where a timeout is expected (the retries also absorb unlucky scheduling)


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


def torques_enabled(emu, ids):
    return {i: emu.motors[i].torque_enabled for i in ids}
