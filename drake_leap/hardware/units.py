"""XL330 facts and the pure conversions between control-table units and the model's (rad, rad/s, N·m).

No I/O here: the bus uses these to talk to the motors and the emulator's physics uses the same
functions, so both sides agree exactly. Facts from the XL330-M288-T's e-Manual (control table).

Conventions (LEAP): raw motor angle = counts · 2π/4096, π is the open pose; the model's joint angle
is ``sign · (motor angle − offset)``. Torque is estimated as Present Current × torque constant (the
XL330 measures current at its supply input, so this includes ~17 mA of standby current).
"""

import math

# --- XL330 facts --------------------------------------------------------------------------------

COUNTS_PER_REV = 4096
RAD_PER_COUNT = 2.0 * math.pi / COUNTS_PER_REV
VELOCITY_UNIT_RAD_S = 0.229 * 2.0 * math.pi / 60.0  # one Present Velocity unit (0.229 rpm), rad/s
MODEL_NUMBER_XL330_M288 = 1200
XL330_CURRENT_LIMIT_MA = 1750  # the Current Limit register's maximum
# The LEAP hands' motors: the Lite's XL330-M288-T and the full hand's XC330-M288-T (same control
# table items used here): key -> (model number, name, Current Limit maximum in mA).
MOTOR_MODELS = {"xl330": (1200, "XL330-M288-T", 1750), "xc330": (1240, "XC330-M288-T", 2352)}
XL330_BAUD_RATES = (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000)
EXTENDED_POSITION_RANGE = 1_048_575  # Goal Position limit in current-based position mode, counts
MAX_ID = 252
WATCHDOG_UNIT_MS = 20
WATCHDOG_MAX = 127  # 2.54 s: the watchdog while the run is being set up, before the first tick
RETURN_DELAY_UNIT_US = 2
RETURN_DELAY_MAX = 254


def watchdog_units(ms) -> int:
    """Bus Watchdog register value for a timeout of ``ms`` (rounded up to 20 ms; 0 is off)."""
    return 0 if ms == 0 else min(WATCHDOG_MAX, max(1, math.ceil(ms / WATCHDOG_UNIT_MS - 1e-9)))
BROADCAST_ID = 0xFE

# --- Control table (the items the host uses) ----------------------------------------------------

ADDR_RETURN_DELAY_TIME = 9  # EEPROM, 2 µs units; the factory 250 (500 µs) per reply caps the loop
ADDR_OPERATING_MODE = 11
ADDR_CURRENT_LIMIT = 38
ADDR_TORQUE_ENABLE = 64
ADDR_HARDWARE_ERROR_STATUS = 70
ADDR_BUS_WATCHDOG = 98  # RAM, 20 ms units, 1..127; 0 off (clears a watchdog error), -1 tripped
ADDR_GOAL_CURRENT = 102
ADDR_GOAL_POSITION = 116
ADDR_PRESENT_CURRENT = 126  # then Present Velocity (128, 4 B) and Present Position (132, 4 B)
ADDR_PRESENT_POSITION = 132
# Reserved on a real XL330 (reads 0); the project's emulator tells its tick rate there, in mHz.
ADDR_EMULATOR_RATE = 56
STATE_READ_LENGTH = 10

MODE_CURRENT = 0
MODE_CURRENT_BASED_POSITION = 5

ADDRESS_NAMES = {
    ADDR_OPERATING_MODE: "Operating Mode",
    ADDR_TORQUE_ENABLE: "Torque Enable",
    ADDR_RETURN_DELAY_TIME: "Return Delay Time",
    ADDR_BUS_WATCHDOG: "Bus Watchdog",
    ADDR_GOAL_CURRENT: "Goal Current",
    ADDR_GOAL_POSITION: "Goal Position",
    ADDR_EMULATOR_RATE: "the emulator's rate (mHz)",
}
_HARDWARE_ERROR_BITS = {
    0x01: "input voltage",
    0x04: "overheating",
    0x08: "motor encoder",
    0x10: "electrical shock",
    0x20: "overload",
}


# --- Conversions --------------------------------------------------------------------------------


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


# --- Register values ----------------------------------------------------------------------------


def hardware_error_text(bits: int) -> str:
    """Names of the set bits of Hardware Error Status (address 70), e.g. "overload"."""
    names = [name for bit, name in _HARDWARE_ERROR_BITS.items() if bits & bit]
    unknown = bits & ~sum(_HARDWARE_ERROR_BITS)
    if unknown:
        names.append(f"unknown bits 0x{unknown:02x}")
    return ", ".join(names)


def decode_signed(data: bytes, start: int, size: int) -> int:
    """Little-endian two's-complement value of ``size`` bytes at ``start``."""
    return int.from_bytes(bytes(data[start : start + size]), "little", signed=True)


def decode_state(data: bytes):
    """(present current mA, present velocity units, present position counts) from the 10 bytes at 126."""
    return decode_signed(data, 0, 2), decode_signed(data, 2, 4), decode_signed(data, 6, 4)
