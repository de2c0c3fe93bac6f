"""The torque model: exact for the motor model while sliding; a stuck joint takes the middle of its band."""

from dataclasses import replace

import numpy as np
import pytest

from drake_leap.systems.motor import MotorParameters, friction_levels
from drake_leap.systems.torque_model import TorqueModel, joint_torque, joint_torque_spread

MOTOR = MotorParameters(torque_constant=0.38, nominal_torque_constant=0.354, current_limit_ma=1750, coulomb=0.012,
                        stiction=0.015, viscous=0.006, load_drive=0.25, load_backdrive=0.15)
OFFSET = 0.004  # N·m of reading


def calibrated(motor=MOTOR):
    """The torque model a perfect calibration of ``motor`` gives (the test may look at the truth)."""
    s = motor.nominal_torque_constant / motor.torque_constant
    return TorqueModel(gain_drive=((1 - motor.load_drive) / s,) * 3, gain_backdrive=((1 + motor.load_backdrive) / s,) * 3,
                       offset=(OFFSET,) * 3, coulomb=(motor.coulomb,) * 3, viscous=(motor.viscous,) * 3)


@pytest.mark.parametrize("tau_m, v", [(0.2, 0.3), (0.2, -0.3), (-0.1, 0.5), (-0.1, -0.5)])
def test_joint_torque_is_exact_for_a_sliding_motor(tau_m, v):
    # the gearbox of motor.py, sliding fast (past the Stribeck dip): τ = τ_m − sgn(v)(F_c + μ|τ_m|) − b v
    level = friction_levels([v], [tau_m], [v], [MOTOR])[0]
    truth = tau_m - np.sign(v) * level - MOTOR.viscous * v
    reading = MOTOR.nominal_torque_constant / MOTOR.torque_constant * tau_m + OFFSET
    assert joint_torque([reading] * 3, [v] * 3, calibrated())[0] == pytest.approx(truth, rel=1e-9)


def test_a_stuck_joint_takes_the_middle_of_the_band_and_no_coulomb():
    model = calibrated()
    mean = 0.5 * (model.gain_drive[0] + model.gain_backdrive[0])
    assert joint_torque([0.1 + OFFSET] * 3, [0.0] * 3, model)[0] == pytest.approx(mean * 0.1)
    assert TorqueModel().is_identity and not model.is_identity


def test_a_stuck_joint_is_known_to_its_band_a_sliding_one_to_the_calibration():
    model = replace(calibrated(), gain_drive_sd=(0.1,) * 3, gain_backdrive_sd=(0.2,) * 3, coulomb_sd=(0.001,) * 3)
    sd, band = joint_torque_spread([0.1 + OFFSET] * 3, [0.0, 0.3, -0.3], model)
    gap = model.gain_backdrive[0] - model.gain_drive[0]
    assert band[0] == pytest.approx(MOTOR.coulomb + 0.5 * gap * 0.1) and band[1] == band[2] == 0.0
    # the drive gain's uncertainty while driving (+v), the back-driven one's while back-driven
    np.testing.assert_allclose(sd, np.hypot([0.15 * 0.1, 0.1 * 0.1, 0.2 * 0.1], 0.001))


def test_a_joint_one_velocity_step_from_rest_counts_as_stuck_where_velocity_is_read_in_steps():
    """A joint in stick-slip reads one step either way from tick to tick: with ``still_speed`` at one
    step it takes its band's middle and its whole band, whichever way the step reads; two steps slide.
    Without it (the ideal hand's exact velocities) the same reading slides."""
    from drake_leap.systems.motor import VELOCITY_STEP

    model = replace(calibrated(), still_speed=1.5 * VELOCITY_STEP)
    reading = [0.1 + OFFSET] * 3
    stuck = joint_torque(reading, [0.0] * 3, model)
    for step in (VELOCITY_STEP, -VELOCITY_STEP):
        np.testing.assert_allclose(joint_torque(reading, [step] * 3, model), stuck)
        np.testing.assert_allclose(joint_torque_spread(reading, [step] * 3, model)[1],
                                   joint_torque_spread(reading, [0.0] * 3, model)[1])
    two = [2 * VELOCITY_STEP] * 3
    np.testing.assert_allclose(joint_torque(reading, two, model), joint_torque(reading, two, calibrated()))
    assert joint_torque_spread(reading, two, model)[1][0] == 0.0
    assert joint_torque(reading, [VELOCITY_STEP] * 3, calibrated())[0] != pytest.approx(stuck[0])
