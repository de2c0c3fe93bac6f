"""Fault injection for the emulated motor chain: lost or corrupted replies, a silent motor, a
hardware error, the port vanishing. ``MotorChainEmulator`` has these methods; they act on its state
under its lock, and ``_send`` applies the reply faults as status packets go out."""

from __future__ import annotations


class Faults:
    """The fault-injection half of ``MotorChainEmulator`` (which owns the state used here: ``_lock``,
    ``motors``, ``_drop``, ``_corrupt``, ``_silent``, ``_vanish``, ``_threads``, ``_port``)."""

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

    def vanish(self) -> None:
        """The port disappears: the pty is closed, so the SDK's reads and writes fail."""
        self._vanish.set()
        serving = self._threads and self._threads[0].is_alive()
        self._port.wake()
        if serving:
            self._threads[0].join(timeout=2.0)
        self._close_pty()

    def _send(self, replies: list[bytes]) -> None:
        """Write status packets to the bus, applying injected drop/corrupt faults."""
        for reply in replies:
            with self._lock:
                if self._drop:
                    self._drop -= 1
                    continue
                if self._corrupt:
                    self._corrupt -= 1
                    reply = reply[:-2] + bytes([reply[-2] ^ 0xFF, reply[-1]])
            self._port.write(reply)
