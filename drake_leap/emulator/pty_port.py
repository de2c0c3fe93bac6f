"""The emulator's end of the serial line: a Linux pseudo-terminal whose master side is read as a
Protocol 2.0 byte stream and cut into packets.

Threads and locking are the emulator's: ``serve`` is its serving thread's body, and it calls
``close`` under its lock.
"""

from __future__ import annotations

import os
import select
import time
import tty
from collections.abc import Callable

from drake_leap.emulator.protocol import Packet, split_packet

_STALE_S = 0.25  # an incomplete packet with no new byte for this long is garbage
_IDLE_S = 0.5  # select timeout when idle (stop/vanish also wake the loop through a pipe)


class PtyPort:
    """A pty in raw mode, plus a pipe that wakes ``serve`` from its ``select``.

    The port keeps the slave side open itself, so the SDK may close and reopen the port
    (``setBaudRate`` does) without the master seeing EIO.

    Attributes:
        path: pty slave path (``/dev/pts/N``) for ``dynamixel_sdk.PortHandler``.
        closed: whether ``close`` has run (the pty cannot be reopened).
    """

    def __init__(self) -> None:
        self.closed = False
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # bytes pass unmodified (no echo, no CR/LF mapping)
        os.set_blocking(self._master, False)
        self.path: str = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()

    def serve(self, on_packet: Callable[[Packet], None], done: Callable[[], bool]) -> None:
        """Read the byte stream and call ``on_packet`` for each valid packet, until ``done()``."""
        buf = bytearray()
        last_rx = time.monotonic()
        while not done():
            ready, _, _ = select.select([self._master, self._wake_r], [], [],
                                        _STALE_S if buf else _IDLE_S)
            if self._wake_r in ready:
                os.read(self._wake_r, 64)
                continue
            if not ready:
                if buf and time.monotonic() - last_rx >= _STALE_S:
                    del buf[:1]  # an incomplete packet that never finished
                    _consume(buf, on_packet)
                continue
            try:
                chunk = os.read(self._master, 4096)
            except BlockingIOError:
                continue
            except OSError:
                time.sleep(0.001)  # EIO: nothing holds the slave (cannot happen while we do)
                continue
            buf += chunk
            last_rx = time.monotonic()
            _consume(buf, on_packet)

    def write(self, data: bytes) -> None:
        """Write to the pty master; if nobody reads the slave the bytes are lost, like on a bus."""
        view = memoryview(data)
        while view:
            try:
                n = os.write(self._master, view)
            except (BlockingIOError, OSError):
                return
            view = view[n:]

    def wake(self) -> None:
        """Interrupt ``serve``'s select."""
        try:
            os.write(self._wake_w, b"x")
        except OSError:
            pass

    def close(self) -> None:
        """Close both pty ends once (the slave path disappears)."""
        if self.closed:
            return
        self.closed = True
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def close_wake(self) -> None:
        """Close the wake pipe (after ``serve`` has returned); ``wake`` then does nothing."""
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
        self._wake_r = self._wake_w = -1


def _consume(buf: bytearray, on_packet: Callable[[Packet], None]) -> None:
    """Handle every complete packet at the front of ``buf`` (removing them)."""
    while buf:
        packet, n = split_packet(buf)
        del buf[:n]
        if packet is not None:
            on_packet(packet)
        elif n == 0:
            return
