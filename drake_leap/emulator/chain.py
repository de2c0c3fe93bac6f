"""Emulator of a chain of Dynamixel XL330-M288-T motors speaking Protocol 2.0 over a Linux pty.

The real ``dynamixel_sdk`` talks to it as to real motors: give ``MotorChainEmulator.port_path`` to
``dynamixel_sdk.PortHandler``. A pluggable ``physics`` callable turns goal registers into present
registers, either in lock-step with the controller's Goal Current writes (deterministic, for tests)
or on a wall-clock thread (real time). Faults (lost or corrupted replies, a silent motor, a
hardware error, the port vanishing) can be injected at any time.

Example::

    import dynamixel_sdk as dxl
    with MotorChainEmulator([0, 1, 2, 3]) as emu:
        port = dxl.PortHandler(emu.port_path)
        port.openPort()
        dxl.PacketHandler(2.0).ping(port, 1)  # (1200, COMM_SUCCESS, 0)

This module is the threads, the physics' timing and the faults: the packets are in ``protocol``,
the motors' registers in ``control_table``, what each instruction does in ``instructions`` and the
pty itself in ``pty_port``.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable

from drake_leap.emulator.control_table import ADDR_EMULATOR_RATE, MotorState
from drake_leap.emulator.instructions import Bus, execute
from drake_leap.emulator.protocol import Packet
from drake_leap.emulator.pty_port import PtyPort

Physics = Callable[[dict[int, MotorState], float], None]


def hold_position(motors: dict[int, MotorState], dt: float) -> None:
    """Default physics: every motor stays where it is and draws no current.

    Args:
        motors: the chain's motors by ID.
        dt: time step (s), unused.
    """
    del dt
    for motor in motors.values():
        motor.present_current = 0
        motor.present_velocity = 0


class MotorChainEmulator:
    """A chain of XL330 motors on one Protocol 2.0 bus, served on a Linux pseudo-terminal.

    A background thread reads instruction packets from the pty master and answers as the motors
    would (see ``PtyPort`` for why the SDK may close and reopen the port).

    Physics: ``physics(motors, dt)`` reads goal registers, Torque Enable and Operating Mode and
    writes present registers, always under the emulator's lock. With ``lockstep=True`` it runs
    once (dt = ``period``) for every processed WRITE, SYNC_WRITE, BULK_WRITE or ACTION packet that
    writes Goal Current (address 102) to a motor on the bus, before any reply is sent; with
    ``lockstep=False`` a thread runs it every ``period`` seconds of wall time. An exception in
    physics stops the emulator (the bus goes silent) and is raised again by ``stop``.

    Motors reply at once: Return Delay Time and Baud Rate are stored but have no effect (a pty has
    no baud rate). Status Return Level (68) is honoured.

    Attributes:
        motors: motors on the bus by ID (shared with physics; re-keyed if an ID is rewritten).
        port_path: pty slave path (``/dev/pts/N``) for ``dynamixel_sdk.PortHandler``.
        physics: the physics callable.
        lockstep: whether physics advances on Goal Current writes (else on wall time).
        period: physics time step (s); every motor tells its rate, 1/period, in mHz, at
            ``ADDR_EMULATOR_RATE`` (reserved on a real XL330).
        ticks: physics steps run so far.
    """

    def __init__(
        self,
        ids: Iterable[int],
        physics: Physics | None = None,
        lockstep: bool = True,
        period: float = 0.02,
    ):
        """Create the motors and the pty (serving starts with ``start``).

        Args:
            ids: motor IDs on the bus, e.g. [0, 1, 2, 3, 12, 13, 14, 15].
            physics: ``physics(motors, dt)``; default ``hold_position``.
            lockstep: advance physics on Goal Current writes (True) or in real time (False).
            period: physics time step (s).
        """
        self.motors: dict[int, MotorState] = {i: MotorState(i) for i in ids}
        if len(self.motors) == 0:
            raise ValueError("no motor IDs")
        for motor in self.motors.values():  # the rate a client must run at, told in a spare item
            motor.set(ADDR_EMULATOR_RATE, 4, round(1000.0 / period))
        self.physics: Physics = physics or hold_position
        self.lockstep = lockstep
        self.period = float(period)
        self.ticks = 0
        self._lock = threading.RLock()
        self._drop = 0
        self._corrupt = 0
        self._silent: set[int] = set()
        self._errors: list[BaseException] = []
        self._threads: list[threading.Thread] = []
        self._stop = threading.Event()
        self._vanish = threading.Event()
        self._port = PtyPort()
        self.port_path: str = self._port.path

    # Life cycle

    def start(self) -> MotorChainEmulator:
        """Start serving (and the real-time physics thread if not lock-step)."""
        if self._threads:
            raise RuntimeError("emulator already started")
        if self._port.closed:
            raise RuntimeError("emulator stopped or vanished; create a new one")
        self._threads.append(threading.Thread(target=self._guarded, args=(self._serve,),
                                              name="dxl-emulator", daemon=True))
        if not self.lockstep:
            self._threads.append(threading.Thread(target=self._guarded, args=(self._run_physics,),
                                                  name="dxl-emulator-physics", daemon=True))
        for thread in self._threads:
            thread.start()
        return self

    def stop(self) -> None:
        """Stop the threads and close the pty.

        Raises:
            RuntimeError: if physics or the serving loop raised while running (chained).
        """
        self._stop.set()
        self._port.wake()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._close_pty()
        self._port.close_wake()
        if self._errors:
            raise RuntimeError("emulator thread failed") from self._errors[0]

    def __enter__(self) -> MotorChainEmulator:
        return self.start()

    def __exit__(self, *exc_info) -> None:
        self.stop()

    def step(self, dt: float | None = None) -> None:
        """Run physics once now (dt defaults to ``period``), whatever the mode."""
        with self._lock:
            self.physics(self.motors, self.period if dt is None else dt)
            self.ticks += 1

    # Fault injection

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

    # Serving

    def _guarded(self, target: Callable[[], None]) -> None:
        """Run a thread body, keeping any exception for ``stop`` to raise."""
        try:
            target()
        except BaseException as exc:  # noqa: BLE001 - reported by stop()
            self._errors.append(exc)

    def _close_pty(self) -> None:
        """Close the pty once, under the lock (not while a packet or a physics step is in progress)."""
        with self._lock:
            self._port.close()

    def _serve(self) -> None:
        """Serving thread: answer each valid packet until stopped or vanished."""
        self._port.serve(lambda packet: self._send(self._process(packet)),
                         lambda: self._stop.is_set() or self._vanish.is_set())

    def _process(self, packet: Packet) -> list[bytes]:
        """Execute one instruction packet; returns the status packets to send, in order."""
        with self._lock:
            bus = Bus(self.motors, self._silent)
            replies = execute(bus, packet)
            if self.lockstep and bus.goal_current_written:
                self.step()
            return replies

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

    def _run_physics(self) -> None:
        """Real-time mode: physics every ``period`` s on a fixed schedule."""
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += self.period
            delay = next_t - time.monotonic()
            if delay > 0:
                if self._stop.wait(delay):
                    return
            elif delay < -5 * self.period:
                next_t = time.monotonic()  # fell far behind (machine busy): resync, no burst
            self.step()
