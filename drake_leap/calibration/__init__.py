"""Self-calibration: the routine (``routine``), the sweeps in free space (``sweeps``), the press of
nothing and the reference press (``presses``), and the file it writes (``file``)."""

from drake_leap.calibration.file import Calibration, load_calibration, save_calibration
from drake_leap.calibration.routine import calibrate, fit_calibration, predicted_torque, report
from drake_leap.calibration.sweeps import SweepSettings, run_sweeps

__all__ = ["Calibration", "SweepSettings", "calibrate", "fit_calibration", "load_calibration", "predicted_torque",
           "report", "run_sweeps", "save_calibration"]
