"""What a summary says at the ends of what it can know: no number where there is no estimate, open
bounds as null (strict JSON), intervals never below zero, an object that is not a spring not called
converged, and the one line that says what to do."""

import json
import subprocess

import pytest
from conftest import CLI

from drake_leap.scenario import Scenario
from drake_leap.trials import simulate


def strict(text):
    def refuse(constant):
        raise ValueError(f"not strict JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def run(*args, cwd=None):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=300, cwd=cwd)


def test_stiffer_than_measurable_is_a_bound_with_an_open_top_in_strict_json():
    out = run("simulate", "--stiffness", "40", "--json")
    assert out.returncode == 0, out.stderr
    r = strict(out.stdout)
    assert r["status"] == "stiffer_than_measurable" and r["estimated_stiffness_n_per_mm"] is None and r["error_percent"] is None
    low, high = r["stiffness_interval_n_per_mm"]
    assert high is None and low == r["stiffness_lower_bound_n_per_mm"] and 0 < low <= 40


def test_a_log_cut_before_contact_has_no_estimate_and_says_so(tmp_path):
    assert run("simulate", "--object", "mango", "--duration", "1", "--hold", "0", "--log", "m.csv", cwd=tmp_path).returncode == 0
    lines = (tmp_path / "m.csv").read_text().splitlines()
    (tmp_path / "cut.csv").write_text("\n".join(lines[:8]) + "\n")
    out = run("estimate", "cut.csv", "--json", cwd=tmp_path)
    r = strict(out.stdout)
    assert out.returncode == 1 and r["status"] == "no_contact" and r["estimated_stiffness_n_per_mm"] is None
    assert r["stiffness_interval_n_per_mm"] == [None, None] and r["error_percent"] is None
    assert out.stderr.startswith("drake-leap: no estimate: no contact") and out.stderr.count("\n") == 1


@pytest.mark.parametrize("model", ["burgers", "standard_linear_solid"])
def test_an_object_that_relaxes_in_the_hold_is_not_called_a_converged_spring(model):
    summary = simulate(Scenario(object="mango", object_model=model))[0]
    assert summary["status"] == "not_converged" and "not a spring" in summary["note"]
    low, high = summary["stiffness_interval_n_per_mm"]
    assert high - low > 0.02 * summary["estimated_stiffness_n_per_mm"]
    spring = simulate(Scenario(object="mango"))[0]
    assert spring["status"] == "converged" and spring["note"] is None


def test_uncalibrated_real_motors_say_how_to_calibrate_and_intervals_stay_above_zero():
    summary = simulate(Scenario(object="sponge_ball", hand="realistic", seed=3))[0]
    assert "calibrate the hand" in summary["note"] and summary["stiffness_interval_n_per_mm"][0] >= 0.0
    assert "calibrate" not in (simulate(Scenario(object="sponge_ball", hand="realistic", seed=3, method="paper"))[0]["note"] or "")


@pytest.mark.parametrize("model, obj", [("hunt_crossley", "potato"), ("kelvin_voigt", None)])
def test_a_converged_estimate_of_the_ideal_hand_holds_its_truth_to_the_simulations_resolution(model, obj):
    """Noise-free, the RLS's own interval is ten-thousandths of a percent wide; an object model's
    quasi-static truth differs from its slope by up to about 1e-3 %: the interval is never narrower than
    the simulation's resolution (summary.RESOLUTION_FLOOR), so a converged estimate holds it."""
    from drake_leap.summary import RESOLUTION_FLOOR

    scenario = Scenario(object=obj, object_model=model) if obj else Scenario(object=None, stiffness_n_per_mm=0.2, object_model=model)
    summary = simulate(scenario)[0]
    low, high = summary["stiffness_interval_n_per_mm"]
    assert summary["status"] == "converged" and low <= summary["true_stiffness_n_per_mm"] <= high
    assert high - low >= 2 * RESOLUTION_FLOOR * summary["estimated_stiffness_n_per_mm"] * (1 - 1e-9)
