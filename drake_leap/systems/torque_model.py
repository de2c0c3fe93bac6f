"""What the observer takes as the torque on each joint: the measured torque through a calibration.

The motors report Present Current × k_t,nom (``torque_measured``). On a real hand that is neither the
torque the motor makes (its k_t differs, the reading has an offset) nor the torque on the joint (the
gearbox takes friction). A calibration (``drake-leap calibrate``) identifies, per joint, a gain g and
an offset o of the reading and the gearbox's friction; the joint torque the observer uses is then

    τ_m = g (τ_measured − o),    τ = τ_m − sgn(v) (F_c + μ |τ_m|) − b v,

with μ the load-dependent coefficient when the motor drives the joint (τ_m v > 0) or is back-driven.
At v = 0 friction is set-valued (stuck: anything up to breakaway), so nothing is subtracted there:
that part is what the press-and-release protocol cancels. Plain values, so the observer, the offline
replay and the calibration fit share this arithmetic.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TorqueModel:
    """Per-joint calibration of the torque reading (3 values each; N·m, N·m·s/rad).

    Attributes:
        gain: true torque per measured torque (1 = the nominal torque constant).
        offset: offset of the reading, N·m (measured units).
        coulomb: kinetic gearbox friction, N·m.
        viscous: N·m·s/rad.
        load_drive, load_backdrive: friction per N·m of motor torque, driving and back-driven.
    """

    gain: tuple = (1.0, 1.0, 1.0)
    offset: tuple = (0.0, 0.0, 0.0)
    coulomb: tuple = (0.0, 0.0, 0.0)
    viscous: tuple = (0.0, 0.0, 0.0)
    load_drive: tuple = (0.0, 0.0, 0.0)
    load_backdrive: tuple = (0.0, 0.0, 0.0)

    @property
    def is_identity(self):
        return self == TorqueModel()

    def scaled(self, factor):
        """The same calibration with every true torque ``factor`` times larger (an absolute reference)."""
        f = float(factor)
        return TorqueModel(tuple(f * g for g in self.gain), self.offset, tuple(f * c for c in self.coulomb),
                           tuple(f * b for b in self.viscous), self.load_drive, self.load_backdrive)


def motor_torque(torque_measured, model: TorqueModel):
    """τ_m = g (τ_measured − o), N·m."""
    return np.asarray(model.gain) * (np.asarray(torque_measured, float) - np.asarray(model.offset))


def friction_torque(motor_torque_nm, v, model: TorqueModel):
    """Predicted gearbox friction of sliding joints, N·m (0 for a joint at rest: set-valued there)."""
    tau, v = np.asarray(motor_torque_nm, float), np.asarray(v, float)
    sign = np.sign(v)
    mu = np.where(tau * v > 0, model.load_drive, model.load_backdrive)
    return sign * (np.asarray(model.coulomb) + mu * np.abs(tau)) + np.asarray(model.viscous) * v


def joint_torque(torque_measured, v, model: TorqueModel):
    """The torque on each joint from the motors, N·m: calibrated reading minus predicted friction."""
    tau_m = motor_torque(torque_measured, model)
    return tau_m - friction_torque(tau_m, v, model)
