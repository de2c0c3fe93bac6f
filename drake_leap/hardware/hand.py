"""The full LEAP hand's 16 motors for the pinch (docs/pinch.md): ``HandBus``, every motor in
current-based position control, and ``HardwareHand``, the hardware half of the pinch's contract
(the simulated half is ``systems.pinch_grasp``)::

    @system
    name: hardware_hand
    input_ports:
    - position_command
    output_ports:
    - state
    - torque_measured
    - lateness (not in the contract)
    - reading_interval (not in the contract)

Each motor holds its goal angle with its own loop, its current capped at the config's limit (the
pressing finger's ``current_limit_ma``, every other motor's ``held_current_limit_ma``): the cap is
what limits the force on the object. Angles are the LEAP API's (model angle = raw angle − π) for
every motor.
"""

import math
import time

import numpy as np

from drake_leap.hardware.bus import STATE_OFFSET, DynamixelBus, _goal_current_bytes, sync_write_group, tick_state
from drake_leap.hardware.finger import HardwareFinger
from drake_leap.hardware.startup import prepare
from drake_leap.hardware.units import (
    ADDR_BUS_WATCHDOG, ADDR_GOAL_CURRENT, ADDR_GOAL_POSITION, ADDR_OPERATING_MODE, ADDR_PRESENT_POSITION,
    ADDR_TORQUE_ENABLE, MODE_CURRENT_BASED_POSITION, RAD_PER_COUNT, WATCHDOG_MAX, decode_signed, model_to_counts,
    watchdog_units,
)

MOTORS = tuple(range(16))  # the LEAP hand's motor IDs, each its joint's name in the URDF
LEAP_ZERO_RAD = math.pi  # the LEAP API's raw angle of model angle 0, every motor (sign +1)
# Before a run the motors come from where they are to its first pose this fast at most: slowly, each
# within its cap (the motors' own profile, which a former program may have set, is not relied on).
APPROACH_SPEED_RAD_S = 0.5
START_TOLERANCE_RAD = 3 * RAD_PER_COUNT  # nearer than this, a motor is at the first pose already


def check_hand_config(config):
    """Refuses (ValueError, one line) a config the pinch cannot drive: all 16 motors on the bus, each
    read as the LEAP API reads it."""
    missing = sorted(set(MOTORS) - set(config.all_ids))
    if missing:
        raise ValueError(f"the pinch drives all 16 of the LEAP hand's motors: the config's pressing_ids and held_ids lack {missing}")
    if list(config.signs) != [1.0] * 3 or any(abs(o - LEAP_ZERO_RAD) > 1e-9 for o in config.zero_offsets_rad):
        raise ValueError("the pinch reads every motor as the LEAP API does (model angle = raw angle − π): "
                         f"the config's signs must be 1 and zero_offsets_rad π, got {list(config.signs)} and {list(config.zero_offsets_rad)}")


def current_caps(config):
    """Each motor's Goal Current in current-based position control, mA, by ID: its current's cap."""
    return {i: int(math.floor(config.current_limit_ma if i in config.pressing_ids else config.held_current_limit_ma))
            for i in MOTORS}


def configure_hand(transport, config, error_read, rate_hz, caps):
    """``startup.prepare``, then every motor in current-based position control, its Goal Current its
    cap and its Goal Position where it is; torque stays off until the first command."""
    lock_step_rate_hz = prepare(transport, config, error_read, rate_hz)
    present = transport.sync_read_once(ADDR_PRESENT_POSITION, 4, list(MOTORS))
    for i in MOTORS:
        transport.write(i, ADDR_OPERATING_MODE, 1, MODE_CURRENT_BASED_POSITION)
        transport.write(i, ADDR_GOAL_CURRENT, 2, caps[i])
        transport.write(i, ADDR_GOAL_POSITION, 4, decode_signed(present[i], 0, 4))
        transport.write(i, ADDR_BUS_WATCHDOG, 1, WATCHDOG_MAX if config.bus_watchdog_ms else 0)
    return lock_step_rate_hz


class HandBus(DynamixelBus):
    """The LEAP hand's 16 motors on one bus (``DynamixelBus``'s life cycle: torque off on every exit
    of its ``with``): each tick reads every motor's state and writes every motor's goal angle.

    ``by_motor_id``: the permutation P of the hand plant's joints (q_by_id = P q,
    ``systems.leap_hand.by_motor_id``): the state is read in the plant's order."""

    def __init__(self, config, by_motor_id, rate_hz=None, check_read_time=False):
        check_hand_config(config)
        super().__init__(config, rate_hz, check_read_time)
        self._P = np.asarray(by_motor_id, float)
        self._caps = current_caps(config)
        self._position_write = sync_write_group(self._io, ADDR_GOAL_POSITION, MOTORS, [0, 0, 0, 0])
        self._cap_write = sync_write_group(self._io, ADDR_GOAL_CURRENT, MOTORS, [0, 0])
        for i in MOTORS:
            self._cap_write.changeParam(i, _goal_current_bytes(self._caps[i]))
        self._run_watchdog = sync_write_group(self._io, ADDR_BUS_WATCHDOG, MOTORS, [watchdog_units(config.bus_watchdog_ms)])
        self._driving = False

    @staticmethod
    def state_ids(config):
        return list(MOTORS)

    def _configure(self):
        self._driving = False
        return configure_hand(self._io, self.config, self._error_read, self.rate_hz, self._caps)

    def read_state(self):
        """(state [q, v] in the plant's order, rad and rad/s (32), torque by motor ID: present current
        × torque constant, N·m (16)); every motor's health checked.

        Raises:
            HardwareFault: a persistent transfer failure, a hardware error bit, or the port gone.
        """
        data = self._read_checked()
        x, tau = tick_state([data[i][STATE_OFFSET:] for i in MOTORS], np.ones(16), np.full(16, LEAP_ZERO_RAD),
                            self.config.torque_constant_nm_per_a)
        return np.concatenate([self._P.T @ x[:16], self._P.T @ x[16:]]), tau

    def write_positions(self, angles) -> np.ndarray:
        """Writes each motor's goal angle (rad, by motor ID), then its Goal Current cap (on the
        lock-step emulator, the write a tick advances on); the first call switches torque on.

        Returns:
            The Goal Currents (caps) written, mA (16).

        Raises:
            ValueError: an angle is not finite (nothing is written).
            HardwareFault: the write failed persistently or the port is gone.
        """
        angles = np.asarray(angles, float).reshape(16)
        if not np.all(np.isfinite(angles)):
            raise ValueError(f"goal angles must be finite, got {angles.tolist()}")
        self._require_open()
        for i, angle in zip(MOTORS, angles):
            counts = model_to_counts(angle, 1.0, LEAP_ZERO_RAD)
            self._position_write.changeParam(i, list((counts & 0xFFFFFFFF).to_bytes(4, "little")))
        self._io.sync_write(self._position_write, "Goal Position write")
        if not self._driving:
            for i in MOTORS:  # one confirmed write each: a motor that missed it would stay limp unnoticed
                self._io.write(i, ADDR_TORQUE_ENABLE, 1, 1)
            self._io.sync_write(self._run_watchdog, "Bus Watchdog write")
            self._driving = True
        self._io.sync_write(self._cap_write, "Goal Current write")
        return np.array([self._caps[i] for i in MOTORS], dtype=np.int64)


    def move_to(self, angles, period, speed=APPROACH_SPEED_RAD_S) -> int:
        """Brings every motor from where it is to ``angles`` (rad, by motor ID) at ``speed`` at most, a
        goal every ``period`` s (torque on with the first), each tick's reading checked; nothing if
        every motor is within ``START_TOLERANCE_RAD`` already. Returns the ticks it took."""
        state, _ = self.read_state()
        present, target = self._P @ state[:16], np.asarray(angles, float)
        ticks = int(math.ceil(float(np.max(np.abs(target - present))) / (speed * period)))
        if np.max(np.abs(target - present)) <= START_TOLERANCE_RAD:
            return 0
        for k in range(1, ticks + 1):
            begun = time.monotonic()
            self.write_positions(present + (target - present) * k / ticks)
            self.read_state()
            if self.paced:
                time.sleep(max(0.0, period - (time.monotonic() - begun)))
        return ticks


class HardwareHand(HardwareFinger):
    """The hardware pinch block, through a ``HandBus`` the caller owns: each tick reads, then writes
    the goal angles (``HardwareFinger``'s timing and its stops for a late loop).

    Ports:
        position_command (input): each motor's goal angle by motor ID, rad (16).
        state (output): all 16 joints' [q, v] in the hand plant's order, rad and rad/s (32).
        torque_measured (output): present current × torque constant by motor ID, N·m (16).
        lateness, reading_interval (outputs): as ``HardwareFinger``'s, s (1 each).
    """

    NAME, COMMAND, JOINTS = "hardware_hand", "position_command", 16

    def _send(self, command):
        return self._bus.write_positions(command)
