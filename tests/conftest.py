"""Helpers shared by the tests."""

import contextlib
import os
import random
import select
import sys
from pathlib import Path

import dynamixel_sdk.port_handler as port_handler
import pytest

import drake_leap

# The command line as a subprocess of the package under test: the installed one, or the source tree
# when the tests run from a checkout (``python -m pytest``); subprocesses import the same package.
CLI = [sys.executable, "-m", "drake_leap"]
PACKAGE_ROOT = Path(drake_leap.__file__).resolve().parents[1]
os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(PACKAGE_ROOT), os.environ.get("PYTHONPATH")]))

# The SDK busy-polls and gives up after 2 x LATENCY_TIMER + 2 ms (34 ms by default); on a loaded
# 2-core machine the emulator's thread can miss that. A successful transfer never waits for the
# timeout, so a long one costs nothing and only tolerates scheduling delays.
PATIENT_LATENCY_MS = 250


@pytest.fixture
def patient_sdk(monkeypatch):
    monkeypatch.setattr(port_handler, "LATENCY_TIMER", PATIENT_LATENCY_MS)


@contextlib.contextmanager
def sdk_latency(ms):
    """A short SDK timeout, for transfers where no reply is the expected outcome."""
    saved = port_handler.LATENCY_TIMER
    port_handler.LATENCY_TIMER = ms
    try:
        yield
    finally:
        port_handler.LATENCY_TIMER = saved


def ports(system):
    """({input name: size}, {output name: size}) of a Drake system."""
    inputs = {system.get_input_port(i).get_name(): system.get_input_port(i).size()
              for i in range(system.num_input_ports())}
    outputs = {system.get_output_port(i).get_name(): system.get_output_port(i).size()
               for i in range(system.num_output_ports())}
    return inputs, outputs


def flood(port, seed, megabytes=20, first=b""):
    """Writes ``first`` then ``megabytes`` of random bytes (``seed``) into an SDK port, as fast as the
    emulator behind it takes them, dropping whatever it answers."""
    fd, rng = port.ser.fileno(), random.Random(seed)
    chunks = [first] + [rng.randbytes(65536) for _ in range(megabytes * 1_000_000 // 65536)]
    for chunk in chunks:
        view = memoryview(chunk)
        while view:
            try:
                view = view[os.write(fd, view):]
            except BlockingIOError:
                select.select([], [fd], [], 0.1)
                port.clearPort()
