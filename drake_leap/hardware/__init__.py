"""The hardware side: the LEAP index finger's three XL330 flexion motors as a Drake block, and the
whole hand's 16 for the pinch (``hand``).

This package knows the swap contract (docs/architecture.md: ``HardwareFinger`` has exactly the
simulated finger's ports) but none of the diagram's blocks. Its layers, each small: ``config`` (the
typed YAML schema ``HardwareConfig``), ``units`` (control-table facts and the exact unit conversions,
shared with the emulator), ``transport`` (each SDK transfer with its retries and ``HardwareFault``),
``startup`` (ping, model check, modes), ``bus`` (``DynamixelBus``: the motors' life cycle and the
control loop's read and write), ``finger`` (the ``HardwareFinger`` LeafSystem) and ``hand``
(``HandBus`` and ``HardwareHand``: every motor holding a goal angle, for the pinch). It may import
pydrake, numpy, dynamixel_sdk and nothing else of drake_leap except ``drake_leap.systems`` if truly
needed; nothing below it imports it.
"""

from drake_leap.hardware.bus import DynamixelBus
from drake_leap.hardware.config import HardwareConfig, load_hardware_config
from drake_leap.hardware.finger import HardwareFinger, LateLoop
from drake_leap.hardware.transport import HardwareFault
from drake_leap.hardware.units import (
    ADDR_CURRENT_LIMIT, ADDR_GOAL_CURRENT, ADDR_GOAL_POSITION, ADDR_HARDWARE_ERROR_STATUS,
    ADDR_OPERATING_MODE, ADDR_PRESENT_CURRENT, ADDR_PRESENT_POSITION, ADDR_TORQUE_ENABLE, BROADCAST_ID,
    COUNTS_PER_REV, EXTENDED_POSITION_RANGE, MAX_ID, MODE_CURRENT, MODE_CURRENT_BASED_POSITION,
    MODEL_NUMBER_XL330_M288, RAD_PER_COUNT, STATE_READ_LENGTH, VELOCITY_UNIT_RAD_S, XL330_BAUD_RATES,
    XL330_CURRENT_LIMIT_MA, counts_to_model, current_to_torque, decode_state, hardware_error_text,
    model_to_counts, model_to_velocity, torque_to_current, velocity_to_model,
)

__all__ = [
    "DynamixelBus", "HardwareConfig", "HardwareFault", "HardwareFinger", "LateLoop", "load_hardware_config",
    "ADDR_CURRENT_LIMIT", "ADDR_GOAL_CURRENT", "ADDR_GOAL_POSITION", "ADDR_HARDWARE_ERROR_STATUS",
    "ADDR_OPERATING_MODE", "ADDR_PRESENT_CURRENT", "ADDR_PRESENT_POSITION", "ADDR_TORQUE_ENABLE",
    "BROADCAST_ID", "COUNTS_PER_REV", "EXTENDED_POSITION_RANGE", "MAX_ID", "MODE_CURRENT",
    "MODE_CURRENT_BASED_POSITION", "MODEL_NUMBER_XL330_M288", "RAD_PER_COUNT", "STATE_READ_LENGTH",
    "VELOCITY_UNIT_RAD_S", "XL330_BAUD_RATES", "XL330_CURRENT_LIMIT_MA",
    "counts_to_model", "current_to_torque", "decode_state", "hardware_error_text", "model_to_counts",
    "model_to_velocity", "torque_to_current", "velocity_to_model",
]
