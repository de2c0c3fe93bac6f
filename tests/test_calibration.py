"""Self-calibration on a simulated realistic hand: what it identifies, what it refuses, and the
realistic-hand pipeline on a reduced grid (the full 6 x 20 figures: ``drake-leap bench --realistic``)."""

from dataclasses import MISSING, fields, replace

import numpy as np
import pytest
import subprocess

from conftest import CLI
from drake_leap.calibration.routine import (
    PUBLISHED_GAIN_RATIO, PUBLISHED_GAIN_RATIO_SD, fit_calibration, fit_joint, predicted_torque,
)
from drake_leap.calibration.sweeps import SweepSettings, run_sweeps
from drake_leap.calibration.presses import with_reference
from drake_leap.calibration.file import (
    FREE_SPACE_KEYS, PER_JOINT, Calibration, free_space_press_of, load_calibration, save_calibration,
)
from drake_leap.scenario import Scenario, real_motor_scenario
from drake_leap.systems.hands import realistic_hand
from drake_leap.systems.motor import MotorParameters
from drake_leap.systems.simulated_finger import make_simulated_finger


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    scenario = Scenario(hand="realistic", seed=1)
    data = run_sweeps(scenario)
    calibration = fit_calibration(data, scenario, scenario.hand_label)
    path = tmp_path_factory.mktemp("cal") / "cal.yaml"
    save_calibration(calibration, path)
    return scenario, calibration, path, data


def test_free_space_calibration_identifies_the_reading_and_the_friction(calibrated):
    scenario, calibration, path, _ = calibrated
    truth = realistic_hand(1)  # the test may look: it checks what calibration found
    for i, motor in enumerate(truth.motors):
        # the residual is the reading's noise: the model describes the joint
        assert calibration.residual_rms_nm[i] < 1.2 * calibration.noise_nm[i]
        s = motor.nominal_torque_constant / motor.torque_constant
        true_mean_gain = (2 - motor.load_drive + motor.load_backdrive) / (2 * s)
        assert calibration.torque_model().gain_at_rest[i] == pytest.approx(true_mean_gain, rel=0.15)
        assert calibration.gain_backdrive[i] > calibration.gain_drive[i]  # the gearbox takes, never gives
        assert calibration.coulomb_nm[i] == pytest.approx(motor.coulomb, rel=0.35)
    assert load_calibration(path) == calibration


def test_a_reference_scales_every_true_torque_and_the_masses_not_the_reading(calibrated):
    _, calibration, _, _ = calibrated
    # The press read 1.2 times too soft (as much as a torque constant 10 % off and a back-driven gain
    # at the hands' top can make it: 1.5 pushes this hand's DIP gain past the plausible 2).
    referenced = with_reference(calibration, 0.06, 0.05, 0.04)
    assert referenced.gain_backdrive[0] == pytest.approx(1.2 * calibration.gain_backdrive[0])
    assert referenced.coulomb_sd[0] == pytest.approx(1.2 * calibration.coulomb_sd[0])
    assert referenced.mass_scale[0] == pytest.approx(1.2 * calibration.mass_scale[0])
    assert referenced.noise_nm == calibration.noise_nm and referenced.offset_nm == calibration.offset_nm
    assert referenced.reference_uncertainty == 0.04 and referenced.reference_scale == pytest.approx(1.2)


def test_the_calibration_predicts_the_sweeps_it_was_fitted_on(calibrated):
    """What --plot draws as the fit: the reading the calibration predicts, within the reading's noise
    on every joint (driving and back-driven told apart as the fit tells them)."""
    scenario, calibration, _, data = calibrated
    residual = data["torque"] - predicted_torque(data, calibration, scenario)
    for i in range(3):
        use = data["mask"][:, i]
        assert np.sqrt(np.mean(residual[use, i] ** 2)) < 1.2 * calibration.noise_nm[i]


def test_the_joint_fit_recovers_both_gains_of_the_exact_model():
    """Readings made by the model itself (two segments, driving up, back-driven down, a little noise):
    the ratio of the gains, the gravity coefficients and the offset come back."""
    rng = np.random.default_rng(0)
    n = 2000
    gamma = np.zeros((n, 3, 3))
    phase = np.linspace(0, 6 * np.pi, n)
    gamma[:, 1, 1], gamma[:, 1, 2] = 0.02 + 0.012 * np.sin(phase), 0.01 + 0.008 * np.cos(0.7 * phase)
    v = np.zeros((n, 3))
    v[:, 1] = np.where(np.sin(2.3 * phase) > 0, 0.3, -0.3)
    P, kappa, c, b, o = np.array([1.1, 0.9]), 0.7, 0.009, 0.004, 0.003
    w = np.where(gamma[:, 1, 1:].sum(axis=1) * v[:, 1] > 0, 1.0, kappa)
    tau = np.zeros((n, 3))
    tau[:, 1] = w * (gamma[:, 1, 1:] @ P + np.sign(v[:, 1]) * c + b * v[:, 1]) + o + 1e-5 * rng.standard_normal(n)
    fit = fit_joint(1, tau, v, gamma, np.ones((n, 3), bool))
    assert fit["kappa"] == pytest.approx(kappa, abs=2e-3)
    assert fit["P"] == pytest.approx(P, rel=5e-3)
    assert fit["offset"] == pytest.approx(o, abs=1e-4)
    assert fit["kappa_sd"] < 2e-3 and fit["residual"] < 2e-5
    # Friction above the gravity on the joint: its motor drives it both ways, the back-driven gain is
    # never seen, and the fit says so (the published ratio, its spread as the deviation).
    c = 0.05
    tau[:, 1] = gamma[:, 1, 1:] @ P + np.sign(v[:, 1]) * c + b * v[:, 1] + o + 1e-5 * rng.standard_normal(n)
    fit = fit_joint(1, tau, v, gamma, np.ones((n, 3), bool))
    assert fit["back_driven"] == 0 and fit["kappa"] == PUBLISHED_GAIN_RATIO and fit["kappa_sd"] == PUBLISHED_GAIN_RATIO_SD
    # (at one speed Coulomb and viscous friction are one number: their sum at that speed)
    assert fit["P"] == pytest.approx(P, rel=5e-3) and fit["coulomb"] + 0.3 * fit["viscous"] == pytest.approx(c + 0.3 * b, rel=1e-3)


def test_a_joint_that_never_breaks_away_is_refused():
    scenario = Scenario(hand="realistic", seed=1)
    stuck = MotorParameters(torque_constant=0.354, nominal_torque_constant=0.354, current_limit_ma=1750,
                            coulomb=0.6, stiction=0.6, current_step_ma=1.0)  # beyond the stall torque
    hand = replace(realistic_hand(1), motors=(realistic_hand(1).motors[0], stuck, realistic_hand(1).motors[2]))
    finger, _ = make_simulated_finger(X_WH=scenario.hand_pose(), contact_configuration=scenario.contact_configuration_rad,
                                      stiffness=0.0, diameter=None, period=1.0 / SweepSettings().rate_hz, hand=hand)
    data = run_sweeps(scenario, finger=finger, settings=SweepSettings(duration=6.0))
    with pytest.raises(ValueError, match="^joint pip never broke away"):
        fit_calibration(data, scenario, scenario.hand_label)


def run_cli(*args):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=300)


def test_bad_calibration_files_get_one_line(calibrated, tmp_path):
    _, calibration, path, _ = calibrated
    text = path.read_text()
    cases = {
        "nan.yaml": (text.replace("coulomb_nm: [", "coulomb_nm: [.nan, ", 1).replace(", .nan, ", ", ", 0), "coulomb_nm"),
        "joints.yaml": (text.replace("joints: [mcp_flexion, pip, dip]", "joints: [mcp_flexion, pip]"), "missing dip"),
    }
    nan_text = text.split("coulomb_nm: [")
    cases["nan.yaml"] = ("coulomb_nm: [.nan, ".join([nan_text[0], nan_text[1].split(",", 1)[1].lstrip()]), "coulomb_nm: not a number")
    cases["broken.yaml"] = (text + "gain_drive: [1.0, 1.0\n", "not valid YAML")
    for name, (content, message) in cases.items():
        bad = tmp_path / name
        bad.write_text(content)
        result = run_cli("simulate", "--hand", "realistic", "--seed", "1", "--calibration", str(bad), "--duration", "0.5", "--hold", "0")
        assert result.returncode == 1 and result.stderr.count("\n") == 1 and message in result.stderr, result.stderr
    other = run_cli("simulate", "--hand", "realistic", "--seed", "2", "--calibration", str(path), "--duration", "0.5", "--hold", "0")
    assert other.returncode == 1 and "another hand" in other.stderr and other.stderr.count("\n") == 1


def test_reduced_realistic_grid_calibrated_beats_the_paper():
    """One hand, two objects: with calibration and a reference press the estimate's interval holds the
    truth; the paper's method on the same hand is off by far more. Seed 19 is among the grid's hardest
    hands: its sponge ball was the worst case (17 %) while the MCP, stuck half the press, weighed in the
    pressing force as much as the sliding joints. (Measured, each object at a pose of its own and the
    origin fitted: −4.3/−4.2 % in ±8.8/±12 % against +166/+200 %.)"""
    from drake_leap.analysis.realistic import realistic_grid

    result = realistic_grid(seeds=[19], objects=("mango", "sponge_ball"))
    for row in result["rows"]:
        low, high = row["calibrated_interval"]
        assert low <= row["true_stiffness_n_per_mm"] <= high
    assert result["summary"]["paper"]["worst_percent"] > 5 * result["summary"]["calibrated"]["worst_percent"]
    assert result["summary"]["calibrated"]["within_percent"] == {
        str(p): pytest.approx(50.0 * sum(abs(r["calibrated"]) <= p for r in result["rows"])) for p in (1, 3, 5)}


def test_the_grid_calibrates_with_the_sweeps_asked_through_the_engine():
    from drake_leap.analysis.realistic import realistic_grid, realistic_grid_text
    from drake_leap.calibration.sweeps import SweepSettings

    sweeps = SweepSettings(duration=8.0, rate_hz=100.0)
    result = realistic_grid(seeds=[19], objects=("mango",), sweeps=sweeps, workers=1)  # on Dask
    assert result["calibration_hand_time_s"] == pytest.approx(8.0 + 2 * real_motor_scenario(object="mango").end_time)
    assert (result["sweeps_s"], result["sweeps_rate_hz"]) == (8.0, 100.0)
    assert realistic_grid_text(result).endswith("s of hand time (8 s of sweeps at 100 Hz)")
    assert abs(result["rows"][0]["calibrated"]) < 5.0


def test_a_hand_whose_calibration_is_refused_is_counted_and_the_grid_goes_on(monkeypatch):
    """A calibration the fit refuses (a pose or a hand it does not describe) is named in the grid's
    figures with its reason, that hand's trials not run; the others are measured as ever."""
    from drake_leap.analysis import realistic
    from drake_leap.calibration import routine
    from drake_leap.calibration.sweeps import SweepSettings

    calibrate = routine.calibrate

    def refusing(scenario, **kwargs):
        if scenario.seed == 7:
            raise ValueError("joint pip: gains 0.6/2.2 (drive/back-driven) or mass scale 0.8 is implausible (outside 0.5..2)")
        return calibrate(scenario, **kwargs)

    monkeypatch.setattr(routine, "calibrate", refusing)
    result = realistic.realistic_grid(seeds=[7, 19], objects=("mango",), sweeps=SweepSettings(duration=8.0), workers=0)
    assert result["seeds"] == [19] and [r["seed"] for r in result["rows"]] == [19]
    assert result["refused_calibrations"] == {7: "free_space: joint pip: gains 0.6/2.2 (drive/back-driven) or mass scale 0.8 "
                                                 "is implausible (outside 0.5..2)"}
    assert "calibration refused on 1 of 2 hands, their trials not run: seed 7 (free_space: joint pip" in realistic.realistic_grid_text(result)


def test_a_referenced_calibration_gives_an_interval_that_holds_the_truth_and_says_something(tmp_path):
    """The reference press records how far its own estimate may be off (the scale's uncertainty); a
    calibrated estimate's interval is then statistical (docs/uncertainty.md), not the XL330's Coulomb
    level stuck at every joint for the whole press (half-widths of 2.2x K before, then 26 % with the
    stuck-friction bound); the free-space stiffness is measured to a half-width well below itself
    (the hand's own stiffness, not zero). Half a count of the encoders on the contact origin, in the
    trial and in the reference press, is most of what is left at 5 mm (about ±3 % each): under 10 %."""
    from drake_leap.calibration.routine import calibrate
    from drake_leap.scenario import real_motor_scenario
    from drake_leap.trials import simulate

    scenario = real_motor_scenario(seed=19, object=None)
    calibration, _, hand_time = calibrate(scenario, reference_stiffness_n_per_mm=0.05)
    assert 0.0 < calibration.reference_uncertainty < 0.2
    # the free-space press was the trials' press, from the pose as read: under 30 s in all
    assert calibration.free_space_press == free_space_press_of(scenario) and hand_time < 30.0
    from drake_leap.calibration.sweeps import SweepSettings  # both presses are the trials' press, holds included
    assert hand_time == pytest.approx(SweepSettings().duration + 2 * scenario.end_time)
    assert calibration.free_space_in_reference  # the simulated reference starts where the press of nothing did
    assert np.allclose(calibration.free_space_pose_rad, scenario.contact_configuration_rad, atol=1e-3)
    # the free-space stiffness is known to a tenth of the softest object's (30 N/m): it says something
    assert 0.0 < calibration.free_space_half_width < 3.0 and abs(calibration.free_space_stiffness_n_per_m) < 20.0
    path = tmp_path / "cal.yaml"
    save_calibration(calibration, path)
    assert load_calibration(path).reference_uncertainty == calibration.reference_uncertainty
    result = simulate(real_motor_scenario(seed=19, object="sponge_ball", calibration=str(path)))[0]
    (low, high), k = result["stiffness_interval_n_per_mm"], result["true_stiffness_n_per_mm"]
    bound = simulate(real_motor_scenario(seed=19, object="sponge_ball"))[0]["stiffness_interval_n_per_mm"]
    # the softest object on one of the hardest hands: inside, in a fifth of the uncalibrated bound or less
    assert low <= k <= high and high - low < 0.2 * (bound[1] - bound[0])


def free_space_calibration(**overrides):
    from drake_leap.scenario import real_motor_scenario

    return replace(Calibration(free_space_stiffness_n_per_m=1.5, free_space_half_width=4.0,
                               free_space_press=free_space_press_of(real_motor_scenario(seed=1)),
                               free_space_pose_rad=[0.4, 0.5, 0.4], origin_fitted=True), **overrides)


def test_the_free_space_stiffness_is_subtracted_only_from_the_press_it_was_measured_on(tmp_path):
    from drake_leap.scenario import real_motor_scenario
    from drake_leap.calibration.interval import free_space_half_width

    calibration, same = free_space_calibration(), real_motor_scenario(seed=1)
    assert calibration.free_space_applies(replace(same, contact_configuration_rad=[0.44, 0.5, 0.4]))
    # another press (depth, rate, gains, observer), or a pose beyond the tolerance: not subtracted
    others = [replace(same, **change) for change in ({"depth_mm": 8.0}, {"rate_hz": 50.0}, {"kd": 100.0},
                                                      {"observer_gain": 25.0}, {"contact_configuration_rad": [0.4, 0.5, 0.46]})]
    assert not any(calibration.free_space_applies(other) for other in others)
    assert calibration.free_space_applies(replace(same, hold_s=0.5))  # nothing is learnt in a hold
    assert not calibration.free_space_applies(replace(same, cycles=same.press_cycles + 1))
    assert not calibration.free_space_applies(replace(same, protocol="rising", cycles=same.press_cycles))
    # a file from before cycles were recorded (six numbers) pressed one cycle
    path = tmp_path / "older.yaml"
    save_calibration(replace(calibration, free_space_press=free_space_press_of(replace(same, cycles=1))), path)
    path.write_text("".join(line.replace(", 1.0, 1.0]", "]") if line.startswith("free_space_press:") else line
                            for line in path.read_text().splitlines(keepends=True)))
    assert [line.count(",") for line in path.read_text().splitlines() if line.startswith("free_space_press:")] == [5]
    older = load_calibration(path)
    assert older.free_space_press == free_space_press_of(replace(same, cycles=1))
    assert older.free_space_applies(replace(same, cycles=1)) and not older.free_space_applies(replace(same, cycles=2))
    assert not Calibration().free_space_applies(same)
    other = others[0]
    # without a reference: its half-width where subtracted; its size too where not
    assert free_space_half_width(calibration, same, 0.03) == pytest.approx(4e-3)
    assert free_space_half_width(calibration, other, 0.03) == pytest.approx(5.5e-3)
    assert free_space_half_width(Calibration(), same, 0.03) == 0.0
    # a reference press scales it with every true torque; where it was subtracted from the reference
    # too, its error partly cancels near the reference's stiffness, and adds beyond it
    referenced = with_reference(calibration, 0.06, 0.05, free_space_subtracted=True)
    assert referenced.free_space_stiffness_n_per_m == pytest.approx(1.8) and referenced.free_space_half_width == pytest.approx(4.8)
    assert free_space_half_width(referenced, same, 0.03) == pytest.approx(4.8e-3 * 0.5)
    assert free_space_half_width(referenced, same, 0.12) == pytest.approx(4.8e-3 * 1.0)
    assert free_space_half_width(referenced, other, 0.03) == pytest.approx(1.8e-3 + 4.8e-3 * 1.5)
    # a reference pressed from elsewhere (a hand: where the object was placed) kept its own stiffness,
    # as large as the free-space one may be, which its ratio to the object carries into every estimate
    elsewhere = with_reference(calibration, 0.06, 0.05, free_space_subtracted=False)
    assert free_space_half_width(elsewhere, same, 0.06) == pytest.approx(4.8e-3 + 1.0 * 6.6e-3)
    assert free_space_half_width(elsewhere, other, 0.03) == pytest.approx(6.6e-3 * 1.5)


@pytest.mark.parametrize("overrides, message", [
    ({"free_space_stiffness_n_per_m": float("nan")}, "free-space stiffness nan"),
    ({"free_space_half_width": -1.0}, "half-width ≥ 0"),
    ({"free_space_press": [5.0, 2.0, 100.0]}, "free_space_press: need 8 numbers"),
    ({"free_space_pose_rad": [0.4, float("inf"), 0.4]}, "free_space_pose_rad: need 3 numbers"),
])
def test_a_broken_free_space_stiffness_is_refused(overrides, message):
    with pytest.raises(ValueError, match=message):
        free_space_calibration(**overrides).validate()


def test_the_station_subtracts_the_free_space_stiffness_and_widens_the_interval_by_its_own(tmp_path):
    """The same trial through calibrations that differ only in it: the estimate moves by exactly the
    difference (nothing downstream of the cycle estimate feeds back), the interval by the half-width's;
    for another press nothing is subtracted and the interval takes its size too."""
    from drake_leap.scenario import real_motor_scenario
    from drake_leap.calibration.interval import Z95, origin_share, scale_uncertainty
    from drake_leap.trials import simulate

    scenario = real_motor_scenario(seed=4, object="potato")
    pose = simulate(replace(scenario, depth_mm=0.5, duration_s=0.2, hold_s=0.0))[2].scenario.contact_configuration_rad
    summaries = {}
    for name, k, half, depth in (("none", None, 0.0, 5.0), ("this", 3.0, 2.0, 5.0), ("other", 3.0, 2.0, 8.0)):
        calibration = replace(Calibration(hand=scenario.hand_label), free_space_stiffness_n_per_m=k, free_space_half_width=half,
                              free_space_press=free_space_press_of(replace(scenario, depth_mm=depth)), free_space_pose_rad=list(pose),
                              origin_fitted=True)
        path = tmp_path / f"{name}.yaml"
        save_calibration(calibration, path)
        summaries[name], logs, station = simulate(replace(scenario, calibration=str(path)))
        origin = Z95 * origin_share(logs["cycle_sample"], station.scenario) / np.sqrt(3.0)  # the same samples in all

    def half_width(s):
        return 0.5 * (s["stiffness_interval_n_per_mm"][1] - s["stiffness_interval_n_per_mm"][0])

    none, this, other = summaries["none"], summaries["this"], summaries["other"]
    assert this["estimated_stiffness_n_per_mm"] == pytest.approx(none["estimated_stiffness_n_per_mm"] - 3e-3, abs=1e-12)
    # the errors add as independent ones (docs/uncertainty.md): the fit's, the force scale's (which
    # follows the estimate) and the free-space stiffness's (its half-width, or for another press its size)
    # and the contact origin's (which follows the estimate too)
    c = scale_uncertainty(Calibration()) / (1 - scale_uncertainty(Calibration()))
    k_none, k_this = none["estimated_stiffness_n_per_mm"], this["estimated_stiffness_n_per_mm"]
    fit = half_width(none) ** 2 - (c * k_none) ** 2 - (origin * k_none) ** 2
    assert fit > 0 and origin > 0
    assert half_width(this) == pytest.approx(np.sqrt(fit + (c * k_this) ** 2 + (origin * k_this) ** 2 + 2e-3 ** 2), abs=1e-9)
    assert other["estimated_stiffness_n_per_mm"] == none["estimated_stiffness_n_per_mm"]
    assert half_width(other) == pytest.approx(np.sqrt(fit + (c * k_none) ** 2 + (origin * k_none) ** 2 + 5e-3 ** 2), abs=1e-9)
    # each says what was done: the summary's fields, and the one line where nothing was subtracted
    from drake_leap.analysis.experiments import summary_line

    assert [r["free_space_subtracted"] for r in (none, this, other)] == [None, True, False]
    assert this["free_space_stiffness_n_per_mm"] == pytest.approx(3e-3) and none["free_space_stiffness_n_per_mm"] is None
    assert "press of nothing was another press" in summary_line(other) and "press of nothing" not in summary_line(this)


def test_a_file_from_before_the_free_space_press_loads_without_one_and_other_missing_keys_are_named(calibrated, tmp_path):
    _, calibration, _, _ = calibrated
    with_press = replace(free_space_calibration(), **{k: getattr(calibration, k) for k in PER_JOINT + ("hand", "samples")})
    path = tmp_path / "new.yaml"
    save_calibration(with_press, path)
    assert load_calibration(path) == with_press
    lines = path.read_text().splitlines(keepends=True)
    old = tmp_path / "old.yaml"
    old.write_text("".join(line for line in lines if not line.startswith("free_space_")))
    loaded = load_calibration(old)
    assert loaded.free_space_stiffness_n_per_m is None and loaded == replace(with_press, **{
        f.name: f.default if f.default is not MISSING else f.default_factory()
        for f in fields(Calibration) if f.name in FREE_SPACE_KEYS})
    # the stiffness without its half-width (or press, or pose) would be subtracted as if exact: refused
    for key in ("free_space_half_width", "free_space_press", "free_space_pose_rad"):
        partial = tmp_path / f"no_{key}.yaml"
        partial.write_text("".join(line for line in lines if not line.startswith(key + ":")))
        with pytest.raises(ValueError, match=f"no_{key}.yaml: missing {key}$"):
            load_calibration(partial)
    gainless = tmp_path / "gainless.yaml"
    gainless.write_text("".join(line for line in lines if not line.startswith("gain_drive:")))
    with pytest.raises(ValueError, match="gainless.yaml: missing gain_drive$"):
        load_calibration(gainless)


def test_the_calibrate_command_writes_the_file_and_reports_each_part(tmp_path):
    out = tmp_path / "cal.yaml"
    result = run_cli("calibrate", "--hand", "realistic", "--seed", "2", "-o", str(out), "--reference-stiffness", "0.05")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith("calibration of simulated realistic hand, seed 2 (xl330), absolute scale from a 0.05 N/mm reference")
    assert [line.split()[0] for line in lines[2:5]] == ["mcp_flexion", "pip", "dip"]
    calibration = load_calibration(out)
    free = [line for line in lines if line.startswith("free space: the finger shows")]
    assert len(free) == 1 and f"{calibration.free_space_stiffness_n_per_m:+.3f} N/m (95 % ± " in free[0]
    assert lines[-1] == f"29.5 s of hand time; written to {out}"
    again = run_cli("calibrate", "--hand", "realistic", "--seed", "2", "-o", str(out))
    assert again.returncode == 1 and again.stderr == f"drake-leap: error: -o {out} exists: give --overwrite to replace it\n"


def test_calibrate_sweeps_for_the_time_asked(tmp_path):
    out = tmp_path / "cal.yaml"
    result = run_cli("calibrate", "--hand", "realistic", "--seed", "2", "-o", str(out), "--sweeps", "8", "--sweeps-rate", "125")
    assert result.returncode == 0, result.stderr
    press = real_motor_scenario(hand="realistic", seed=2)  # the press of nothing: the trials' press and release
    assert result.stdout.splitlines()[-1] == f"{8.0 + press.end_time:.1f} s of hand time; written to {out}"
    # a reading per tick of 8 s at 125 Hz, less the turns' (the default: 15.5 s at 250 Hz, about 3100)
    assert all(600 < n <= 8 * 125 for n in load_calibration(out).samples)


def test_the_reference_press_waits_for_the_object_on_a_hand_and_bad_stiffness_is_refused_first(monkeypatch):
    import drake_leap.calibration.routine as calibration_module
    from drake_leap.calibration.routine import calibrate
    from drake_leap.cli.calibrate import reference_prompt
    from drake_leap.hardware import HardwareConfig
    from drake_leap.scenario import real_motor_scenario

    calls = []
    scenario = real_motor_scenario(seed=5, object=None)
    calibrate(scenario, reference_stiffness_n_per_mm=0.05, before_reference=lambda: calls.append("placed"))
    assert calls == ["placed"]
    calibrate(scenario, before_reference=lambda: calls.append("placed"))
    assert calls == ["placed"]  # no reference, nothing to place
    # the emulator places its reference itself; a hand's port asks, and without a terminal says so
    assert reference_prompt(None) is None and reference_prompt(HardwareConfig(port="/dev/pts/7")) is None
    ask = reference_prompt(HardwareConfig(port="/dev/ttyUSB0"))

    def no_terminal(prompt):
        raise EOFError

    monkeypatch.setattr("builtins.input", no_terminal)
    with pytest.raises(ValueError, match="needs the object placed: run calibrate --port from a terminal"):
        ask()
    # a stiffness that is no number is refused before the finger moves
    monkeypatch.setattr(calibration_module, "run_sweeps", lambda *a, **k: pytest.fail("the sweeps ran"))
    for bad in (float("nan"), -1.0, 0.0):
        with pytest.raises(ValueError, match="reference stiffness must be a positive number of N/mm"):
            calibrate(scenario, reference_stiffness_n_per_mm=bad)


def test_a_reference_pressed_from_another_pose_keeps_its_own_stiffness_and_says_so(monkeypatch):
    """On a hand the reference press starts where the object was placed: beyond the tolerance, its
    estimate is not corrected, and the calibration records it (the intervals then allow for it)."""
    import drake_leap.calibration.routine as calibration_module
    from drake_leap.calibration.routine import report
    from drake_leap.scenario import real_motor_scenario

    original = calibration_module.reference_press

    def placed_elsewhere(scenario, *args):
        q = list(scenario.contact_configuration_rad)
        return original(replace(scenario, contact_configuration_rad=[q[0], q[1] + 0.08, q[2]]), *args)

    monkeypatch.setattr(calibration_module, "reference_press", placed_elsewhere)
    calibration, _, _ = calibration_module.calibrate(real_motor_scenario(seed=19, object=None), reference_stiffness_n_per_mm=0.05)
    assert calibration.free_space_stiffness_n_per_m is not None and not calibration.free_space_in_reference
    assert "the reference's not (it started elsewhere)" in report(calibration)


def test_a_check_in_the_session_tells_a_hand_that_changed_from_one_that_did_not(tmp_path):
    """The press of nothing again, through the calibration: the same hand is consistent; the same hand
    with its gearboxes' friction a quarter higher, or tripled, or its torque constant 10 % lower, is
    not; and the command says so with its exit status."""
    from drake_leap.calibration.check import check_calibration
    from drake_leap.calibration.routine import calibrate
    from drake_leap.calibration.sweeps import SweepSettings
    from drake_leap.scenario import real_motor_scenario

    hand = real_motor_scenario(seed=6, object=None)
    # The default sweeps: with a joint one velocity step from rest counted as stuck, the press of
    # nothing moves less with friction, and shorter sweeps' wider records leave a quarter unseen here.
    calibration = calibrate(hand)[0]
    same = check_calibration(hand, calibration)
    assert same["status"] == "consistent" and same["hand_time_s"] == hand.end_time
    changed = check_calibration(replace(hand, hand_effects={"friction_scale": 1.25}), calibration)
    assert changed["status"] == "check_calibration" and abs(changed["shift_n_per_m"]) > changed["shift_half_width_n_per_m"]
    for effects in ({"friction_scale": 3.0}, {"torque_constant_scale": 0.9}):
        assert check_calibration(replace(hand, hand_effects=effects), calibration)["status"] == "check_calibration", effects
    # A hand whose friction level beyond the model's is not the one its calibration recorded (here the
    # record moved by three of its half-widths) is named by that, its stiffness unmoved.
    moved = replace(calibration, free_space_friction_n=calibration.free_space_friction_n
                    + 3 * calibration.free_space_friction_half_width_n)
    other = check_calibration(hand, moved)
    assert abs(other["shift_n_per_m"]) <= other["shift_half_width_n_per_m"]
    assert other["status"] == "check_calibration" and other["reason"] == "its friction with nothing to press moved"
    assert abs(same["friction_shift_n"]) <= same["friction_shift_half_width_n"]
    save_calibration(calibration, tmp_path / "cal.yaml")
    out = subprocess.run([*CLI, "check", "--hand", "realistic", "--seed", "6", "--calibration", str(tmp_path / "cal.yaml"),
                          "--hand-effect", "friction_scale=3"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 1 and out.stdout.startswith("check_calibration: ") and "calibrate it again" in out.stdout
    assert out.stdout.count("\n") == 1


def test_a_pose_in_which_gravity_does_not_load_the_finger_is_refused_before_any_hand_time(monkeypatch):
    """The calibration identifies the motors from gravity on the finger: with the finger's plane
    horizontal (gravity along the joint axes) there is none, and it says so in one line, before a sweep."""
    from drake_leap.calibration import routine
    from drake_leap.scenario import real_motor_scenario

    def no_sweep(*args, **kwargs):
        raise AssertionError("a sweep ran")

    monkeypatch.setattr(routine, "run_sweeps", no_sweep)
    for rpy in ([0.0, 0.0, 0.0], [180.0, 0.0, 0.0], [0.0, 180.0, 90.0]):
        with pytest.raises(ValueError, match=r"^hand_rpy_deg \[.*\]: gravity loads the finger's joints at 0 % of what it "
                                             r"does palm down, .*calibrate in a pose where gravity acts in the finger's plane$"):
            routine.calibrate(real_motor_scenario(seed=4, object=None, hand_rpy_deg=rpy))
    with pytest.raises(AssertionError, match="a sweep ran"):  # palm down it goes on to the sweeps
        routine.calibrate(real_motor_scenario(seed=4, object=None))


def test_a_reference_stiffer_than_declared_moves_every_scale_by_as_much_and_its_tolerance_widens_it():
    """A study of an imperfect reference (simulation only): the calibration, told only the declared
    stiffness, scales every torque down by the error; the tolerance it is told joins the scale's uncertainty.
    On the ideal hand's exact presses the scale moves by the error exactly; on a realistic hand's, by it
    to within what the two presses leave uncertain."""
    from drake_leap.calibration.routine import calibrate
    from drake_leap.calibration.sweeps import SweepSettings

    sweeps = SweepSettings(duration=8.0)
    for hand in (real_motor_scenario(hand="ideal", object=None), real_motor_scenario(seed=6, object=None)):
        exact = calibrate(hand, reference_stiffness_n_per_mm=0.05, settings=sweeps)[0]
        off = calibrate(hand, reference_stiffness_n_per_mm=0.05, settings=sweeps, reference_error_percent=5.0,
                        reference_tolerance_percent=5.0)[0]
        assert off.reference_stiffness_n_per_mm == exact.reference_stiffness_n_per_mm == 0.05
        own = off.reference_uncertainty - 0.05  # a bound: added to the press's own
        assert own == pytest.approx(exact.reference_uncertainty, rel=0.5) and own > 0
        allowed = 2e-3 if hand.hand == "ideal" else float(np.hypot(own, exact.reference_uncertainty))
        assert off.reference_scale / exact.reference_scale * 1.05 == pytest.approx(1.0, abs=allowed)  # it reads 5 % stiff
    with pytest.raises(ValueError, match="^a reference error is for a simulated custom reference only"):
        calibrate(hand, reference_object="mango", settings=sweeps, reference_error_percent=5.0)


def test_a_calibration_carries_its_palm_pose_and_is_refused_in_another(tmp_path):
    """The sweeps' fit is gravity's as the calibration's pose saw it: the file records gravity's
    direction in the hand frame, and a trial with the palm turned further than the tolerance is refused
    in one line; a file from before it was recorded loads and is not checked."""
    from drake_leap.calibration.file import POSE_TOLERANCE_DEG, gravity_in_hand
    from drake_leap.trials import simulate

    down = real_motor_scenario(seed=2, object=None)
    calibration = replace(Calibration(hand=down.hand_label), gravity_in_hand=gravity_in_hand(down))
    path = tmp_path / "cal.yaml"
    save_calibration(calibration, path)
    assert load_calibration(path).gravity_in_hand == pytest.approx(gravity_in_hand(down))
    turned = replace(down, object="lemon", calibration=str(path), hand_rpy_deg=[0.0, 0.0, 0.0])
    angle = np.degrees(np.arccos(np.dot(gravity_in_hand(down), gravity_in_hand(turned))))
    assert angle > POSE_TOLERANCE_DEG
    with pytest.raises(ValueError, match=r"^calibration was made in another palm pose \(gravity \d+° from this one's"):
        simulate(turned)
    older = replace(calibration, gravity_in_hand=[])
    older.check_for(down.hand_label, down.motor, gravity_in_hand(turned))  # not recorded: not checked


def test_a_calibration_fitted_as_another_model_is_refused_in_one_line(tmp_path):
    """A file whose presses were fitted without the contact origin (as every file before it was
    fitted) gives a trial on real motors, which fits it, no free-space stiffness or scale of the same
    model: refused, saying to calibrate again; without free-space records there is nothing to mismatch."""
    from drake_leap.trials import simulate

    path = tmp_path / "old.yaml"
    save_calibration(free_space_calibration(origin_fitted=False, hand="simulated realistic hand, seed 1"), path)
    text = path.read_text()
    path.write_text("\n".join(line for line in text.splitlines() if not line.startswith("origin_fitted")))
    assert load_calibration(path).origin_fitted is False
    with pytest.raises(ValueError, match=r"^calibration's presses were fitted without the contact origin as unknown, "
                                         r"and this hand's are fitted with .*: calibrate again$"):
        simulate(real_motor_scenario(seed=1, object="lemon", calibration=str(path)))


def test_pressing_sideways_a_joint_one_velocity_step_from_rest_counts_as_stuck(monkeypatch, tmp_path):
    """With gravity across the press (the finger's plane vertical), a hand calibrated in that pose
    estimates its stiff objects within a few percent; taking a joint in stick-slip, which reads a
    velocity step either way from tick to tick, as sliding puts its Coulomb level into the force."""
    import drake_leap.station as station
    from drake_leap.calibration.routine import calibrate
    from drake_leap.trials import simulate

    hand = real_motor_scenario(seed=13, object=None, hand_rpy_deg=[-90.0, 15.5155, 0.0])

    def errors(path):
        calibration = calibrate(hand, reference_stiffness_n_per_mm=0.05)[0]
        save_calibration(calibration, path)
        return [abs(simulate(replace(hand, object=name, calibration=str(path)))[0]["error_percent"])
                for name in ("potato", "lemon", "orange")]

    counted_stuck = errors(tmp_path / "stuck.yaml")
    monkeypatch.setattr(station, "VELOCITY_STEP", 0.0)  # every non-zero reading taken as sliding
    as_sliding = errors(tmp_path / "sliding.yaml")
    assert max(counted_stuck) < 7.0 and max(as_sliding) > 10.0, (counted_stuck, as_sliding)
