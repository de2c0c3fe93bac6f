"""An emulated LEAP hand on a pty, for running the hardware path with no hand: ``protocol`` (Protocol
2.0 packets: CRC, stuffing, framing), ``control_table`` (the XL330 control table and one motor's
registers), ``instructions`` (what each instruction does to the motors), ``pty_port`` (the pty and
its byte stream), ``chain`` (``MotorChainEmulator``: the motors served on the pty, with physics and
fault injection), ``hand`` (the simulated finger as the chain's physics) and ``pinch_hand`` (the
simulated pinch, all 16 motors, as the chain's physics). The emulator sits above
the factory: it may import ``drake_leap.systems``, ``drake_leap.hardware`` (unit conversions,
config) and ``drake_leap.scenario``; nothing imports the emulator except the command line, the
benchmark and tests.
"""

from drake_leap.emulator.chain import MotorChainEmulator
# The hardware-error bits are the arguments of ``MotorChainEmulator.set_hardware_error``.
from drake_leap.emulator.control_table import (
    HW_ERROR_ELECTRICAL_SHOCK, HW_ERROR_ENCODER, HW_ERROR_INPUT_VOLTAGE, HW_ERROR_OVERHEATING,
    HW_ERROR_OVERLOAD,
)

__all__ = [
    "MotorChainEmulator", "HW_ERROR_ELECTRICAL_SHOCK", "HW_ERROR_ENCODER", "HW_ERROR_INPUT_VOLTAGE",
    "HW_ERROR_OVERHEATING", "HW_ERROR_OVERLOAD",
]
