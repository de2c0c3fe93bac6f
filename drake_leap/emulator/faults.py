"""Fault injection for the emulated motor chain: lost or corrupted replies, a silent motor, a
hardware error, the port vanishing. ``MotorChainEmulator`` has these methods; they act on its state
under its lock, and ``_send`` applies the reply faults as status packets go out."""

from __future__ import annotations

import math
import random
import time

MAX_USB_DELAY_MS = 100.0


def check_usb_delay(latency_ms: float, jitter_ms: float) -> None:
    """Refuses a USB adapter delay outside 0..``MAX_USB_DELAY_MS`` ms, in one line naming the option."""
    for name, value in (("--usb-latency-ms", latency_ms), ("--usb-jitter-ms", jitter_ms)):
        if not (math.isfinite(value) and 0.0 <= value <= MAX_USB_DELAY_MS):
            raise ValueError(f"{name} {value:g}: a delay in milliseconds from 0 to {MAX_USB_DELAY_MS:g}")


class Faults:
    """The fault-injection half of ``MotorChainEmulator`` (which owns the state used here: ``_lock``,
    ``motors``, ``_drop``, ``_corrupt``, ``_usb_delay``, ``_silent``, ``_vanish``, ``_threads``, ``_port``)."""

    def drop_next_replies(self, n: int = 1) -> None:
        """Swallow the next ``n`` status packets (a FAST_SYNC_READ reply counts as one)."""
        with self._lock:
            self._drop += n

    def corrupt_next_replies(self, n: int = 1) -> None:
        """Send the next ``n`` status packets with a wrong CRC."""
        with self._lock:
            self._corrupt += n

    def silence(self, motor_id: int, silent: bool = True) -> None:
        """Make a motor deaf and mute (``silent=False`` restores it); physics still runs it."""
        with self._lock:
            if silent:
                self._silent.add(motor_id)
            else:
                self._silent.discard(motor_id)

    def set_hardware_error(self, motor_id: int, bits: int) -> None:
        """Raise hardware-error bits (e.g. ``HW_ERROR_OVERLOAD``) on a motor, as a fault would.

        The bits add to Hardware Error Status (70); every status packet of that motor then carries
        the alert bit 0x80; if a bit is in Shutdown (63; overload is by default) torque goes off
        and cannot be enabled again. Only REBOOT clears them.
        """
        with self._lock:
            motor = self.motors[motor_id]
            motor.hardware_error = motor.hardware_error | bits
            if motor.in_shutdown:
                motor.torque_enabled = False

    def set_usb_adapter(self, latency_ms: float, jitter_ms: float = 0.0, seed: int = 0) -> None:
        """Deliver each instruction's replies as a USB-serial adapter with that latency timer would:
        ``latency_ms`` after they were sent, plus a uniform random ``jitter_ms`` at most (the host's
        scheduling, other USB traffic); seeded, so a run's delays repeat."""
        check_usb_delay(latency_ms, jitter_ms)
        self._usb_delay = (1e-3 * latency_ms, 1e-3 * jitter_ms, random.Random(seed))

    def vanish(self) -> None:
        """The port disappears: the pty is closed, so the SDK's reads and writes fail."""
        self._vanish.set()
        serving = self._threads and self._threads[0].is_alive()
        self._port.wake()
        if serving:
            self._threads[0].join(timeout=2.0)
        self._close_pty()

    def _send(self, replies: list[bytes]) -> None:
        """Write status packets to the bus, applying injected drop/corrupt faults and the USB
        adapter's delay (one per instruction's replies: the adapter sends its buffer at once)."""
        if self._usb_delay is not None and replies:
            latency, jitter, rng = self._usb_delay
            time.sleep(latency + jitter * rng.random())
        for reply in replies:
            with self._lock:
                if self._drop:
                    self._drop -= 1
                    continue
                if self._corrupt:
                    self._corrupt -= 1
                    reply = reply[:-2] + bytes([reply[-2] ^ 0xFF, reply[-1]])
            self._port.write(reply)
