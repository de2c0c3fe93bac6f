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

Control table: addresses, sizes and defaults from the project's leap_hand.md; the other items
follow the XL330 e-manual layout so that reads spanning them and writes to them behave sensibly.
Value ranges are enforced only where they matter here (IDs, modes, limits, goal registers).
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty
from collections.abc import Callable, Iterable
from dataclasses import dataclass

# --- Protocol 2.0 constants ---------------------------------------------------------------------

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 252
MAX_PACKET_LENGTH = 1024  # the SDK's own buffer size; longer LEN fields are garbage

INST_PING = 0x01
INST_READ = 0x02
INST_WRITE = 0x03
INST_REG_WRITE = 0x04
INST_ACTION = 0x05
INST_REBOOT = 0x08
INST_STATUS = 0x55
INST_SYNC_READ = 0x82
INST_SYNC_WRITE = 0x83
INST_FAST_SYNC_READ = 0x8A
INST_BULK_READ = 0x92
INST_BULK_WRITE = 0x93

ERR_RESULT_FAIL = 1
ERR_INSTRUCTION = 2
ERR_CRC = 3
ERR_DATA_RANGE = 4
ERR_DATA_LENGTH = 5
ERR_DATA_LIMIT = 6
ERR_ACCESS = 7
ERRBIT_ALERT = 0x80

# --- XL330 control table ------------------------------------------------------------------------

MODEL_NUMBER_XL330_M288 = 1200
FIRMWARE_VERSION = 52  # arbitrary: the real value depends on the unit
TABLE_SIZE = 148  # addresses 0..147 (the indirect-address area is not emulated)
EEPROM_END = 64  # items below this address are locked while torque is on

ADDR_MODEL_NUMBER = 0
ADDR_FIRMWARE_VERSION = 6
ADDR_ID = 7
ADDR_BAUD_RATE = 8
ADDR_RETURN_DELAY_TIME = 9
ADDR_OPERATING_MODE = 11
ADDR_TEMPERATURE_LIMIT = 31
ADDR_PWM_LIMIT = 36
ADDR_CURRENT_LIMIT = 38
ADDR_VELOCITY_LIMIT = 44
ADDR_MAX_POSITION_LIMIT = 48
ADDR_MIN_POSITION_LIMIT = 52
ADDR_SHUTDOWN = 63
ADDR_TORQUE_ENABLE = 64
ADDR_LED = 65
ADDR_STATUS_RETURN_LEVEL = 68
ADDR_REGISTERED_INSTRUCTION = 69
ADDR_HARDWARE_ERROR_STATUS = 70
ADDR_POSITION_D_GAIN = 80
ADDR_POSITION_I_GAIN = 82
ADDR_POSITION_P_GAIN = 84
ADDR_GOAL_PWM = 100
ADDR_GOAL_CURRENT = 102
ADDR_GOAL_VELOCITY = 104
ADDR_GOAL_POSITION = 116
ADDR_REALTIME_TICK = 120
ADDR_PRESENT_CURRENT = 126
ADDR_PRESENT_VELOCITY = 128
ADDR_PRESENT_POSITION = 132
ADDR_PRESENT_INPUT_VOLTAGE = 144
ADDR_PRESENT_TEMPERATURE = 146

MODE_CURRENT = 0
MODE_VELOCITY = 1
MODE_POSITION = 3
MODE_EXTENDED_POSITION = 4
MODE_CURRENT_BASED_POSITION = 5
MODE_PWM = 16
EXTENDED_POSITION_RANGE = 1_048_575  # goal position limit (counts) in modes 4 and 5

HW_ERROR_INPUT_VOLTAGE = 0x01
HW_ERROR_OVERHEATING = 0x04
HW_ERROR_ENCODER = 0x08
HW_ERROR_ELECTRICAL_SHOCK = 0x10
HW_ERROR_OVERLOAD = 0x20


@dataclass(frozen=True)
class Item:
    """One control-table item.

    Attributes:
        name: snake_case name.
        address: first byte.
        size: bytes (1, 2 or 4).
        writable: False for read-only items (model, status, present registers).
        default: power-on value.
        signed: two's complement value.
        low, high: inclusive valid range for writes (data range error outside), if any.
        choices: valid values for writes, if the valid set is not a range.
    """

    name: str
    address: int
    size: int
    writable: bool
    default: int = 0
    signed: bool = False
    low: int | None = None
    high: int | None = None
    choices: tuple[int, ...] | None = None


CONTROL_TABLE = (
    Item("model_number", 0, 2, False, MODEL_NUMBER_XL330_M288),
    Item("model_information", 2, 4, False),
    Item("firmware_version", 6, 1, False, FIRMWARE_VERSION),
    Item("id", 7, 1, True, 1, low=0, high=MAX_ID),
    Item("baud_rate", 8, 1, True, 1, low=0, high=6),
    Item("return_delay_time", 9, 1, True, 250, low=0, high=254),
    Item("drive_mode", 10, 1, True),
    Item("operating_mode", 11, 1, True, MODE_POSITION, choices=(0, 1, 3, 4, 5, 16)),
    Item("secondary_id", 12, 1, True, 255),
    Item("protocol_type", 13, 1, True, 2),
    Item("homing_offset", 20, 4, True, signed=True),
    Item("moving_threshold", 24, 4, True, 10),
    Item("temperature_limit", 31, 1, True, 70, low=0, high=100),
    Item("max_voltage_limit", 32, 2, True, 70),
    Item("min_voltage_limit", 34, 2, True, 35),
    Item("pwm_limit", 36, 2, True, 885, low=0, high=885),
    Item("current_limit", 38, 2, True, 1750, low=0, high=1750),
    Item("velocity_limit", 44, 4, True, 445, low=0, high=2047),
    Item("max_position_limit", 48, 4, True, 4095, low=0, high=4095),
    Item("min_position_limit", 52, 4, True, 0, low=0, high=4095),
    Item("shutdown", 63, 1, True, 53),
    Item("torque_enable", 64, 1, True, 0, low=0, high=1),
    Item("led", 65, 1, True, 0, low=0, high=1),
    Item("status_return_level", 68, 1, True, 2, low=0, high=2),
    Item("registered_instruction", 69, 1, False),
    Item("hardware_error_status", 70, 1, False),
    Item("velocity_i_gain", 76, 2, True),
    Item("velocity_p_gain", 78, 2, True),
    Item("position_d_gain", 80, 2, True, 0),
    Item("position_i_gain", 82, 2, True, 0),
    Item("position_p_gain", 84, 2, True, 400),
    Item("feedforward_2nd_gain", 88, 2, True),
    Item("feedforward_1st_gain", 90, 2, True),
    Item("bus_watchdog", 98, 1, True),
    Item("goal_pwm", 100, 2, True, signed=True),
    Item("goal_current", 102, 2, True, signed=True),
    Item("goal_velocity", 104, 4, True, signed=True),
    Item("profile_acceleration", 108, 4, True),
    Item("profile_velocity", 112, 4, True),
    Item("goal_position", 116, 4, True, signed=True),
    Item("realtime_tick", 120, 2, False),
    Item("moving", 122, 1, False),
    Item("moving_status", 123, 1, False),
    Item("present_pwm", 124, 2, False, signed=True),
    Item("present_current", 126, 2, False, signed=True),
    Item("present_velocity", 128, 4, False, signed=True),
    Item("present_position", 132, 4, False, signed=True),
    Item("velocity_trajectory", 136, 4, False, signed=True),
    Item("position_trajectory", 140, 4, False, signed=True),
    Item("present_input_voltage", 144, 2, False, 50),
    Item("present_temperature", 146, 1, False, 30),
    Item("backup_ready", 147, 1, False),
)


def _item_per_byte(items: Iterable[Item]) -> tuple[Item | None, ...]:
    """Map every table byte to the item covering it (None for reserved bytes)."""
    owner: list[Item | None] = [None] * TABLE_SIZE
    for item in items:
        for address in range(item.address, item.address + item.size):
            owner[address] = item
    return tuple(owner)


_ITEM_AT_BYTE = _item_per_byte(CONTROL_TABLE)


# --- Pure packet arithmetic ---------------------------------------------------------------------


def _make_crc_table() -> tuple[int, ...]:
    """CRC-16/BUYPASS (poly 0x8005, MSB first) of every byte value, by the bitwise definition."""
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = (crc << 1) ^ 0x8005 if crc & 0x8000 else crc << 1
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _make_crc_table()


def crc16(data: bytes | bytearray, crc: int = 0) -> int:
    """Protocol 2.0 CRC: polynomial 0x8005, init 0, not reflected, no final xor.

    Args:
        data: bytes from the first header byte to the last parameter (as sent, i.e. stuffed).
        crc: running CRC to continue from (0 to start).

    Returns:
        The 16-bit CRC (sent low byte first).
    """
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[((crc >> 8) ^ byte) & 0xFF]
    return crc


def stuff(body: bytes | bytearray) -> bytes:
    """Byte-stuff an instruction/status body: every ``FF FF FD`` becomes ``FF FF FD FD``.

    Args:
        body: instruction (or 0x55) byte followed by the parameters.

    Returns:
        The stuffed body, so no header can appear inside a packet.
    """
    out = bytearray()
    for i, byte in enumerate(body):
        out.append(byte)
        if byte == 0xFD and i >= 2 and body[i - 1] == 0xFF and body[i - 2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes | bytearray) -> bytes:
    """Undo ``stuff``: drop the extra ``FD`` of every ``FF FF FD FD``.

    Args:
        body: stuffed instruction/status body (between LEN and CRC).

    Returns:
        The original body.
    """
    out = bytearray()
    i = 0
    while i < len(body):
        out.append(body[i])
        # Look back in the stuffed input, as the stuffing rule was applied to the input bytes.
        if i >= 2 and body[i - 2 : i + 2] == b"\xff\xff\xfd\xfd":
            i += 2
        else:
            i += 1
    return bytes(out)


def build_packet(packet_id: int, instruction: int, params: bytes | bytearray = b"") -> bytes:
    """Frame a Protocol 2.0 packet: header, ID, LEN, stuffed body, CRC.

    Args:
        packet_id: destination (instruction) or source (status) ID.
        instruction: instruction byte, or 0x55 for a status packet.
        params: unstuffed parameters (for a status packet: ERR followed by the data).

    Returns:
        The packet as sent on the wire.
    """
    body = stuff(bytes([instruction]) + bytes(params))
    length = len(body) + 2  # LEN counts the CRC as well
    frame = HEADER + bytes([packet_id, length & 0xFF, length >> 8]) + body
    crc = crc16(frame)
    return frame + bytes([crc & 0xFF, crc >> 8])


def build_status(motor_id: int, error: int, data: bytes | bytearray = b"") -> bytes:
    """Frame a status packet: ``FF FF FD 00 ID LEN 55 ERR data CRC``.

    Args:
        motor_id: replying motor.
        error: ERR byte (alert bit 0x80 included by the caller).
        data: returned data (unstuffed).

    Returns:
        The packet as sent on the wire.
    """
    return build_packet(motor_id, INST_STATUS, bytes([error]) + bytes(data))


def build_fast_sync_status(
    parts: list[tuple[int, int, bytes]], data_length: int, n_expected: int | None = None
) -> bytes:
    """Frame a FAST_SYNC_READ reply: one packet from ID 0xFE carrying every motor's data.

    Layout: ``FF FF FD 00 FE LEN 55`` then per motor ``ERR ID data[data_length] CRC_L CRC_H``, each
    CRC being the running CRC of the packet up to it (so the last one is the packet CRC). The body
    is not stuffed (each motor appends its part on the wire; the SDK does not unstuff it).

    Args:
        parts: (ERR, ID, data) per motor in request order; data is ``data_length`` bytes.
        data_length: bytes of data per motor.
        n_expected: motors the request named; LEN is written for all of them, so a chain missing a
            motor sends a truncated packet (as a real chain does when a motor stays silent).

    Returns:
        The bytes sent on the wire.
    """
    n = len(parts) if n_expected is None else n_expected
    length = 1 + n * (data_length + 4)
    out = bytearray(HEADER + bytes([BROADCAST_ID, length & 0xFF, length >> 8, INST_STATUS]))
    for error, motor_id, data in parts:
        out += bytes([error, motor_id]) + bytes(data)
        crc = crc16(out)
        out += bytes([crc & 0xFF, crc >> 8])
    return bytes(out)


@dataclass(frozen=True)
class Packet:
    """A received instruction packet.

    Attributes:
        id: destination ID (0xFE broadcast).
        instruction: instruction byte.
        params: unstuffed parameters.
    """

    id: int
    instruction: int
    params: bytes


def split_packet(buf: bytes | bytearray) -> tuple[Packet | None, int]:
    """Take the first valid packet off the front of a byte stream.

    Args:
        buf: bytes received so far.

    Returns:
        (packet, n): drop ``n`` bytes from the front of ``buf``. ``packet`` is None if those bytes
        were garbage or a packet with a bad CRC (dropped silently, as a real motor does); ``(None,
        0)`` means more bytes are needed.
    """
    start = buf.find(HEADER)
    if start < 0:
        # Keep a trailing partial header (FF, FF FF, FF FF FD): the rest may still come.
        keep = next((k for k in (3, 2, 1) if bytes(buf[-k:]) == HEADER[:k]), 0)
        return None, len(buf) - keep
    if start > 0:
        return None, start
    if len(buf) < 7:
        return None, 0
    length = buf[5] | buf[6] << 8
    if length < 3 or length > MAX_PACKET_LENGTH:
        return None, 1  # impossible LEN: not a real header, resync after its first byte
    total = 7 + length
    if len(buf) < total:
        return None, 0
    if crc16(buf[: total - 2]) != buf[total - 2] | buf[total - 1] << 8:
        # Drop only the header's first byte: stuffing guarantees no header inside a body, so the
        # next header found is the next packet even if LEN itself was corrupted.
        return None, 1
    body = unstuff(buf[7 : total - 2])
    return Packet(buf[4], body[0], body[1:]), total


def _u16(data: bytes, offset: int) -> int:
    """Little-endian unsigned 16-bit value at ``offset``."""
    return data[offset] | data[offset + 1] << 8


def _covers(address: int, length: int, item_address: int) -> bool:
    """Whether the byte range [address, address + length) includes ``item_address``."""
    return address <= item_address < address + length


# --- One motor ----------------------------------------------------------------------------------


def _register(address: int, size: int, signed: bool = False, doc: str = "") -> property:
    """A property reading/writing one control-table item of a ``MotorState`` (no checks)."""

    def fget(self: MotorState) -> int:
        return self.get(address, size, signed)

    def fset(self: MotorState, value: int) -> None:
        self.set(address, size, int(value))

    return property(fget, fset, doc=doc)


class MotorState:
    """One XL330's control table, with raw access for physics and checked protocol access.

    ``get``/``set`` and the properties are raw (the motor's own view: physics writes present
    registers with them). ``read``/``write`` are what a Protocol 2.0 READ/WRITE does, with the
    device's checks and error codes.

    Attributes:
        table: the control table, ``TABLE_SIZE`` bytes, little-endian items.
        pending_write: (address, data) stored by REG_WRITE until ACTION, or None.
    """

    def __init__(self, motor_id: int, present_position: int = 2048):
        """Power on with factory defaults.

        Args:
            motor_id: bus ID (0..252), stored at address 7.
            present_position: initial encoder count (2048: the LEAP open pose, motor angle pi).
        """
        if not 0 <= motor_id <= MAX_ID:
            raise ValueError(f"motor ID {motor_id} outside 0..{MAX_ID}")
        self.table = bytearray(TABLE_SIZE)
        for item in CONTROL_TABLE:
            self.set(item.address, item.size, item.default)
        self.set(ADDR_ID, 1, motor_id)
        self.present_position = present_position
        self.pending_write: tuple[int, bytes] | None = None
        self._reset_ram()

    def __repr__(self) -> str:
        return (
            f"MotorState(id={self.id}, mode={self.operating_mode}, torque={self.torque_enabled}, "
            f"goal_current={self.goal_current}, present_position={self.present_position}, "
            f"hardware_error=0x{self.hardware_error:02x})"
        )

    def get(self, address: int, size: int, signed: bool = False) -> int:
        """Value of ``size`` bytes at ``address`` (little-endian)."""
        return int.from_bytes(self.table[address : address + size], "little", signed=signed)

    def set(self, address: int, size: int, value: int) -> None:
        """Store ``value`` in ``size`` bytes at ``address`` (little-endian; negatives wrap)."""
        self.table[address : address + size] = (value & ((1 << 8 * size) - 1)).to_bytes(
            size, "little"
        )

    id = _register(ADDR_ID, 1, doc="Bus ID.")
    operating_mode = _register(ADDR_OPERATING_MODE, 1, doc="3 position, 5 current-based.")
    current_limit = _register(ADDR_CURRENT_LIMIT, 2, doc="mA.")
    velocity_limit = _register(ADDR_VELOCITY_LIMIT, 4, doc="0.229 rpm.")
    pwm_limit = _register(ADDR_PWM_LIMIT, 2)
    max_position_limit = _register(ADDR_MAX_POSITION_LIMIT, 4)
    min_position_limit = _register(ADDR_MIN_POSITION_LIMIT, 4)
    shutdown = _register(ADDR_SHUTDOWN, 1, doc="Hardware-error bits that switch torque off.")
    status_return_level = _register(ADDR_STATUS_RETURN_LEVEL, 1, doc="0 ping only, 1 reads, 2 all.")
    hardware_error = _register(ADDR_HARDWARE_ERROR_STATUS, 1, doc="Hardware Error Status bits.")
    position_d_gain = _register(ADDR_POSITION_D_GAIN, 2, doc="KPD = value / 16.")
    position_i_gain = _register(ADDR_POSITION_I_GAIN, 2, doc="KPI = value / 65536.")
    position_p_gain = _register(ADDR_POSITION_P_GAIN, 2, doc="KPP = value / 128.")
    goal_pwm = _register(ADDR_GOAL_PWM, 2, signed=True)
    goal_current = _register(ADDR_GOAL_CURRENT, 2, signed=True, doc="mA, signed.")
    goal_velocity = _register(ADDR_GOAL_VELOCITY, 4, signed=True, doc="0.229 rpm, signed.")
    goal_position = _register(ADDR_GOAL_POSITION, 4, signed=True, doc="Counts (4096 / rev).")
    present_current = _register(ADDR_PRESENT_CURRENT, 2, signed=True, doc="mA, signed.")
    present_velocity = _register(ADDR_PRESENT_VELOCITY, 4, signed=True, doc="0.229 rpm, signed.")
    present_position = _register(ADDR_PRESENT_POSITION, 4, signed=True, doc="Counts, signed.")
    present_input_voltage = _register(ADDR_PRESENT_INPUT_VOLTAGE, 2, doc="0.1 V.")
    present_temperature = _register(ADDR_PRESENT_TEMPERATURE, 1, doc="deg C.")

    @property
    def torque_enabled(self) -> bool:
        """Torque Enable (address 64)."""
        return bool(self.table[ADDR_TORQUE_ENABLE])

    @torque_enabled.setter
    def torque_enabled(self, on: bool) -> None:
        self.table[ADDR_TORQUE_ENABLE] = int(bool(on))

    @property
    def in_shutdown(self) -> bool:
        """Whether a hardware error named in Shutdown (63) holds torque off until reboot."""
        return bool(self.hardware_error & self.shutdown)

    def status_error(self, error: int = 0) -> int:
        """Status ERR byte: ``error`` plus the alert bit while a hardware error is set."""
        return error | (ERRBIT_ALERT if self.hardware_error else 0)

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        """Protocol READ of ``length`` bytes at ``address``.

        Returns:
            (error number, data); data is empty on error.
        """
        if length == 0:
            return ERR_DATA_LENGTH, b""
        if address + length > TABLE_SIZE:
            return ERR_DATA_RANGE, b""
        return 0, bytes(self.table[address : address + length])

    def check_write(self, address: int, data: bytes) -> int:
        """Error number a protocol WRITE of ``data`` at ``address`` would get (0: accepted).

        Whole items only; read-only, reserved and (with torque on) EEPROM bytes are refused;
        values are checked against their range and against the motor's limits.
        """
        end = address + len(data)
        if not data:
            return ERR_DATA_LENGTH
        if end > TABLE_SIZE:
            return ERR_DATA_RANGE
        pos = address
        while pos < end:
            item = _ITEM_AT_BYTE[pos]
            if item is None or not item.writable:
                return ERR_ACCESS
            if item.address != pos or pos + item.size > end:
                return ERR_DATA_LENGTH  # part of a multi-byte item
            if item.address < EEPROM_END and self.torque_enabled:
                return ERR_ACCESS  # EEPROM lock
            raw = data[pos - address : pos - address + item.size]
            error = self._check_value(item, int.from_bytes(raw, "little", signed=item.signed))
            if error:
                return error
            pos += item.size
        return 0

    def write(self, address: int, data: bytes) -> int:
        """Protocol WRITE: apply ``data`` at ``address`` if ``check_write`` accepts it.

        Returns:
            The error number (0: written). A refused write changes nothing.
        """
        error = self.check_write(address, data)
        if not error:
            self.table[address : address + len(data)] = data
        return error

    def reboot(self) -> None:
        """REBOOT: RAM back to power-on values (torque off, hardware error cleared); EEPROM kept."""
        self._reset_ram()

    def _reset_ram(self) -> None:
        """Power-on RAM: defaults up to the present registers, which stay physical measurements."""
        for item in CONTROL_TABLE:
            if EEPROM_END <= item.address < ADDR_REALTIME_TICK:
                self.set(item.address, item.size, item.default)
        self.goal_position = self.present_position  # so enabling torque does not jump
        self.pending_write = None

    def _check_value(self, item: Item, value: int) -> int:
        """Error number for writing ``value`` to ``item`` (0 if valid)."""
        if item.choices is not None and value not in item.choices:
            return ERR_DATA_RANGE
        if item.low is not None and not item.low <= value <= item.high:
            return ERR_DATA_RANGE
        limits = self._limits(item.address)
        if limits is not None and not limits[0] <= value <= limits[1]:
            return ERR_DATA_LIMIT
        if item.address == ADDR_TORQUE_ENABLE and value and self.in_shutdown:
            return ERR_RESULT_FAIL  # torque stays off after a shutdown until REBOOT
        return 0

    def _limits(self, address: int) -> tuple[int, int] | None:
        """Limit (inclusive) a goal register's value must respect, from the EEPROM limits."""
        if address == ADDR_GOAL_CURRENT:
            return -self.current_limit, self.current_limit
        if address == ADDR_GOAL_VELOCITY:
            return -self.velocity_limit, self.velocity_limit
        if address == ADDR_GOAL_PWM:
            return -self.pwm_limit, self.pwm_limit
        if address == ADDR_GOAL_POSITION:
            if self.operating_mode == MODE_POSITION:
                return self.min_position_limit, self.max_position_limit
            if self.operating_mode in (MODE_EXTENDED_POSITION, MODE_CURRENT_BASED_POSITION):
                return -EXTENDED_POSITION_RANGE, EXTENDED_POSITION_RANGE
        return None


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


# --- The chain ----------------------------------------------------------------------------------

_READ_INSTRUCTIONS = (INST_READ, INST_SYNC_READ, INST_FAST_SYNC_READ, INST_BULK_READ)
_STALE_S = 0.25  # an incomplete packet with no new byte for this long is garbage
_IDLE_S = 0.5  # select timeout when idle (stop/vanish also wake the loop through a pipe)


class MotorChainEmulator:
    """A chain of XL330 motors on one Protocol 2.0 bus, served on a Linux pseudo-terminal.

    A background thread reads instruction packets from the pty master and answers as the motors
    would. The emulator keeps the slave side open itself, so the SDK may close and reopen the
    port (``setBaudRate`` does) without the master seeing EIO.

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
        period: physics time step (s).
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
        self.physics: Physics = physics or hold_position
        self.lockstep = lockstep
        self.period = float(period)
        self.ticks = 0
        self._lock = threading.RLock()
        self._drop = 0
        self._corrupt = 0
        self._silent: set[int] = set()
        self._goal_current_written = False
        self._errors: list[BaseException] = []
        self._threads: list[threading.Thread] = []
        self._stop = threading.Event()
        self._vanish = threading.Event()
        self._closed = False
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # bytes pass unmodified (no echo, no CR/LF mapping)
        os.set_blocking(self._master, False)
        self.port_path: str = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()

    # Life cycle

    def start(self) -> MotorChainEmulator:
        """Start serving (and the real-time physics thread if not lock-step)."""
        if self._threads:
            raise RuntimeError("emulator already started")
        if self._closed:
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
        self._wake()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._close_pty()
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
        self._wake_r = self._wake_w = -1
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
        self._wake()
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

    def _wake(self) -> None:
        """Interrupt the serving loop's select."""
        try:
            os.write(self._wake_w, b"x")
        except OSError:
            pass

    def _close_pty(self) -> None:
        """Close both pty ends once."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            for fd in (self._master, self._slave):
                try:
                    os.close(fd)
                except OSError:
                    pass

    def _serve(self) -> None:
        """Read the byte stream, answer each valid packet, until stopped or vanished."""
        buf = bytearray()
        last_rx = time.monotonic()
        while not (self._stop.is_set() or self._vanish.is_set()):
            ready, _, _ = select.select([self._master, self._wake_r], [], [],
                                        _STALE_S if buf else _IDLE_S)
            if self._wake_r in ready:
                os.read(self._wake_r, 64)
                continue
            if not ready:
                if buf and time.monotonic() - last_rx >= _STALE_S:
                    del buf[:1]  # an incomplete packet that never finished
                    self._consume(buf)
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
            self._consume(buf)

    def _consume(self, buf: bytearray) -> None:
        """Handle every complete packet at the front of ``buf`` (removing them)."""
        while buf:
            packet, n = split_packet(buf)
            del buf[:n]
            if packet is not None:
                self._send(self._process(packet))
            elif n == 0:
                return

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
            self._write_master(reply)

    def _write_master(self, data: bytes) -> None:
        """Write to the pty master; if nobody reads the slave the bytes are lost, like on a bus."""
        view = memoryview(data)
        while view:
            try:
                n = os.write(self._master, view)
            except (BlockingIOError, OSError):
                return
            view = view[n:]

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

    # Protocol

    def _process(self, packet: Packet) -> list[bytes]:
        """Execute one instruction packet; returns the status packets to send, in order."""
        handler = self._HANDLERS.get(packet.instruction, MotorChainEmulator._on_unknown)
        with self._lock:
            self._goal_current_written = False
            replies = handler(self, packet)
            if self.lockstep and self._goal_current_written:
                self.step()
            return replies

    def _listening(self, motor_id: int) -> MotorState | None:
        """The motor with that ID if it is on the bus and not silenced."""
        if motor_id in self._silent:
            return None
        return self.motors.get(motor_id)

    def _targets(self, packet_id: int) -> list[MotorState]:
        """Motors an instruction addressed to ``packet_id`` reaches (all for broadcast)."""
        if packet_id == BROADCAST_ID:
            return [self.motors[i] for i in sorted(self.motors) if i not in self._silent]
        motor = self._listening(packet_id)
        return [] if motor is None else [motor]

    @staticmethod
    def _answers(motor: MotorState, instruction: int) -> bool:
        """Status Return Level: 0 answers PING only, 1 also reads, 2 everything."""
        level = motor.status_return_level
        if instruction == INST_PING:
            return True
        return level >= 2 or (level == 1 and instruction in _READ_INSTRUCTIONS)

    @staticmethod
    def _status(motor: MotorState, error: int, data: bytes = b"") -> bytes:
        """Status packet from ``motor``, with the alert bit if it has a hardware error."""
        return build_status(motor.id, motor.status_error(error), data)

    def _write(self, motor: MotorState, address: int, data: bytes) -> int:
        """Checked write, noting Goal Current writes (for lock-step) and ID changes."""
        if _covers(address, len(data), ADDR_GOAL_CURRENT):
            self._goal_current_written = True
        old_id = motor.id
        error = motor.write(address, data)
        if not error and motor.id != old_id:
            # Re-key in place: physics holds a reference to this dict.
            by_id = {m.id: m for m in self.motors.values()}
            self.motors.clear()
            self.motors.update(by_id)
        return error

    def _on_ping(self, packet: Packet) -> list[bytes]:
        # Broadcast ping: every motor answers, in ID order (real motors wait ID x 3 ms each).
        return [self._status(m, 0, bytes(m.table[0:2]) + bytes(m.table[6:7]))
                for m in self._targets(packet.id)]

    def _on_read(self, packet: Packet) -> list[bytes]:
        motor = self._listening(packet.id)
        if motor is None or not self._answers(motor, INST_READ):
            return []
        if len(packet.params) != 4:
            return [self._status(motor, ERR_DATA_LENGTH)]
        error, data = motor.read(_u16(packet.params, 0), _u16(packet.params, 2))
        return [self._status(motor, error, data)]

    def _on_write(self, packet: Packet) -> list[bytes]:
        replies = []
        for motor in self._targets(packet.id):
            # Reply as addressed: with the Status Return Level and ID the packet found (so writes
            # to either are answered; whether real firmware does so is not documented here).
            answers = packet.id != BROADCAST_ID and self._answers(motor, INST_WRITE)
            motor_id = motor.id
            if len(packet.params) < 3:
                error = ERR_DATA_LENGTH
            else:
                error = self._write(motor, _u16(packet.params, 0), packet.params[2:])
            if answers:
                replies.append(build_status(motor_id, motor.status_error(error)))
        return replies

    def _on_reg_write(self, packet: Packet) -> list[bytes]:
        replies = []
        for motor in self._targets(packet.id):
            if len(packet.params) < 3:
                error = ERR_DATA_LENGTH
            else:
                address, data = _u16(packet.params, 0), packet.params[2:]
                error = motor.check_write(address, data)
                if not error:
                    motor.pending_write = (address, data)
                    motor.table[ADDR_REGISTERED_INSTRUCTION] = 1
            if packet.id != BROADCAST_ID and self._answers(motor, INST_REG_WRITE):
                replies.append(self._status(motor, error))
        return replies

    def _on_action(self, packet: Packet) -> list[bytes]:
        replies = []
        for motor in self._targets(packet.id):
            answers = packet.id != BROADCAST_ID and self._answers(motor, INST_ACTION)
            error = 0
            if motor.pending_write is not None:
                address, data = motor.pending_write
                motor.pending_write = None
                motor.table[ADDR_REGISTERED_INSTRUCTION] = 0
                error = self._write(motor, address, data)
            if answers:
                replies.append(self._status(motor, error))
        return replies

    def _on_reboot(self, packet: Packet) -> list[bytes]:
        replies = []
        for motor in self._targets(packet.id):
            # The reply goes out before the motor restarts.
            if packet.id != BROADCAST_ID and self._answers(motor, INST_REBOOT):
                replies.append(self._status(motor, 0))
            motor.reboot()
        return replies

    def _on_sync_read(self, packet: Packet) -> list[bytes]:
        if packet.id != BROADCAST_ID or len(packet.params) < 5:
            return []
        address, length = _u16(packet.params, 0), _u16(packet.params, 2)
        replies = []
        for motor_id in packet.params[4:]:  # replies in request order
            motor = self._listening(motor_id)
            if motor is not None and self._answers(motor, INST_SYNC_READ):
                error, data = motor.read(address, length)
                replies.append(self._status(motor, error, data))
        return replies

    def _on_fast_sync_read(self, packet: Packet) -> list[bytes]:
        if packet.id != BROADCAST_ID or len(packet.params) < 5:
            return []
        address, length = _u16(packet.params, 0), _u16(packet.params, 2)
        ids = packet.params[4:]
        parts = []
        for motor_id in ids:
            motor = self._listening(motor_id)
            if motor is None or not self._answers(motor, INST_FAST_SYNC_READ):
                break  # the motors after a silent one wait for it: the packet stays truncated
            error, data = motor.read(address, length)
            parts.append((motor.status_error(error), motor.id, data.ljust(length, b"\0")))
        if not parts:
            return []
        return [build_fast_sync_status(parts, length, len(ids))]

    def _on_bulk_read(self, packet: Packet) -> list[bytes]:
        params = packet.params
        if packet.id != BROADCAST_ID or not params or len(params) % 5:
            return []
        replies = []
        for i in range(0, len(params), 5):
            motor = self._listening(params[i])
            if motor is not None and self._answers(motor, INST_BULK_READ):
                error, data = motor.read(_u16(params, i + 1), _u16(params, i + 3))
                replies.append(self._status(motor, error, data))
        return replies

    def _on_sync_write(self, packet: Packet) -> list[bytes]:
        params = packet.params
        if packet.id != BROADCAST_ID or len(params) < 4:
            return []
        address, length = _u16(params, 0), _u16(params, 2)
        stride = 1 + length
        if length == 0 or (len(params) - 4) % stride:
            return []  # malformed: no motor can tell where its data is
        for i in range(4, len(params), stride):
            motor = self._listening(params[i])
            if motor is not None:
                self._write(motor, address, params[i + 1 : i + stride])
        return []

    def _on_bulk_write(self, packet: Packet) -> list[bytes]:
        params = packet.params
        if packet.id != BROADCAST_ID:
            return []
        i = 0
        while i + 5 <= len(params):
            address, length = _u16(params, i + 1), _u16(params, i + 3)
            data = params[i + 5 : i + 5 + length]
            if len(data) < length:
                break  # truncated entry
            motor = self._listening(params[i])
            if motor is not None:
                self._write(motor, address, data)
            i += 5 + length
        return []

    def _on_unknown(self, packet: Packet) -> list[bytes]:
        motor = self._listening(packet.id)
        if motor is None or not self._answers(motor, packet.instruction):
            return []
        return [self._status(motor, ERR_INSTRUCTION)]

    _HANDLERS = {
        INST_PING: _on_ping,
        INST_READ: _on_read,
        INST_WRITE: _on_write,
        INST_REG_WRITE: _on_reg_write,
        INST_ACTION: _on_action,
        INST_REBOOT: _on_reboot,
        INST_SYNC_READ: _on_sync_read,
        INST_FAST_SYNC_READ: _on_fast_sync_read,
        INST_SYNC_WRITE: _on_sync_write,
        INST_BULK_READ: _on_bulk_read,
        INST_BULK_WRITE: _on_bulk_write,
    }
