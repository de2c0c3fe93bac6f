"""``DynamixelBus``: the LEAP index finger's three flexion motors (Dynamixel XL330-M288-T) and the other
motors on their bus, in the model's units.

It owns the SDK port (through a ``Transport``); one thread uses it. It configures the motors at
``open`` and turns torque off at ``close``, on every exit path of a ``with`` block. The finger block
never owns the port: the ``with`` does, so a fault, an exception or Ctrl-C raised anywhere in the run
still turns torque off::

    with DynamixelBus(load_hardware_config("hand.yaml")) as bus:
        station = make_diagram(scenario, finger=HardwareFinger(bus, scenario.period))
        simulator = Simulator(station.diagram)
        simulator.set_target_realtime_rate(1.0)
        simulator.AdvanceTo(scenario.end_time)  # a HardwareFault propagates out of here
"""

import contextlib
import fcntl
import functools

import dynamixel_sdk as dxl
import numpy as np

from drake_leap.hardware.config import HardwareConfig
from drake_leap.hardware.startup import check_read_time, configure, ping_all, warn_if_slow_adapter
from drake_leap.hardware.transport import HardwareFault, Transport, bulk_read_group, open_error_reason, sync_read_group
from drake_leap.hardware.units import (
    ADDR_BUS_WATCHDOG, ADDR_GOAL_CURRENT, ADDR_HARDWARE_ERROR_STATUS, ADDR_PRESENT_CURRENT, ADDR_TORQUE_ENABLE,
    STATE_READ_LENGTH, counts_to_model, current_to_torque, decode_state, torque_to_current, velocity_to_model,
    watchdog_units,
)

__all__ = ["DynamixelBus", "HardwareFault"]

STATE_OFFSET = ADDR_PRESENT_CURRENT - ADDR_HARDWARE_ERROR_STATUS  # the state's bytes in a tick's read
TICK_READ_LENGTH = STATE_OFFSET + STATE_READ_LENGTH  # 70 to 135: error status, then current, velocity, position


def tick_state(raw, signs, offsets, torque_constant):
    """(state [q, v] in rad and rad/s (6), torque N·m (3)) from the pressing motors' raw state bytes
    (current, velocity, position each), model sign convention."""
    decoded = [decode_state(r) for r in raw]
    q = [counts_to_model(p, s, o) for (_, _, p), s, o in zip(decoded, signs, offsets)]
    v = [velocity_to_model(w, s) for (_, w, _), s in zip(decoded, signs)]
    tau = [current_to_torque(c, s, torque_constant) for (c, _, _), s in zip(decoded, signs)]
    return np.array(q + v, float), np.array(tau, float)


def _tick_read(transport: Transport, config: HardwareConfig, state_ids):
    """(group, ids, {id: bytes}) of a tick's one bulk read (each read waits out the USB adapter's latency):
    Hardware Error Status of every motor, for ``state_ids`` on through current, velocity, position."""
    lengths = {i: TICK_READ_LENGTH if i in state_ids else 1 for i in config.all_ids}
    return bulk_read_group(transport, {i: (ADDR_HARDWARE_ERROR_STATUS, n) for i, n in lengths.items()}), config.all_ids, lengths


def sync_write_group(transport: Transport, address, ids, data: list) -> dxl.GroupSyncWrite:
    """A sync write of ``len(data)`` bytes at ``address``, the same ``data`` to each of ``ids`` (until
    changed with ``changeParam``)."""
    group = dxl.GroupSyncWrite(transport.port, transport.packet, address, len(data))
    for i in ids:
        group.addParam(i, list(data))
    return group


def lock_port(port: dxl.PortHandler, path) -> None:
    """Takes an exclusive lock on the open port, so that a second process cannot drive the same
    motors mid-run; it goes with the port's file when the port closes (or the process dies).

    Raises:
        HardwareFault: another process holds the port.
    """
    try:
        fcntl.flock(port.ser.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise HardwareFault(f"port {path}: in use by another process (locked)") from None


def open_port(transport: Transport, config: HardwareConfig) -> None:
    """Opens the SDK port at the config's baud rate and locks it (``lock_port``); on a failure closes
    it as it is, nothing sent.

    Raises:
        HardwareFault: the port cannot be opened, refuses the baud rate or is locked by another process.
    """
    port, path = transport.port, config.port
    try:
        port.openPort()
    except OSError as e:  # serial.SerialException: no such device, not a tty, no permission
        raise HardwareFault(f"port {path}: cannot open ({open_error_reason(e)})") from None
    try:
        if not transport.call(port.setBaudRate, config.baud_rate):
            raise HardwareFault(f"port {path}: baud rate {config.baud_rate} refused")
        lock_port(port, path)  # after setBaudRate, which reopens the port
    except BaseException:
        # Nothing has been sent yet, and on a port locked by another process not a byte may be
        # (not even torque off: its motors are live): close it as it is.
        with contextlib.suppress(Exception):
            port.closePort()
        port.is_using = False
        raise


def _goal_current_bytes(ma: int) -> list:
    """A Goal Current, mA, as the 2 little-endian bytes of its two's complement."""
    return list((ma & 0xFFFF).to_bytes(2, "little"))


class DynamixelBus:
    """One Protocol 2.0 bus of XL330 motors: owns the SDK's port (through a ``Transport``); all I/O.

    Use it from one thread and as a context manager: ``__exit__`` always closes (torque off on every
    motor that answers, then the port), whatever ended the block.

    Faults: a transfer that fails (no reply, corrupt reply, transmit failure) is retried up to
    ``config.retries`` more times within the call; if it still fails, or a motor reports a Hardware
    Error Status bit, or the port disappears, a ``HardwareFault`` is raised. Data is returned only
    from a fully successful transfer.
    """

    def __init__(self, config: HardwareConfig, rate_hz=None, check_read_time=False):
        """Checks the config; no I/O until ``open``.

        Args:
            config: the hardware config.
            rate_hz: the control rate the bus will be driven at; on the lock-step emulator (a pty)
                ``open`` tells it this rate (``startup.tell_emulator_rate``).
            check_read_time: ``open`` refuses a paced bus too slow for the loop (``startup.check_read_time``).

        Raises:
            ValueError: on a bad config (naming the key).
        """
        config.validate()
        self.config, self.rate_hz, self._check_read = config, rate_hz, check_read_time
        self.lock_step_rate_hz = None  # once open: the lock-step emulator's rate, Hz (None: a hand, or in real time)
        self.read_time_s = None  # once open, if checked: the median time a tick's read took, s
        self._io = Transport(config)
        self._port = self._io.port
        self._open = False
        self._answered: list[int] = []  # IDs that answered the start-up ping
        # The control loop's groups are built once: a tick only refreshes their data.
        self._read_tick = functools.partial(self._io.sync_read, *_tick_read(self._io, config, self.state_ids(config)))  # () -> {id: bytes}
        self._error_read = sync_read_group(self._io, ADDR_HARDWARE_ERROR_STATUS, 1, config.all_ids)
        self._goal_write = sync_write_group(self._io, ADDR_GOAL_CURRENT, config.pressing_ids, _goal_current_bytes(0))
        self._torque_off_write = sync_write_group(self._io, ADDR_TORQUE_ENABLE, config.all_ids, [0])
        self._watchdog_write = sync_write_group(self._io, ADDR_BUS_WATCHDOG, config.all_ids, [watchdog_units(config.bus_watchdog_ms)])
        self._signs = np.asarray(config.signs, float)
        self._offsets = np.asarray(config.zero_offsets_rad, float)

    @staticmethod
    def state_ids(config: HardwareConfig):
        """The motors whose state a tick reads: the pressing finger's."""
        return list(config.pressing_ids)

    @property
    def paced(self):
        """Whether a run must keep to the wall clock: on a hand or the real-time emulator, not the lock-step one."""
        return self.lock_step_rate_hz is None

    @property
    def port_handler(self) -> dxl.PortHandler:
        """The SDK port (for inspection: e.g. ``is_using`` must be False between calls)."""
        return self._port

    @property
    def is_open(self) -> bool:
        return self._open

    # Life cycle

    def open(self) -> None:
        """Opens the port and brings the motors up.

        Says if the USB adapter is slow, pings every ID (model 1200 required), switches torque off,
        tells the lock-step emulator its rate (``startup.tell_emulator_rate``), refuses a motor with a Hardware
        Error Status bit or a Current Limit register below the configured limits, sets the pressing
        motors to current control (mode 0) with Goal Current 0, the held motors to current-based
        position control (mode 5) with Goal Current = the held cap and Goal Position =
        ``hold_positions_rad`` or where they are, then switches the held motors' torque on. The
        pressing motors' torque goes on with the first command (``write_torques``), so that nothing
        drives them between the start pose being read and the first control tick; then, if asked, refuses
        a bus too slow for the loop. On any failure the motors are switched off and the port closed.

        Raises:
            HardwareFault: the port cannot be opened, no motor answers, or a motor is missing, of the wrong
                model, faulty or refuses a setting (one line naming it).
        """
        if self._open:
            return
        open_port(self._io, self.config)
        self._open = True
        warn_if_slow_adapter(self.config.port)
        try:
            ping_all(self._io, self.config, self._answered)
            self.lock_step_rate_hz = self._configure()
            self._pressing_torque_on = False
            if self._check_read and self.paced and self.rate_hz:
                self.read_time_s = check_read_time(self.config, self.rate_hz, self._read_tick)
        except BaseException:
            self.close()
            raise

    def _configure(self) -> float | None:
        """Sets up the motors once they answered (``startup.configure``); the lock-step emulator's rate, Hz, or None."""
        return configure(self._io, self.config, self._error_read, self.rate_hz)

    def close(self) -> None:
        """Torque off on every motor that answers, then closes the port. Idempotent; raises nothing
        but a KeyboardInterrupt arriving meanwhile (after the broadcast torque-off, the port still closed)."""
        if not self._open:
            return
        try:
            off = self.torque_off()
            # The watchdog is not needed any more (and a tripped one is cleared).
            self._io.best_effort_write(off, ADDR_BUS_WATCHDOG, 0)
        finally:
            with contextlib.suppress(Exception):  # a vanished port cannot be closed cleanly
                self._port.closePort()
            self._port.is_using = False
            self._open = False

    def __enter__(self) -> "DynamixelBus":
        self.open()
        return self

    def __exit__(self, *exc_info) -> bool:
        self.close()
        return False

    def torque_off(self) -> list[int]:
        """Best effort Torque Enable = 0 on every configured motor, both groups. Never raises.

        First one sync write to all of them: they stop at once, answering or not (motors not in the
        config, such as the other fingers of a full hand, are left alone); then one confirmed write
        (with retries) per motor that answered the start-up ping, to learn which still answer.

        Returns:
            IDs that acknowledged torque off.
        """
        if not self._open:
            return []
        io = self._io
        with contextlib.suppress(Exception):  # best effort: the confirmed writes follow
            io.call(self._torque_off_write.txPacket)
        return io.best_effort_write(self._answered, ADDR_TORQUE_ENABLE, 0)

    # The control loop's two calls

    def read_state(self):
        """Reads the pressing joints' sensors, in the model's units; checks every motor's health.

        One bulk read (``_tick_read``): Hardware Error Status polled (the SDK drops a read's error byte,
        hence the alert bit; this also finds a silent held motor), believed when a second read shows it.

        Returns:
            (state, torque_measured): [q (3), v (3)] in rad and rad/s, and present current × torque
            constant in N·m (3), model sign convention.

        Raises:
            HardwareFault: a persistent transfer failure, a hardware error bit, or the port gone.
        """
        cfg = self.config
        data = self._read_checked()
        return tick_state([data[i][STATE_OFFSET:] for i in cfg.pressing_ids], self._signs, self._offsets,
                          cfg.torque_constant_nm_per_a)

    def _read_checked(self) -> dict:
        """A tick's bulk read, {id: bytes}, its error bits believed only when a second read shows them."""
        self._require_open()
        data = self._read_tick()
        if any(d[0] for d in data.values()):
            self._io.check_health(self._error_read, self.config.all_ids)  # raises if it reads again
            data = self._read_tick()
        return data

    def write_torques(self, torques) -> np.ndarray:
        """Writes model joint torques as Goal Current of the pressing motors, in one sync write.

        Args:
            torques: N·m (3), model sign convention; clamped at ``current_limit_ma``.

        Returns:
            The Goal Currents written, mA (3, integers).

        Raises:
            ValueError: a torque is not finite (nothing is written).
            HardwareFault: the write failed persistently or the port is gone.
        """
        cfg = self.config
        torques = np.asarray(torques, float).reshape(3)
        self._require_open()
        ma = [torque_to_current(t, s, cfg.torque_constant_nm_per_a, cfg.current_limit_ma)
              for t, s in zip(torques, self._signs)]
        if not self._pressing_torque_on:
            for i in cfg.pressing_ids:
                self._io.write(i, ADDR_TORQUE_ENABLE, 1, 1)
            # The control loop runs from now on: the watchdog at its own value, in one packet.
            self._io.sync_write(self._watchdog_write, "Bus Watchdog write")
            self._pressing_torque_on = True
        for i, m in zip(cfg.pressing_ids, ma):
            self._goal_write.changeParam(i, _goal_current_bytes(m))
        self._io.sync_write(self._goal_write, "Goal Current write")
        return np.array(ma, dtype=np.int64)

    def _require_open(self) -> None:
        if not self._open:
            raise RuntimeError("the Dynamixel bus is not open: use `with DynamixelBus(config) as bus:`")
