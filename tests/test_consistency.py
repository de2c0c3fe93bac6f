"""A trial's own data against its calibration: the friction level its cycle fit finds."""

from dataclasses import replace

import numpy as np
import pytest

from drake_leap.calibration.file import Calibration, save_calibration
from drake_leap.consistency import LOAD_FRICTION_SHARE, expected_friction, friction_agreement


def samples(friction_n, n=400, stiffness=100.0, noise_n=1e-3, seed=0):
    """Cycle samples [φ m, σ, F N, learnt] of a spring with friction, pressing then releasing."""
    rng = np.random.default_rng(seed)
    x = np.concatenate([np.linspace(1e-4, 5e-3, n // 2), np.linspace(5e-3, 2.5e-3, n // 2)])
    sign = np.concatenate([np.ones(n // 2), -np.ones(n // 2)])
    force = stiffness * x + friction_n * sign + noise_n * rng.standard_normal(n)
    return np.column_stack([x, sign, force, np.ones(n)])


def test_a_trial_agrees_with_the_friction_its_calibration_saw_and_not_with_another():
    seen = replace(Calibration(), free_space_friction_n=0.02, free_space_friction_half_width_n=1e-3)
    same = friction_agreement(samples(0.02), seen)
    assert same["agrees"] and abs(same["friction_change_n"]) < 1e-3
    # the load allowance: a share of the largest pressing force (0.5 N here), beyond both half-widths
    assert same["friction_tolerance_n"] == pytest.approx(LOAD_FRICTION_SHARE * 0.5, abs=2e-3)
    moved = friction_agreement(samples(0.02 + 2 * same["friction_tolerance_n"]), seen)
    assert not moved["agrees"] and moved["friction_change_n"] == pytest.approx(2 * same["friction_tolerance_n"], rel=0.1)
    # nothing to compare: a calibration without the free-space friction, or a press with no release
    assert friction_agreement(samples(0.02), Calibration()) is None
    assert friction_agreement(samples(0.02)[:200], seen) is None


def test_the_friction_a_trial_should_show_grows_with_its_load_as_the_reference_press_measured():
    """Where the calibration recorded the reference press's friction level under its largest force, a
    trial's expected level lies on the line from the free-space press's (no load) to it, at the
    trial's largest force: a trial pressing as hard as the reference expects the reference's level."""
    free = replace(Calibration(), free_space_friction_n=0.02, free_space_friction_half_width_n=1e-3)
    loaded = replace(free, reference_friction_n=0.03, reference_friction_half_width_n=2e-3, reference_peak_force_n=0.25)
    loaded.validate()
    assert expected_friction(free, 0.5) == (0.02, 1e-3)
    level, spread = expected_friction(loaded, 0.5)
    assert level == pytest.approx(0.04) and spread == pytest.approx(np.hypot(1e-3, 4e-3))
    # the trial's own press (0.5 N at the top) with the friction the line predicts agrees; the
    # free-space level alone would not
    assert friction_agreement(samples(0.04), loaded)["agrees"] and not friction_agreement(samples(0.04), free)["agrees"]
    with pytest.raises(ValueError, match="^reference press friction 0.03 ± 0.002 N under 0.0 N is not a force"):
        replace(loaded, reference_peak_force_n=0.0).validate()


def test_a_hand_whose_friction_grew_since_its_calibration_is_told_to_check_it(tmp_path):
    """A realistic hand calibrated, then its gearboxes' friction half as large again: its trial is
    told to check, or its interval still holds the truth; doubled, it says check_calibration, with the
    one line of what to do; the unchanged hand's does not."""
    from drake_leap.analysis.experiments import summary_line
    from drake_leap.calibration.routine import calibrate
    from drake_leap.scenario import real_motor_scenario
    from drake_leap.trials import simulate

    hand = real_motor_scenario(seed=23, object=None)
    calibration, _, _ = calibrate(hand, reference_stiffness_n_per_mm=0.05)
    save_calibration(calibration, tmp_path / "cal.yaml")
    trial = replace(hand, object="orange", calibration=str(tmp_path / "cal.yaml"))
    unchanged, *_ = simulate(trial)
    assert unchanged["status"] != "check_calibration"
    assert abs(unchanged["friction_change_n"]) <= unchanged["friction_tolerance_n"]
    grown, *_ = simulate(replace(trial, hand_effects={"friction_scale": 1.5}))
    low, high = grown["stiffness_interval_n_per_mm"]
    assert grown["status"] == "check_calibration" or low <= grown["true_stiffness_n_per_mm"] <= high
    drifted, *_ = simulate(replace(trial, hand_effects={"friction_scale": 2.0}))
    assert drifted["status"] == "check_calibration" and abs(drifted["friction_change_n"]) > drifted["friction_tolerance_n"]
    assert "calibrate it again" in drifted["note"] and summary_line(drifted).startswith("orange: check calibration: K ≈")


def test_a_run_at_another_loop_than_its_calibrations_presses_says_so_in_one_line():
    from drake_leap.calibration.file import free_space_press_of
    from drake_leap.consistency import loop_note
    from drake_leap.scenario import PAPER_LOOP, Scenario

    trial = Scenario(hand="realistic", calibration="cal.yaml")  # the real-motor loop
    same = Calibration(free_space_stiffness_n_per_m=0.5, free_space_press=free_space_press_of(trial))
    assert loop_note(same, trial) is None
    assert loop_note(Calibration(), trial) is None  # no press recorded: nothing to compare
    paper = Calibration(free_space_stiffness_n_per_m=0.5, free_space_press=free_space_press_of(trial.with_changes(**PAPER_LOOP)))
    note = loop_note(paper, trial)
    assert "at 50 Hz" in note and "this run at 100 Hz" in note and "--rate 50 --kp 900 --kd 60" in note
    assert loop_note(paper, trial.with_changes(**PAPER_LOOP)) is None
