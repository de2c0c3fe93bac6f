"""Faults injected into the emulated hand on a schedule (``drake-leap emulate --fault``): a run meets
them at given times, as it would meet them on a real hand.

A fault is written ``KIND[:ARG]@SECONDS``, the seconds counted from the start of a run (the pressing
motors' first command):

    drop:N@T       the next N replies are lost (default 1)
    corrupt:N@T    the next N replies carry a wrong CRC (default 1)
    silent:ID@T    motor ID stops answering
    overload:ID@T  motor ID raises its overload bit (Hardware Error Status; torque goes off)
    vanish@T       the port disappears (the emulator then ends)

Each fires once, the first time a run reaches its time; a silent or overloaded motor stays so (as on
a hand: until it is power-cycled or rebooted), so later runs meet it at start-up.
"""

import math
import threading
from dataclasses import dataclass

from drake_leap.emulator.control_table import HW_ERROR_OVERLOAD

KINDS = {"drop": "N", "corrupt": "N", "silent": "ID", "overload": "ID", "vanish": None}


@dataclass(frozen=True)
class Fault:
    """One scheduled fault: ``kind`` (a key of ``KINDS``), ``time_s`` into a run, and its argument
    (a count for drop and corrupt, a motor ID for silent and overload)."""

    kind: str
    time_s: float
    argument: int = 1

    def __str__(self):
        """As written: ``overload:2@1.5``."""
        return f"{self.kind}{'' if KINDS[self.kind] is None else f':{self.argument}'}@{self.time_s:g}"


def parse_fault(text: str) -> Fault:
    """A fault from ``KIND[:ARG]@SECONDS``; ValueError naming what is wrong."""
    spec, at, time_text = text.partition("@")
    kind, _, argument = spec.partition(":")
    if kind not in KINDS:
        raise ValueError(f"fault '{text}': unknown kind '{kind}' (known: {', '.join(KINDS)})")
    if not at:
        raise ValueError(f"fault '{text}': give its time, as {kind}{':' + KINDS[kind] if KINDS[kind] else ''}@SECONDS")
    try:
        time_s = float(time_text)
    except ValueError:
        raise ValueError(f"fault '{text}': the time '{time_text}' is not a number of seconds") from None
    if not (math.isfinite(time_s) and time_s >= 0):
        raise ValueError(f"fault '{text}': the time must be zero or positive, got {time_text}")
    if KINDS[kind] is None:
        if argument:
            raise ValueError(f"fault '{text}': {kind} takes no argument")
        return Fault(kind, time_s)
    if not argument and KINDS[kind] == "ID":
        raise ValueError(f"fault '{text}': give the motor, as {kind}:ID@{time_text}")
    try:
        value = int(argument) if argument else 1
    except ValueError:
        raise ValueError(f"fault '{text}': {KINDS[kind]} '{argument}' is not a whole number") from None
    if value < (0 if KINDS[kind] == "ID" else 1):
        raise ValueError(f"fault '{text}': {KINDS[kind]} must be {'0 or more' if KINDS[kind] == 'ID' else 'at least 1'}")
    return Fault(kind, time_s, value)


class FaultSchedule:
    """Physics for ``MotorChainEmulator`` that runs the hand's physics, then injects each fault whose
    time the run has reached (the run's time: the physics' ticks since the run began, times the step).

    Attributes:
        vanish_requested: set when a ``vanish`` fault is due; the owner of the emulator then calls
            ``emulator.vanish()`` from its own thread (the serving thread cannot close its own pty).
    """

    def __init__(self, physics, faults, emulator=None):
        self._physics, self._pending = physics, sorted(faults, key=lambda f: f.time_s)
        self.emulator = emulator
        self.vanish_requested = threading.Event()

    def __call__(self, motors, dt):
        self._physics(motors, dt)
        run_time = self._physics.run_ticks * dt
        while self._pending and self._physics.run_ticks and self._pending[0].time_s <= run_time + 1e-9:
            self._inject(self._pending.pop(0))

    def set_period(self, period):
        if hasattr(self._physics, "set_period"):
            self._physics.set_period(period)

    def _inject(self, fault: Fault):
        emulator = self.emulator
        if fault.kind == "drop":
            emulator.drop_next_replies(fault.argument)
        elif fault.kind == "corrupt":
            emulator.corrupt_next_replies(fault.argument)
        elif fault.kind == "silent":
            emulator.silence(fault.argument)
        elif fault.kind == "overload":
            emulator.set_hardware_error(fault.argument, HW_ERROR_OVERLOAD)
        else:
            self.vanish_requested.set()
