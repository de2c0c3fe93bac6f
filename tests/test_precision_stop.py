"""--precision: the press ends as soon as the estimate is precise enough, on the ideal hand (the RLS)
and on real motors (the cycle checkpoint, from a calibration of the same press that recorded its
cycles), and the estimate it ends on is honest."""

from dataclasses import replace

import numpy as np
import pytest
import yaml

from drake_leap.calibration.file import BY_CYCLE_KEYS, load_calibration, save_calibration
from drake_leap.calibration.interval import estimate_at_cycle
from drake_leap.scenario import Scenario, real_motor_scenario
from drake_leap.systems.trajectory import cycle_end_times
from drake_leap.trials import simulate


@pytest.mark.parametrize("name", ["lemon", "sponge_ball"])
def test_on_the_ideal_hand_the_press_ends_early_and_converged(name):
    result, *_ = simulate(Scenario(object=name, stop_at_precision=True))
    assert result["press_end"] == "precision" and result["status"] == "converged"
    assert result["deepest_deformation_mm"] < 0.5 * result["depth_mm"]
    low, high = result["stiffness_interval_n_per_mm"]
    assert low <= result["true_stiffness_n_per_mm"] <= high


@pytest.mark.parametrize("model", ["burgers", "standard_linear_solid"])
def test_a_viscoelastic_object_stopped_early_is_never_converged_and_wrong(model):
    """The precision stop's settle is long enough to see the force relax where a spring holds it."""
    result, *_ = simulate(Scenario(object="mango", object_model=model, stop_at_precision=True))
    low, high = result["stiffness_interval_n_per_mm"]
    assert result["press_end"] == "precision" and result["status"] == "not_converged"
    assert "not a spring" in result["note"]


@pytest.fixture(scope="module")
def rising_calibration(tmp_path_factory):
    """An unseen realistic hand calibrated on the rising press, with its cycles recorded."""
    from drake_leap.calibration.routine import calibrate

    hand = real_motor_scenario(seed=31, object=None, protocol="rising")
    calibration, _, _ = calibrate(hand, reference_stiffness_n_per_mm=0.05)
    path = tmp_path_factory.mktemp("rising") / "cal.yaml"
    save_calibration(calibration, path)
    return hand, path


def test_the_calibration_records_its_presses_cycles_and_their_last_is_the_whole(rising_calibration):
    hand, path = rising_calibration
    calibration = load_calibration(path)
    cycles = hand.press_cycles
    assert len(calibration.reference_by_cycle) == len(calibration.free_space_by_cycle) == cycles == 5
    last, ratio = calibration.at_cycle(cycles)
    assert ratio == pytest.approx(1.0) and last.free_space_stiffness_n_per_m == pytest.approx(calibration.free_space_stiffness_n_per_m)
    assert last.reference_uncertainty == pytest.approx(calibration.reference_uncertainty)
    # fewer cycles, less learnt: the reference's own uncertainty shrinks as its cycles add up
    assert calibration.reference_uncertainty_by_cycle[0] > calibration.reference_uncertainty_by_cycle[-1]
    assert calibration.at_cycle(0) is None and calibration.at_cycle(cycles + 1) is None


def test_on_real_motors_the_press_ends_at_a_cycle_with_the_estimate_taken_there(rising_calibration):
    """At a loose precision the rising press ends after an early cycle; the estimate is the checkpoint's,
    which is the calibrated fit of the samples of the cycles so far (``estimate_at_cycle``), and holds
    the truth."""
    hand, path = rising_calibration
    trial = replace(hand, object="orange", calibration=str(path), stop_at_precision=True, precision_percent=10.0)
    result, logs, station = simulate(trial)
    assert result["press_end"] == "precision" and result["status"] == "converged"
    assert result["deepest_deformation_mm"] < hand.depth_mm - 0.5
    low, high = result["stiffness_interval_n_per_mm"]
    assert low <= result["true_stiffness_n_per_mm"] <= high
    ends = cycle_end_times(trial.press_protocol, trial.duration_s, trial.hold_s, trial.press_cycles)
    latched = np.flatnonzero(logs["press_phase"][:, 0] != 0)[0]
    cycle = int(np.sum(np.asarray(ends) <= logs["time"][latched - 1] + 0.5 * trial.period))
    samples = logs["cycle_sample"][logs["time"] <= ends[cycle - 1] + 1e-9]
    k, lo, hi = estimate_at_cycle(cycle, samples, station.scenario, station.calibration)
    assert 1 <= cycle < trial.press_cycles
    assert result["estimated_stiffness_n_per_mm"] == pytest.approx(1e-3 * k, rel=1e-9)
    assert result["stiffness_interval_n_per_mm"] == pytest.approx([1e-3 * lo, 1e-3 * hi], rel=1e-9)


def test_without_the_cycles_recorded_the_press_runs_to_depth_and_says_why(rising_calibration, tmp_path):
    hand, path = rising_calibration
    older = tmp_path / "older.yaml"
    document = yaml.safe_load(path.read_text())
    older.write_text(yaml.safe_dump({key: value for key, value in document.items() if key not in BY_CYCLE_KEYS}))
    assert load_calibration(older).at_cycle(1) is None
    result, *_ = simulate(replace(hand, object="orange", calibration=str(older), stop_at_precision=True, precision_percent=10.0))
    assert result["press_end"] == "depth" and "could not end at the precision" in result["note"]


def test_the_realistic_grid_measures_where_the_presses_end():
    """bench --realistic --precision P: calibrated on the rising press, each trial stopping at P (10 %: the
    contact origin, read through encoders, is most of the error at the shallow cycles); the
    figures say how many ended early and how deep the presses went."""
    from drake_leap.analysis.realistic import realistic_grid, realistic_grid_text

    base = replace(real_motor_scenario(hand="ideal"), stop_at_precision=True, precision_percent=10.0)
    result = realistic_grid(seeds=[33, 34], objects=("orange",), base=base, workers=0)
    calibrated, rows = result["summary"]["calibrated"], result["rows"]
    early = [row for row in rows if row["calibrated_press_end"] == "precision"]
    assert early and calibrated["ended_at_precision"] == len(early)
    assert all(row["calibrated_deepest_mm"] < base.depth_mm - 0.5 for row in early)
    assert all(row["calibrated_press_end"] == "depth" for row in rows if row not in early)
    assert calibrated["median_deepest_mm"] == pytest.approx(np.median([row["calibrated_deepest_mm"] for row in rows]))
    assert result["summary"]["paper"]["ended_at_precision"] == 0  # its worst-case interval never gets there
    assert f"each press to end once within ±10 % (of 5 mm): calibrated {len(early)} ended early" in realistic_grid_text(result)


def test_the_estimators_cost_is_measured_block_by_block(rising_calibration):
    """bench --estimators: each block's update timed, and the checkpoint's fit at a cycle's end over
    every sample of the press (its cost is the press's samples', not a constant)."""
    from drake_leap.benchmarks.estimators import estimator_cost_text, estimator_tick_cost

    _, path = rising_calibration
    cost = estimator_tick_cost(ticks=20, seed=31, calibration_path=str(path))
    assert all(cost[key] > 0 for key in ("rls", "cycle", "checkpoint", "checkpoint_at_cycle_end"))
    assert cost["over_rls"] > 1.0 and cost["learnt_samples"] > 100
    assert "x the RLS alone" in estimator_cost_text(cost)
