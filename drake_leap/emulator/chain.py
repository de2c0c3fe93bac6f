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
from drake_leap.emulator.faults import Faults
from drake_leap.emulator.instructions import Bus, execute
from drake_leap.emulator.protocol import ERR_ACCESS, ERR_DATA_RANGE, Packet
from drake_leap.emulator.pty_port import PtyPort

Physics = Callable[[dict[int, MotorState], float], None]
MIN_RATE_MHZ, MAX_RATE_MHZ = 1_000, 1_000_000  # the control rates a lock-step client may set, mHz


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


class MotorChainEmulator(Faults):
    """A chain of XL330 motors on one Protocol 2.0 bus, served on a Linux pseudo-terminal.

    A background thread reads instruction packets from the pty master and answers as the motors
    would (see ``PtyPort`` for why the SDK may close and reopen the port).

    Physics: ``physics(motors, dt)`` reads goal registers, Torque Enable and Operating Mode and
    writes present registers, always under the emulator's lock. With ``lockstep=True`` it runs
    once (dt = ``period``) for every processed WRITE, SYNC_WRITE, BULK_WRITE or ACTION packet that
    writes Goal Current (address 102) to a motor on the bus, before any reply is sent; with
    ``lockstep=False`` it follows the wall clock, as motors do: before each packet is handled it
    runs every step of ``period`` that is due (so a read sees the state of now and a goal applies
    from now), and a thread keeps it going between packets. An exception in physics stops the
    emulator (the bus goes silent) and is raised again by ``stop``; ``failure`` tells it at once.

    Bus Watchdog (98): in real time, a motor with torque on and a watchdog set stops driving when no
    instruction packet has come for longer than it (see ``MotorState.check_watchdog``), checked every
    10 ms. In lock-step the emulated clock stands still between packets, so no interval is ever long
    and the watchdog never trips (a host paused by its scheduler must not change a deterministic run).

    A packet the instructions cannot handle is ignored (counted in ``ignored``), as a motor would:
    no bytes on the line can stop the serving thread.

    Motors reply at once: Return Delay Time and Baud Rate are stored but have no effect (a pty has
    no baud rate). Status Return Level (68) is honoured.

    Attributes:
        motors: motors on the bus by ID (shared with physics; re-keyed if an ID is rewritten).
        port_path: pty slave path (``/dev/pts/N``) for ``dynamixel_sdk.PortHandler``.
        physics: the physics callable.
        lockstep: whether physics advances on Goal Current writes (else on wall time).
        period: physics time step (s).
        ticks: physics steps run so far.
        ignored: packets that could not be handled (ignored).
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
            period: physics time step (s); lock-step, the control period, which the motors tell a client
                at ``ADDR_EMULATOR_RATE`` as a rate (mHz; in real time they tell 0, as a real motor reads)
                and a client may set there between runs (``take_rate``).
        """
        self.motors: dict[int, MotorState] = {i: MotorState(i) for i in ids}
        if len(self.motors) == 0:
            raise ValueError("no motor IDs")
        self.physics: Physics = physics or hold_position
        self.lockstep = lockstep
        self._tell_period(float(period))
        self.ticks = 0
        self.ignored = 0
        self._lock = threading.RLock()
        self._last_packet = time.monotonic()
        self._drop = self._corrupt = 0  # the faults' state: see ``Faults``
        self._usb_delay = None  # (latency s, jitter s, rng): ``Faults.set_usb_adapter``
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
        self._t0 = time.monotonic()  # real time: physics time 0, before the first packet can come
        self._threads.append(threading.Thread(target=self._guarded, args=(self._serve,),
                                              name="dxl-emulator", daemon=True))
        if not self.lockstep:
            self._threads.append(threading.Thread(target=self._guarded, args=(self._keep_time,),
                                                  name="dxl-emulator-clock", daemon=True))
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

    def failure(self) -> BaseException | None:
        """What stopped a thread of a started emulator (an exception, or the thread ending), if any."""
        if self._errors:
            return self._errors[0]
        dead = [t.name for t in self._threads if not t.is_alive()]
        if dead and not (self._stop.is_set() or self._vanish.is_set()):
            return RuntimeError(f"emulator thread {dead[0]} ended")
        return None

    def step(self, dt: float | None = None) -> None:
        """Run physics once now (dt defaults to ``period``), whatever the mode."""
        with self._lock:
            self.physics(self.motors, self.period if dt is None else dt)
            self.ticks += 1

    def _tell_period(self, period: float) -> None:
        self.period = period
        for motor in self.motors.values() if self.lockstep else ():
            motor.set(ADDR_EMULATOR_RATE, 4, round(1.0 / period * 1000.0))

    def take_rate(self, millihertz: int) -> int:
        """Lock-step: a client's control rate (mHz) written at ``ADDR_EMULATOR_RATE``, taken between
        runs (every motor's torque off, as the EEPROM it sits among): the physics steps by its period
        from then on (``physics.set_period`` if it has one). Returns the error number (0: taken)."""
        if any(m.torque_enabled for m in self.motors.values()):
            return ERR_ACCESS
        if not MIN_RATE_MHZ <= millihertz <= MAX_RATE_MHZ:
            return ERR_DATA_RANGE
        self._tell_period(1000.0 / millihertz)
        if hasattr(self.physics, "set_period"):
            self.physics.set_period(self.period)
        return 0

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
            if not self.lockstep:
                self._advance_to_now()
            self._last_packet = time.monotonic()
            bus = Bus(self.motors, self._silent, take_rate=self.take_rate if self.lockstep else None)
            try:
                replies = execute(bus, packet)
            except Exception:  # noqa: BLE001 - absurd contents (sizes, lengths): ignored, as by a motor
                self.ignored += 1
                return []
            if self.lockstep and bus.goal_current_written:
                self.step()
            return replies

    def _keep_time(self) -> None:
        """Real-time clock thread: every 10 ms the physics steps due and the watchdogs (each packet
        advances the physics first; waking at every plant step cost a fifth of the CPU)."""
        while not self._stop.wait(0.010):
            with self._lock:
                self._advance_to_now()
                silent_s = time.monotonic() - self._last_packet
                for motor in self.motors.values():
                    motor.check_watchdog(silent_s)

    def _advance_to_now(self) -> None:
        """Real time: the physics steps due by the wall clock (at most a second's worth at once; a
        machine too busy for that resynchronises rather than bursting)."""
        due = int((time.monotonic() - self._t0) / self.period)
        burst = max(1, round(1.0 / self.period))
        if due - self.ticks > burst:
            self._t0 = time.monotonic() - self.ticks * self.period
            due = self.ticks + 1
        while self.ticks < due:
            self.step()
