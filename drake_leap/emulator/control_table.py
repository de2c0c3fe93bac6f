"""The XL330-M288-T control table, and ``MotorState``: one motor's registers and how it answers
reads and writes.

Addresses, sizes and defaults from the project's leap_hand.md; the other items follow the XL330
e-manual layout so that reads spanning them and writes to them behave sensibly. Value ranges are
enforced only where they matter here (IDs, modes, limits, goal registers).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from drake_leap.emulator.protocol import (
    ERR_ACCESS, ERR_DATA_LENGTH, ERR_DATA_LIMIT, ERR_DATA_RANGE, ERR_RESULT_FAIL, ERRBIT_ALERT, MAX_ID,
)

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
ADDR_EMULATOR_RATE = 56  # reserved on a real XL330; see CONTROL_TABLE
ADDR_SHUTDOWN = 63
ADDR_TORQUE_ENABLE = 64
ADDR_LED = 65
ADDR_STATUS_RETURN_LEVEL = 68
ADDR_REGISTERED_INSTRUCTION = 69
ADDR_HARDWARE_ERROR_STATUS = 70
ADDR_POSITION_D_GAIN = 80
ADDR_POSITION_I_GAIN = 82
ADDR_POSITION_P_GAIN = 84
ADDR_BUS_WATCHDOG = 98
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

# Operating Mode (11) values.
MODE_CURRENT = 0
MODE_VELOCITY = 1
MODE_POSITION = 3
MODE_EXTENDED_POSITION = 4
MODE_CURRENT_BASED_POSITION = 5
MODE_PWM = 16
EXTENDED_POSITION_RANGE = 1_048_575  # goal position limit (counts) in modes 4 and 5

# Hardware Error Status (70) and Shutdown (63) bits.
HW_ERROR_INPUT_VOLTAGE = 0x01
HW_ERROR_OVERHEATING = 0x04
HW_ERROR_ENCODER = 0x08
HW_ERROR_ELECTRICAL_SHOCK = 0x10
HW_ERROR_OVERLOAD = 0x20

_GOALS = (ADDR_GOAL_PWM, ADDR_GOAL_CURRENT, ADDR_GOAL_VELOCITY, ADDR_GOAL_POSITION)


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
    # Not an XL330 item: addresses 56-59 are reserved on the real motor (it reads 0 there). The
    # lock-step emulator tells the control rate it advances at here, in mHz (50 Hz: 50000). Read-only
    # on a motor: the chain takes a client's rate written here between runs (``MotorChainEmulator.take_rate``,
    # ``hardware.startup.tell_emulator_rate``).
    Item("emulator_rate_mhz", ADDR_EMULATOR_RATE, 4, False),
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
    Item("bus_watchdog", 98, 1, True, signed=True, low=0, high=127),  # -1 only when tripped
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
    bus_watchdog = _register(ADDR_BUS_WATCHDOG, 1, signed=True, doc="20 ms units; 0 off; -1 tripped.")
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
    def driving(self) -> bool:
        """Whether the motor acts on its goals: torque on and its bus watchdog not tripped."""
        return self.torque_enabled and self.bus_watchdog != -1

    def check_watchdog(self, silent_s: float) -> None:
        """Trips the Bus Watchdog (98 becomes -1: the motor stops, its goals turn read-only) if torque
        is on and no instruction packet came for longer than the watchdog's time (20 ms units)."""
        if self.torque_enabled and self.bus_watchdog > 0 and silent_s > self.bus_watchdog * 0.020:
            self.bus_watchdog = -1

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
        if item.address in _GOALS and self.bus_watchdog == -1:
            return ERR_DATA_RANGE  # a tripped watchdog makes the goals read-only until 98 is cleared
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
