"""What the observer takes as the torque on each joint: the measured torque through a calibration.

The motors report Present Current × k_t,nom (``torque_measured``). On a real hand that is neither the
torque the motor makes (its k_t differs, the reading has an offset) nor the torque on the joint (the
gearbox takes friction). With load-dependent friction μ|τ_m| the torque reaching the joint of a
sliding motor is (1 − μ_drive) τ_m when the motor drives the joint (τ_m v > 0) and (1 + μ_back) τ_m
when the joint back-drives it, less Coulomb and viscous friction. So per joint

    τ = G(τ_measured − o) − sgn(v) F_c − b v,    G = G_drive if (τ_measured − o) v > 0, else G_back,

exactly, with G_drive = (1 − μ_drive)/s, G_back = (1 + μ_back)/s and s the reading's scale (nominal
over true torque constant). These two gains are what a calibration can identify (``drake-leap
calibrate``): s and the μ's one by one are not (under any load, only their two combinations appear).
At v = 0 the friction is set-valued (stuck: anything up to breakaway): the torque taken is the middle
of that band, the mean gain and no Coulomb term; what is stuck is what the press-and-release protocol
cancels. Read in the motors' velocity steps, a joint at one step is not known to slide: in stick-slip
it reads one step either way from tick to tick, so it is taken as stuck (``still_speed``). Plain
values, so the observer, the offline replay and the calibration fit share this arithmetic.

How far that torque may be off (``joint_torque_spread``) weighs each joint in the observer's pressing
force: a sliding joint by the calibration's own uncertainties, a stuck one by its whole band.
"""

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TorqueModel:
    """Per-joint calibration of the torque reading (3 values each; N·m, N·m·s/rad).

    Attributes:
        gain_drive: torque on the joint per measured torque while the motor drives it and slides.
        gain_backdrive: the same while the joint back-drives the motor (≥ gain_drive on real gears).
        offset: offset of the reading, N·m (measured units).
        coulomb: kinetic gearbox friction, N·m.
        viscous: N·m·s/rad.
        gain_drive_sd, gain_backdrive_sd, coulomb_sd: the calibration's standard deviations of those.
        noise: standard deviation of the reading, N·m (measured units).
        still_speed: a joint reading at most this speed, rad/s, is taken as stuck: one velocity step
            where the hand reads its velocity in steps, else 0.
    """

    gain_drive: tuple = (1.0, 1.0, 1.0)
    gain_backdrive: tuple = (1.0, 1.0, 1.0)
    offset: tuple = (0.0, 0.0, 0.0)
    coulomb: tuple = (0.0, 0.0, 0.0)
    viscous: tuple = (0.0, 0.0, 0.0)
    gain_drive_sd: tuple = (0.0, 0.0, 0.0)
    gain_backdrive_sd: tuple = (0.0, 0.0, 0.0)
    coulomb_sd: tuple = (0.0, 0.0, 0.0)
    noise: tuple = (0.0, 0.0, 0.0)
    still_speed: float = 0.0

    @property
    def is_identity(self):
        return self == TorqueModel()

    @property
    def gain_at_rest(self):
        """The mean of the two gains: the middle of a stuck joint's band."""
        return 0.5 * (np.asarray(self.gain_drive) + np.asarray(self.gain_backdrive))


def drives(torque, v):
    """Whether each motor drives its joint (torque and motion the same way); False at rest."""
    return np.asarray(torque, float) * np.asarray(v, float) > 0


def _by_motion(reading, v, drive, backdrive):
    """One joint's ``drive`` or ``backdrive`` value as its motor drives it or is back-driven; their mean
    if it is stuck (the middle of its band)."""
    return 0.5 * (drive + backdrive) if v == 0 else (drive if reading * v > 0 else backdrive)


def _speeds(v, model: TorqueModel):
    """Per-joint speeds as plain floats, 0 where a joint reads at most ``model.still_speed``."""
    still = model.still_speed
    return [0.0 if abs(x) <= still else x for x in _floats(v)] if still > 0 else _floats(v)


def _floats(values):
    """Per-joint values as plain floats: the functions below run at every tick, on three joints, where
    numpy's overhead per call costs more than the arithmetic."""
    return np.asarray(values, float).tolist()


def joint_torque(torque_measured, v, model: TorqueModel):
    """The torque on each joint from the motors, N·m: the calibrated reading, less predicted friction
    on sliding joints (module docstring)."""
    out = []
    for t, vi, o, gd, gb, c, b in zip(_floats(torque_measured), _speeds(v, model), model.offset, model.gain_drive,
                                      model.gain_backdrive, model.coulomb, model.viscous, strict=True):
        reading = t - o
        out.append(_by_motion(reading, vi, gd, gb) * reading - ((vi > 0) - (vi < 0)) * c - b * vi)
    return np.array(out)


def joint_torque_spread(torque_measured, v, model: TorqueModel):
    """How far ``joint_torque`` may be from the torque on each joint, N·m: (the standard deviation
    the calibration's uncertainties give it, the half-width of the band a stuck joint's friction may
    take anywhere in: its Coulomb level and half the two gains' difference on the reading; 0 sliding)."""
    sd = []
    for t, vi, o, gd, gb, c in zip(_floats(torque_measured), _speeds(v, model), model.offset, model.gain_drive_sd,
                                   model.gain_backdrive_sd, model.coulomb_sd, strict=True):
        reading = t - o
        sd.append(math.hypot(_by_motion(reading, vi, gd, gb) * reading, c))
    return np.array(sd), stuck_band(torque_measured, v, model, model.coulomb)


def stuck_band(torque_measured, v, model: TorqueModel, level):
    """Per joint, the half-width of the band a stuck joint's friction may take around ``joint_torque``'s
    middle, N·m (0 sliding): ``level`` (its breakaway) and half the two gains' difference on the reading."""
    levels = [float(level)] * len(model.offset) if np.ndim(level) == 0 else _floats(level)
    return np.array([u + 0.5 * abs(gb - gd) * abs(t - o) if vi == 0 else 0.0 for t, vi, o, gd, gb, u in zip(
        _floats(torque_measured), _speeds(v, model), model.offset, model.gain_drive, model.gain_backdrive, levels, strict=True)])

