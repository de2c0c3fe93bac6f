"""The hardware finger block: the LEAP index finger's three flexion motors (Dynamixel XL330-M288-T).

The hardware half of the swap contract (DESIGN.md), with exactly the simulated finger's contract
ports::

    @system
    name: hardware_finger
    input_ports:
    - actuation
    output_ports:
    - state
    - torque_measured

Three layers, each small:

- ``HardwareConfig``: the typed YAML schema (which motors, signs, offsets, limits, port).
- Pure conversions between control-table units and the model's (rad, rad/s, N·m); an emulator's
  physics uses the same functions, so they are exact and documented.
- ``DynamixelBus``: owns the SDK port; every SDK call lives there; one thread uses it. It configures
  the motors at ``open`` and turns torque off at ``close``, on every exit path of a ``with`` block.
- ``HardwareFinger``: a LeafSystem that, each control tick, reads the sensors (unrestricted update)
  and then writes the controller's command computed from them (discrete update at the same time).

Usage (the finger block never owns the port: the ``with`` does, so a fault, an exception or Ctrl-C
raised anywhere in the run still turns torque off)::

    with DynamixelBus(load_hardware_config("hand.yaml")) as bus:
        station = make_diagram(scenario, finger=HardwareFinger(bus, scenario.period))
        simulator = Simulator(station.diagram)
        simulator.set_target_realtime_rate(1.0)
        simulator.AdvanceTo(scenario.end_time)  # a HardwareFault propagates out of here

Conventions (LEAP): raw motor angle = counts · 2π/4096, π is the open pose; the model's joint angle
is ``sign · (motor angle − offset)``. Torque is estimated as Present Current × torque constant (the
XL330 measures current at its supply input, so this includes ~17 mA of standby current).
"""

import math
import os
import termios
from dataclasses import dataclass, field
from typing import List, Optional

import dynamixel_sdk as dxl
import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.framework import LeafSystem

# --- XL330 facts (shared/reference/leap_hand.md) -----------------------------------------------

COUNTS_PER_REV = 4096
RAD_PER_COUNT = 2.0 * math.pi / COUNTS_PER_REV
VELOCITY_UNIT_RAD_S = 0.229 * 2.0 * math.pi / 60.0  # one Present Velocity unit (0.229 rpm), rad/s
MODEL_NUMBER_XL330_M288 = 1200
XL330_CURRENT_LIMIT_MA = 1750  # the Current Limit register's maximum
XL330_BAUD_RATES = (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000)
EXTENDED_POSITION_RANGE = 1_048_575  # Goal Position limit in current-based position mode, counts
MAX_ID = 252
BROADCAST_ID = 0xFE

ADDR_OPERATING_MODE = 11
ADDR_CURRENT_LIMIT = 38
ADDR_TORQUE_ENABLE = 64
ADDR_HARDWARE_ERROR_STATUS = 70
ADDR_GOAL_CURRENT = 102
ADDR_GOAL_POSITION = 116
ADDR_PRESENT_CURRENT = 126  # then Present Velocity (128, 4 B) and Present Position (132, 4 B)
ADDR_PRESENT_POSITION = 132
STATE_READ_LENGTH = 10

MODE_CURRENT = 0
MODE_CURRENT_BASED_POSITION = 5

_ADDRESS_NAMES = {
    ADDR_OPERATING_MODE: "Operating Mode",
    ADDR_TORQUE_ENABLE: "Torque Enable",
    ADDR_GOAL_CURRENT: "Goal Current",
    ADDR_GOAL_POSITION: "Goal Position",
}
_HARDWARE_ERROR_BITS = {
    0x01: "input voltage",
    0x04: "overheating",
    0x08: "motor encoder",
    0x10: "electrical shock",
    0x20: "overload",
}
_PACKET_ERRORS = {
    1: "result fail",
    2: "instruction error",
    3: "CRC error",
    4: "data range error",
    5: "data length error",
    6: "data limit error",
    7: "access error",
}
_RESULTS = {
    dxl.COMM_PORT_BUSY: "port busy",
    dxl.COMM_TX_FAIL: "transmit failed",
    dxl.COMM_TX_ERROR: "bad instruction packet",
    dxl.COMM_RX_FAIL: "no reply",
    dxl.COMM_RX_TIMEOUT: "no reply",
    dxl.COMM_RX_CORRUPT: "corrupt reply",
}
_TX_RESULTS = (dxl.COMM_PORT_BUSY, dxl.COMM_TX_FAIL, dxl.COMM_TX_ERROR)


# --- Configuration ------------------------------------------------------------------------------


@dataclass
class HardwareConfig:
    """The hand's wiring and limits (a YAML file loaded with ``load_hardware_config``).

    Attributes:
        port: serial device of the U2D2 (or any Protocol 2.0 bus).
        baud_rate: bus baud rate, one of the XL330's (the motors' Baud Rate register must match).
        pressing_ids: motor IDs of the pressing finger's flexion joints in model joint order
            (LEAP index finger: MCP 1, PIP 2, DIP 3); driven in current control.
        held_ids: the other motors on the bus (index abduction, thumb), held in current-based
            position control.
        hold_positions_rad: motor angles (raw, counts · 2π/4096) to hold ``held_ids`` at; None holds
            them where they are at start-up.
        signs: per pressing joint, +1 or −1: model angle = sign · (motor angle − offset).
        zero_offsets_rad: per pressing joint, the motor angle of model angle 0, rad (LEAP: π).
        torque_constant_nm_per_a: N·m per A of Present Current (XL330-M288: stall 0.52 N·m / 1.47 A).
        current_limit_ma: clamp of the pressing joints' Goal Current, mA (lite hand: 350).
        held_current_limit_ma: Goal Current of the held joints (their current cap), mA.
        retries: extra attempts of one transfer after a transient fault (lost or corrupt reply).
    """

    port: str = "/dev/ttyUSB0"
    baud_rate: int = 4_000_000
    pressing_ids: List[int] = field(default_factory=lambda: [1, 2, 3])
    held_ids: List[int] = field(default_factory=lambda: [0, 12, 13, 14, 15])
    # `list`, not `typing.List`: Drake 1.51's yaml_load_typed cannot fill Optional[List[float]]
    # from a None default ("Type List cannot be instantiated").
    hold_positions_rad: Optional[list[float]] = None
    signs: List[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])
    zero_offsets_rad: List[float] = field(default_factory=lambda: [math.pi, math.pi, math.pi])
    torque_constant_nm_per_a: float = 0.354
    current_limit_ma: float = 350.0
    held_current_limit_ma: float = 350.0
    retries: int = 2

    @property
    def all_ids(self) -> List[int]:
        """Every motor on the bus: pressing, then held."""
        return list(self.pressing_ids) + list(self.held_ids)

    def validate(self) -> None:
        """Checks every value.

        Raises:
            ValueError: naming the first bad key and value.
        """
        if not isinstance(self.port, str) or not self.port:
            raise ValueError(f"port: must be a device path, got {self.port!r}")
        if self.baud_rate not in XL330_BAUD_RATES:
            raise ValueError(f"baud_rate: {self.baud_rate} is not an XL330 rate {list(XL330_BAUD_RATES)}")
        if len(self.pressing_ids) != 3:
            raise ValueError(f"pressing_ids: need 3 motor IDs (MCP, PIP, DIP), got {list(self.pressing_ids)}")
        for key in ("pressing_ids", "held_ids"):
            for i in getattr(self, key):
                if not (isinstance(i, int) and 0 <= i <= MAX_ID):
                    raise ValueError(f"{key}: motor ID {i} is outside 0..{MAX_ID}")
        ids = self.all_ids
        repeated = sorted({i for i in ids if ids.count(i) > 1})
        if repeated:
            raise ValueError(f"pressing_ids/held_ids: motor ID {repeated[0]} appears more than once")
        if self.hold_positions_rad is not None:
            if len(self.hold_positions_rad) != len(self.held_ids):
                raise ValueError(f"hold_positions_rad: need {len(self.held_ids)} angles (one per held ID), "
                                 f"got {len(self.hold_positions_rad)}")
            for a in self.hold_positions_rad:
                if not (math.isfinite(a) and abs(a) / RAD_PER_COUNT <= EXTENDED_POSITION_RANGE):
                    raise ValueError(f"hold_positions_rad: {a} is not a reachable motor angle")
        if len(self.signs) != 3 or any(s not in (1.0, -1.0) for s in self.signs):
            raise ValueError(f"signs: need 3 values, each +1 or -1, got {list(self.signs)}")
        if len(self.zero_offsets_rad) != 3 or not all(math.isfinite(o) for o in self.zero_offsets_rad):
            raise ValueError(f"zero_offsets_rad: need 3 finite angles, got {list(self.zero_offsets_rad)}")
        kt = self.torque_constant_nm_per_a
        if not (math.isfinite(kt) and kt > 0):
            raise ValueError(f"torque_constant_nm_per_a: must be positive, got {kt}")
        for key in ("current_limit_ma", "held_current_limit_ma"):
            value = getattr(self, key)
            if not (math.isfinite(value) and 1 <= value <= XL330_CURRENT_LIMIT_MA):
                raise ValueError(f"{key}: must be in 1..{XL330_CURRENT_LIMIT_MA} mA (XL330 Current Limit), got {value}")
        if not (isinstance(self.retries, int) and 0 <= self.retries <= 10):
            raise ValueError(f"retries: must be an integer in 0..10, got {self.retries}")


def load_hardware_config(path) -> HardwareConfig:
    """A hardware config from a YAML file (missing keys keep their defaults), validated.

    Raises:
        ValueError: "hardware config PATH: ..." for a missing file, an unknown key or a bad value.
    """
    path = os.fspath(path)
    try:
        with open(path) as f:
            text = f.read()
    except OSError as e:
        raise ValueError(f"hardware config {path}: {e.strerror}") from None
    meaningful = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    try:
        # Drake's loader refuses an empty document; an empty file means all defaults.
        config = yaml_load_typed(schema=HardwareConfig, data=text) if meaningful else HardwareConfig()
        config.validate()
    except (RuntimeError, ValueError, TypeError) as e:
        raise ValueError(f"hardware config {path}: {str(e).splitlines()[0]}") from None
    return config


# --- Pure conversions ---------------------------------------------------------------------------


def counts_to_model(counts, sign, offset) -> float:
    """Joint angle in the model's convention from a Present Position.

    Args:
        counts: encoder counts (4096 per revolution).
        sign: +1 or −1, model direction relative to the motor's.
        offset: motor angle of model angle 0, rad (LEAP: π).

    Returns:
        rad: ``sign · (counts · 2π/4096 − offset)``.
    """
    return sign * (counts * RAD_PER_COUNT - offset)


def model_to_counts(angle, sign, offset) -> int:
    """Inverse of ``counts_to_model``, rounded to the nearest count.

    Args:
        angle: model joint angle, rad.
        sign, offset: as in ``counts_to_model``.

    Returns:
        Encoder counts.
    """
    return int(round((angle / sign + offset) / RAD_PER_COUNT))


def velocity_to_model(units, sign) -> float:
    """Joint rate from a Present Velocity.

    Args:
        units: Present Velocity, 0.229 rpm units.
        sign: +1 or −1.

    Returns:
        rad/s: ``sign · units · 0.229 · 2π/60``.
    """
    return sign * units * VELOCITY_UNIT_RAD_S


def model_to_velocity(rate, sign) -> int:
    """Inverse of ``velocity_to_model``, rounded to the nearest unit.

    Args:
        rate: model joint rate, rad/s.
        sign: +1 or −1.

    Returns:
        Velocity units (0.229 rpm).
    """
    return int(round(rate / sign / VELOCITY_UNIT_RAD_S))


def current_to_torque(current_ma, sign, kt) -> float:
    """Joint torque from a Present Current.

    Args:
        current_ma: Present Current, mA.
        sign: +1 or −1.
        kt: torque constant, N·m/A.

    Returns:
        N·m: ``sign · current_ma/1000 · kt``.
    """
    return sign * current_ma / 1000.0 * kt


def torque_to_current(torque, sign, kt, limit_ma) -> int:
    """Goal Current for a model joint torque: inverse of ``current_to_torque``, rounded and clamped.

    Args:
        torque: model joint torque, N·m.
        sign: +1 or −1.
        kt: torque constant, N·m/A.
        limit_ma: clamp, mA (the result's magnitude never exceeds it).

    Returns:
        mA, an integer in [−limit_ma, limit_ma].
    """
    if not math.isfinite(torque):
        raise ValueError(f"torque command {torque} is not finite")
    limit = int(math.floor(limit_ma))
    return max(-limit, min(limit, int(round(torque / sign / kt * 1000.0))))


def hardware_error_text(bits: int) -> str:
    """Names of the set bits of Hardware Error Status (address 70), e.g. "overload"."""
    names = [name for bit, name in _HARDWARE_ERROR_BITS.items() if bits & bit]
    unknown = bits & ~sum(_HARDWARE_ERROR_BITS)
    if unknown:
        names.append(f"unknown bits 0x{unknown:02x}")
    return ", ".join(names)


def _signed(data: bytes, start: int, size: int) -> int:
    """Little-endian two's-complement value of ``size`` bytes at ``start``."""
    return int.from_bytes(bytes(data[start : start + size]), "little", signed=True)


def decode_state(data: bytes):
    """(present current mA, present velocity units, present position counts) from the 10 bytes at 126."""
    return _signed(data, 0, 2), _signed(data, 2, 4), _signed(data, 6, 4)


# --- The bus ------------------------------------------------------------------------------------


class HardwareFault(RuntimeError):
    """A fault of the motors or the port. ``str(e)`` is one line naming the motor or port and the fault,
    e.g. "motor 2: no reply (persistent)", "motor 3: hardware error: overload", "port /dev/pts/5: gone"."""


def _reason(e: BaseException) -> str:
    """One-line cause of an OS / serial / termios error."""
    if isinstance(e, termios.error) and len(e.args) >= 2:
        return str(e.args[1])
    if isinstance(e, OSError) and e.errno:
        return os.strerror(e.errno)
    return str(e).splitlines()[0] if str(e) else type(e).__name__


class DynamixelBus:
    """One Protocol 2.0 bus of XL330 motors: owns the SDK's PortHandler; every SDK call lives here.

    Use it from one thread and as a context manager: ``__exit__`` always closes (torque off on every
    motor that answers, then the port), whatever ended the block.

    Faults: a transfer that fails (no reply, corrupt reply, transmit failure) is retried up to
    ``config.retries`` more times within the call; if it still fails, or a motor reports a Hardware
    Error Status bit, or the port disappears, a ``HardwareFault`` is raised. Data is returned only
    from a fully successful transfer.
    """

    def __init__(self, config: HardwareConfig):
        """Checks the config; no I/O until ``open``.

        Raises:
            ValueError: on a bad config (naming the key).
        """
        config.validate()
        self.config = config
        self._port = dxl.PortHandler(config.port)
        self._packet = dxl.PacketHandler(2.0)
        self._open = False
        self._answered: list[int] = []  # IDs that answered the start-up ping
        ids, n = config.pressing_ids, STATE_READ_LENGTH
        self._state_read = dxl.GroupSyncRead(self._port, self._packet, ADDR_PRESENT_CURRENT, n)
        self._error_read = dxl.GroupSyncRead(self._port, self._packet, ADDR_HARDWARE_ERROR_STATUS, 1)
        self._goal_write = dxl.GroupSyncWrite(self._port, self._packet, ADDR_GOAL_CURRENT, 2)
        for i in ids:
            self._state_read.addParam(i)
            self._goal_write.addParam(i, [0, 0])
        for i in config.all_ids:
            self._error_read.addParam(i)
        self._signs = np.asarray(config.signs, float)
        self._offsets = np.asarray(config.zero_offsets_rad, float)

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

        Pings every ID (model 1200 required), switches torque off, refuses a motor with a Hardware
        Error Status bit or a Current Limit register below the configured limits, sets the pressing
        motors to current control (mode 0) with Goal Current 0, the held motors to current-based
        position control (mode 5) with Goal Current = the held cap and Goal Position =
        ``hold_positions_rad`` or where they are, then switches the held motors' torque on. The
        pressing motors' torque goes on with the first command (``write_torques``), so that nothing
        drives them between the start pose being read and the first control tick. On any failure the
        motors are switched off again and the port closed.

        Raises:
            HardwareFault: the port cannot be opened, no motor answers, or a motor is missing, of the
                wrong model, faulty or refuses a setting (one line naming it).
        """
        if self._open:
            return
        path = self.config.port
        try:
            self._port.openPort()
        except OSError as e:  # serial.SerialException: no such device, not a tty, no permission
            raise HardwareFault(f"port {path}: cannot open ({self._open_reason(e)})") from None
        self._open = True
        try:
            if not self._call(self._port.setBaudRate, self.config.baud_rate):
                raise HardwareFault(f"port {path}: baud rate {self.config.baud_rate} refused")
            self._ping_all()
            self._configure()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Torque off on every motor that answers, then closes the port. Idempotent; raises nothing
        but a KeyboardInterrupt arriving meanwhile (after the broadcast torque-off, the port still closed)."""
        if not self._open:
            return
        try:
            self.torque_off()
        finally:
            try:
                self._port.closePort()
            except Exception:  # noqa: BLE001 - a vanished port cannot be closed cleanly
                pass
            self._port.is_using = False
            self._open = False

    def __enter__(self) -> "DynamixelBus":
        self.open()
        return self

    def __exit__(self, *exc_info) -> bool:
        self.close()
        return False

    def torque_off(self) -> list[int]:
        """Best effort Torque Enable = 0 on every motor, both groups. Never raises.

        First one broadcast write: every motor on the bus stops at once, answering or not, including
        motors not in the config (e.g. the other fingers of a full hand); then one confirmed write
        (with retries) per motor that answered the start-up ping, to learn which still answer.

        Returns:
            IDs that acknowledged torque off.
        """
        if not self._open:
            return []
        try:
            self._call(self._packet.write1ByteTxOnly, self._port, BROADCAST_ID, ADDR_TORQUE_ENABLE, 0)
        except Exception:  # noqa: BLE001 - best effort: the confirmed writes follow
            pass
        off = []
        for i in self._answered:
            for _ in range(1 + self.config.retries):
                try:
                    result, _ = self._call(self._packet.write1ByteTxRx, self._port, i, ADDR_TORQUE_ENABLE, 0)
                except HardwareFault:
                    return off  # the port is gone: nothing else will answer
                except Exception:  # noqa: BLE001 - best effort
                    break
                if result == dxl.COMM_SUCCESS:
                    off.append(i)
                    break
        return off

    # The control loop's two calls

    def read_state(self):
        """Reads the pressing joints' sensors, in the model's units; checks every motor's health.

        Two sync reads: Hardware Error Status (70, 1 byte) of every motor (the SDK drops a sync
        read's error byte, hence the alert bit, so it is polled; this also finds a silent held
        motor), then 10 bytes at 126 (current, velocity, position) of the pressing motors.

        Returns:
            (state, torque_measured): [q (3), v (3)] in rad and rad/s, and present current × torque
            constant in N·m (3), model sign convention.

        Raises:
            HardwareFault: a persistent transfer failure, a hardware error bit, or the port gone.
        """
        self._check_health()
        data = self._sync_read(self._state_read, self.config.pressing_ids, STATE_READ_LENGTH)
        cfg = self.config
        q, v, tau = np.zeros(3), np.zeros(3), np.zeros(3)
        for j, i in enumerate(cfg.pressing_ids):
            current, velocity, position = decode_state(data[i])
            q[j] = counts_to_model(position, self._signs[j], self._offsets[j])
            v[j] = velocity_to_model(velocity, self._signs[j])
            tau[j] = current_to_torque(current, self._signs[j], cfg.torque_constant_nm_per_a)
        return np.concatenate([q, v]), tau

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
                self._write(i, ADDR_TORQUE_ENABLE, 1, 1)
            self._pressing_torque_on = True
        for i, m in zip(cfg.pressing_ids, ma):
            self._goal_write.changeParam(i, list((m & 0xFFFF).to_bytes(2, "little")))
        result = dxl.COMM_TX_FAIL
        for _ in range(1 + cfg.retries):
            result = self._call(self._goal_write.txPacket)
            if result == dxl.COMM_SUCCESS:
                return np.array(ma, dtype=np.int64)
        raise HardwareFault(f"port {cfg.port}: Goal Current write: {self._result_text(result)} (persistent)")

    # Start-up steps

    def _ping_all(self) -> None:
        """Pings every ID and checks the model numbers.

        One pass without retries first, so that a bus where nothing answers fails after one timeout
        per ID; then the missing ones get the configured retries.
        """
        cfg = self.config
        answered = {i: self._ping(i, attempts=1) for i in cfg.all_ids}
        self._answered = [i for i in cfg.all_ids if answered[i] is not None]
        if all(m is None for m in answered.values()):
            raise HardwareFault(f"port {cfg.port}: no Dynamixel motor answers at {cfg.baud_rate} baud "
                                f"(pinged IDs {cfg.all_ids})")
        for i in cfg.all_ids:
            model = answered[i] if answered[i] is not None else self._ping(i, attempts=cfg.retries)
            if model is not None and i not in self._answered:
                self._answered.append(i)
            if model is None:
                raise HardwareFault(f"motor {i}: no reply to ping (not connected, wrong ID or wrong baud rate)")
            if model != MODEL_NUMBER_XL330_M288:
                raise HardwareFault(f"motor {i}: model number {model}, expected "
                                    f"{MODEL_NUMBER_XL330_M288} (XL330-M288-T)")

    def _ping(self, motor_id: int, attempts: int):
        """Model number of ``motor_id``, or None if it does not answer within ``attempts`` tries."""
        for _ in range(attempts):
            model, result, _ = self._call(self._packet.ping, self._port, motor_id)
            if result == dxl.COMM_SUCCESS:
                return model
        return None

    def _configure(self) -> None:
        """Operating modes, goals and torque of every motor (see ``open``)."""
        cfg = self.config
        for i in cfg.all_ids:
            self._write(i, ADDR_TORQUE_ENABLE, 1, 0)  # EEPROM (Operating Mode) is locked while on
        self._check_health(hint=" (reboot the motor to clear it)")
        limits = self._sync_read_once(ADDR_CURRENT_LIMIT, 2, cfg.all_ids)
        for ids, key in ((cfg.pressing_ids, "current_limit_ma"), (cfg.held_ids, "held_current_limit_ma")):
            wanted = getattr(cfg, key)
            for i in ids:
                limit = int.from_bytes(limits[i], "little")
                if limit < math.floor(wanted):
                    # Goal Current beyond the motor's Current Limit would be refused without a reply.
                    raise HardwareFault(f"motor {i}: its Current Limit register is {limit} mA, below {key} {wanted:g}")
        for i in cfg.pressing_ids:
            self._write(i, ADDR_OPERATING_MODE, 1, MODE_CURRENT)
            self._write(i, ADDR_GOAL_CURRENT, 2, 0)
        if cfg.hold_positions_rad is None:
            present = self._sync_read_once(ADDR_PRESENT_POSITION, 4, cfg.held_ids)
            hold = [_signed(present[i], 0, 4) for i in cfg.held_ids]
        else:
            hold = [int(round(a / RAD_PER_COUNT)) for a in cfg.hold_positions_rad]
        for i, counts in zip(cfg.held_ids, hold):
            self._write(i, ADDR_OPERATING_MODE, 1, MODE_CURRENT_BASED_POSITION)
            self._write(i, ADDR_GOAL_CURRENT, 2, int(math.floor(cfg.held_current_limit_ma)))
            self._write(i, ADDR_GOAL_POSITION, 4, counts)
        for i in cfg.held_ids:
            self._write(i, ADDR_TORQUE_ENABLE, 1, 1)
        self._pressing_torque_on = False

    # Transfers

    def _require_open(self) -> None:
        if not self._open:
            raise RuntimeError("the Dynamixel bus is not open: use `with DynamixelBus(config) as bus:`")

    def _call(self, fn, *args):
        """Runs one SDK transfer.

        The SDK's ``is_using`` flag is left True if an exception escapes a transfer (every later
        call would then return PORT_BUSY); one thread owns the port, so it is cleared afterwards.

        Raises:
            HardwareFault: the port is gone (an OS, serial or termios error).
        """
        try:
            return fn(*args)
        except (OSError, termios.error) as e:  # serial.SerialException is an OSError
            raise HardwareFault(f"port {self.config.port}: gone ({_reason(e)})") from None
        finally:
            self._port.is_using = False

    def _sync_read(self, group, ids, length) -> dict:
        """One sync read with retries: {id: data bytes}, all from the same successful transfer.

        Raises:
            HardwareFault: naming the motor whose reply was missing, corrupt or without data.
        """
        self._require_open()
        problem = ""
        for _ in range(1 + self.config.retries):
            result = self._call(group.txRxPacket)
            # On a failed reply the SDK stores [] for that motor and stops there; the motors before
            # it hold fresh data, so the first ID without `length` bytes is the one that failed.
            short = [i for i in ids if len(group.data_dict[i]) != length]
            if result == dxl.COMM_SUCCESS and not short:
                return {i: bytes(group.data_dict[i]) for i in ids}
            if result in _TX_RESULTS:
                problem = f"port {self.config.port}: {self._result_text(result)}"
            else:
                text = self._result_text(result) if result != dxl.COMM_SUCCESS else "reply without data"
                problem = f"motor {short[0] if short else ids[0]}: {text}"
            self._call(self._port.clearPort)  # drop the rest of a failed transfer's replies
        raise HardwareFault(f"{problem} (persistent)")

    def _sync_read_once(self, address, length, ids) -> dict:
        """A sync read of any item (start-up only), with retries."""
        group = dxl.GroupSyncRead(self._port, self._packet, address, length)
        for i in ids:
            group.addParam(i)
        return self._sync_read(group, list(ids), length)

    def _check_health(self, hint="") -> None:
        """Raises HardwareFault if any motor has a Hardware Error Status bit (or does not answer)."""
        errors = self._sync_read(self._error_read, self.config.all_ids, 1)
        faults = [f"motor {i}: hardware error: {hardware_error_text(e[0])}{hint}"
                  for i, e in errors.items() if e[0]]
        if faults:
            raise HardwareFault("; ".join(faults))

    def _write(self, motor_id, address, size, value) -> None:
        """A confirmed write (start-up), with retries; refuses a reply carrying an error."""
        fn = {1: self._packet.write1ByteTxRx, 2: self._packet.write2ByteTxRx, 4: self._packet.write4ByteTxRx}[size]
        raw = value & ((1 << 8 * size) - 1)
        name = f"{_ADDRESS_NAMES.get(address, 'address')} ({address})"
        result = dxl.COMM_TX_FAIL
        for _ in range(1 + self.config.retries):
            result, error = self._call(fn, self._port, motor_id, address, raw)
            if result == dxl.COMM_SUCCESS:
                error &= 0x7F  # the alert bit (0x80) is a hardware error, checked separately
                if error:
                    raise HardwareFault(f"motor {motor_id}: writing {value} to {name} refused: "
                                        f"{_PACKET_ERRORS.get(error, f'error {error}')}")
                return
        raise HardwareFault(f"motor {motor_id}: writing {name}: {self._result_text(result)} (persistent)")

    def _result_text(self, result) -> str:
        return _RESULTS.get(result) or self._packet.getTxRxResult(result) or f"result {result}"

    @staticmethod
    def _open_reason(e: OSError) -> str:
        if e.errno:
            return os.strerror(e.errno)
        return f"not a serial port: {_reason(e)}"


# --- The Drake block ----------------------------------------------------------------------------


class HardwareFinger(LeafSystem):
    """The hardware finger block: exactly the simulated finger's contract ports.

    Ports:
        actuation (input): joint torques of the three flexion joints, N·m (3).
        state (output): [q, v], rad and rad/s, model convention (6).
        torque_measured (output): present current × torque constant, N·m (3).

    Each tick (``period``, offset 0) a periodic unrestricted update reads the sensors into the state;
    then a periodic discrete update at the same time (Drake runs unrestricted updates before discrete
    ones) evaluates ``actuation``, i.e. the controller's command from the state just read, and writes
    it, keeping the mA written in a discrete state. Outputs are state output ports (no direct
    feedthrough, no algebraic loop). An initialization event reads once, so outputs are valid at t=0.

    The block never opens or closes the bus: the caller's ``with DynamixelBus(...)`` does, so torque
    goes off whatever stops the run. A ``HardwareFault`` raised in an update propagates out of
    ``Simulator.AdvanceTo`` unchanged. Note that computing this block's discrete update (e.g. by hand
    with ``CalcForcedDiscreteVariableUpdate``) writes to the motors.
    """

    # Loggers publish at a tick before its unrestricted read: they see each reading a tick late.
    sensor_lag_ticks = 1

    def __init__(self, bus: DynamixelBus, period: float, guard=None):
        """
        Args:
            bus: the motors (opened by the caller before the simulation starts).
            period: control period, s.
            guard: called with (state, torque_measured) right after each read and before anything
                is written; it raises to stop the run (a safety limit) within the same tick.
        """
        super().__init__()
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be positive, got {period}")
        self._bus = bus
        self._guard = guard
        self._actuation = self.DeclareVectorInputPort("actuation", 3)
        self._state_index = self.DeclareDiscreteState(6)
        self._torque_index = self.DeclareDiscreteState(3)
        self._current_index = self.DeclareDiscreteState(3)
        self.DeclareStateOutputPort("state", self._state_index)
        self.DeclareStateOutputPort("torque_measured", self._torque_index)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._read)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._read)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._write)
        self.set_name("hardware_finger")

    def current_written(self, context) -> np.ndarray:
        """Goal Currents written at the last tick, mA (3)."""
        return context.get_discrete_state(self._current_index).get_value().copy()

    def _read(self, context, state):
        x, tau = self._bus.read_state()
        if self._guard is not None:
            self._guard(x, tau)
        discrete = state.get_mutable_discrete_state()
        discrete.get_mutable_vector(self._state_index).SetFromVector(x)
        discrete.get_mutable_vector(self._torque_index).SetFromVector(tau)

    def _write(self, context, discrete_state):
        ma = self._bus.write_torques(self._actuation.Eval(context))
        discrete_state.get_mutable_vector(self._current_index).SetFromVector(ma.astype(float))
