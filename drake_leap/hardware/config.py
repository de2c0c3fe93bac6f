"""The hand's wiring and limits: ``HardwareConfig``, a typed YAML schema (loaded with Drake's
``yaml_load_typed``), its validation, and ``load_hardware_config``."""

import math
import os
from dataclasses import dataclass, field
from typing import List, Optional

from pydrake.common.yaml import yaml_load_typed

from drake_leap.hardware.units import (
    EXTENDED_POSITION_RANGE, MAX_ID, MOTOR_MODELS, RAD_PER_COUNT, RETURN_DELAY_MAX, RETURN_DELAY_UNIT_US,
    WATCHDOG_MAX, WATCHDOG_UNIT_MS, XL330_BAUD_RATES,
)
from drake_leap.typed_yaml import read_yaml_mapping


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
        motor: the motors' type, "xl330" (LEAP Hand Lite) or "xc330" (full LEAP Hand): start-up
            checks the model number each motor reports against it.
        bus_watchdog_ms: the motors stop driving by themselves when no packet reaches them for this
            long (Bus Watchdog, 20 ms steps up to 2540; 0 switches it off): after a crash, a SIGKILL
            or a pulled cable. Set at the first control tick (2.54 s while the run is set up);
            cleared at the end. Several control periods, so that one late tick does not trip it.
        return_delay_time_us: written to each motor's Return Delay Time at start-up if given (0..508
            µs, 2 µs steps). The factory 500 µs per reply caps the loop near 180 Hz: 0 is advised.
        max_lateness_periods: the calibration's sweeps (excitation scheduled at their rate) stop when
            3 ticks in a row run later than this many control periods behind the wall clock (0 < value ≤ 2).
        max_command_age_ms: a real-time run stops when the motors have held a command this long (a
            stalled computer): later ticks are absorbed, the observer integrating over the time each
            really took. Below the Bus Watchdog (when on), so that the run, not the watchdog, stops them.
        max_read_delay_periods: a paced run is refused at start-up when a tick's read takes longer
            than this many control periods (median of 5). 0.5 (10 ms at 50 Hz): the controller acts
            on the state predicted for when its command arrives; on the emulator with
            ``--usb-latency-ms``, quiet, the press kept its depth to reads of 0.8 of a period, but
            from half a period on the tick's read, compute and write overran it; a loaded machine
            holds less (docs/hardware.md). 0 < value ≤ 1.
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
    motor: str = "xl330"

    @property
    def model_number(self) -> int:
        return MOTOR_MODELS[self.motor][0]

    @property
    def motor_name(self) -> str:
        return MOTOR_MODELS[self.motor][1]
    bus_watchdog_ms: float = 100.0
    return_delay_time_us: Optional[float] = None
    max_lateness_periods: float = 0.5
    max_command_age_ms: float = 60.0
    max_read_delay_periods: float = 0.5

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
        if self.motor not in MOTOR_MODELS:
            raise ValueError(f"motor: unknown type {self.motor!r} (known: {', '.join(MOTOR_MODELS)})")
        max_limit = MOTOR_MODELS[self.motor][2]
        kt = self.torque_constant_nm_per_a
        if not (math.isfinite(kt) and 0.1 <= kt <= 1.0):  # XL330 0.35, XC330 0.52 (stall figures); ±3x is a typo
            raise ValueError(f"torque_constant_nm_per_a: must be 0.1 to 1.0 N·m/A (XL330-M288 0.354, XC330-M288 0.517), got {kt:g}")
        for key in ("current_limit_ma", "held_current_limit_ma"):
            value = getattr(self, key)
            if not (math.isfinite(value) and 1 <= value <= max_limit):
                raise ValueError(f"{key}: must be in 1..{max_limit} mA ({self.motor_name} Current Limit), got {value}")
        if not (isinstance(self.retries, int) and 0 <= self.retries <= 10):
            raise ValueError(f"retries: must be an integer in 0..10, got {self.retries}")
        most = WATCHDOG_MAX * WATCHDOG_UNIT_MS
        if not (math.isfinite(self.bus_watchdog_ms) and 0 <= self.bus_watchdog_ms <= most):
            raise ValueError(f"bus_watchdog_ms: must be in 0..{most} ms (0: off), got {self.bus_watchdog_ms}")
        late = self.max_lateness_periods
        if not (isinstance(late, (int, float)) and math.isfinite(late) and 0 < late <= 2):
            raise ValueError(f"max_lateness_periods: must be in (0, 2] control periods, got {late}")
        age = self.max_command_age_ms
        if not (isinstance(age, (int, float)) and math.isfinite(age) and 0 < age <= (self.bus_watchdog_ms or most)):
            raise ValueError(f"max_command_age_ms: must be in (0, {self.bus_watchdog_ms or most:g}] ms "
                             f"(at most bus_watchdog_ms, when it is on), got {age}")
        most_delay = self.max_read_delay_periods
        if not (isinstance(most_delay, (int, float)) and math.isfinite(most_delay) and 0 < most_delay <= 1):
            raise ValueError(f"max_read_delay_periods: must be in (0, 1] control periods, got {most_delay}")
        delay = self.return_delay_time_us
        if delay is not None and not (math.isfinite(delay) and 0 <= delay <= RETURN_DELAY_MAX * RETURN_DELAY_UNIT_US):
            raise ValueError(f"return_delay_time_us: must be in 0..{RETURN_DELAY_MAX * RETURN_DELAY_UNIT_US} µs, got {delay}")


def load_hardware_config(path) -> HardwareConfig:
    """A hardware config from a YAML file (missing keys keep their defaults), validated.

    Raises:
        ValueError: "hardware config PATH: ..." for a missing file, an unknown key or a bad value.
    """
    path = os.fspath(path)
    text, document = read_yaml_mapping(path, "hardware config")  # bounded, text, no tags, a mapping
    try:
        # Drake's loader refuses an empty document; an empty file means all defaults.
        config = yaml_load_typed(schema=HardwareConfig, data=text) if document else HardwareConfig()
        config.validate()
    except (RuntimeError, ValueError, TypeError) as e:
        raise ValueError(f"hardware config {path}: {str(e).splitlines()[0]}") from None
    return config
