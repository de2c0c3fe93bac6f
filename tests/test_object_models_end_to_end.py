"""Object models through the whole diagram (short presses): the simulated object is the model, the
estimate recovers it, ``auto`` chooses it, the summary and the command line carry the names; bad
parameters end in one line."""

import json
import subprocess

import numpy as np
import pytest

from conftest import CLI
from drake_leap.scenario import Scenario, load_scenario
from drake_leap.systems.object_models import MODELS
from drake_leap.trials import simulate

SHORT = dict(duration_s=2.0, hold_s=1.0)


@pytest.mark.parametrize("model", ["hunt_crossley", "standard_linear_solid"])
def test_auto_chooses_the_simulated_model_and_recovers_its_quasi_static_stiffness(model):
    summary, _, _ = simulate(Scenario(object="potato", object_model=model, estimate_model="auto", **SHORT))
    assert summary["object_model"] == model and summary["estimate_model"] == model
    assert set(summary["model_fits"]) == set(MODELS)
    assert summary["estimated_stiffness_n_per_mm"] == pytest.approx(summary["true_stiffness_n_per_mm"], rel=0.01)
    for key, value in summary["true_parameters"].items():
        tolerance = 0.02 if key == "exponent" else 0.01 * value  # the 1 % (measured: 0.54 % at most)
        assert summary["parameters"][key] == pytest.approx(value, abs=tolerance), key
    low, high = summary["stiffness_interval_n_per_mm"]
    assert low <= summary["true_stiffness_n_per_mm"] <= high
    online = summary["online_hunt_crossley_parameters"]  # the bank ran beside the linear estimator
    if model == "hunt_crossley":
        assert online["exponent"] == pytest.approx(1.5, abs=0.02)


@pytest.mark.parametrize("label, model", [("firm_custom", "kelvin_voigt"), ("soft_custom", "burgers")])
def test_rate_parameters_within_one_percent_on_the_ideal_hand(label, model):
    """The study's two worst cases before the observer modelled the motors' delay (c = K·20 ms: 8.3 %;
    Burgers k_M 7.3 %), at the paper's settings: every parameter within 1 % (measured 0.20 %, 0.63 %)."""
    from drake_leap.analysis.model_study import parameter_errors, study_scenarios

    (scenario,) = [s for name, s in study_scenarios(models=(model,), objects=()) if name == label]
    summary, _, _ = simulate(scenario)
    errors = parameter_errors(summary["true_parameters"], summary["model_fits"][model]["parameters"])
    assert summary["estimate_model"] == model and max(abs(e) for e in errors.values()) < 1.0, errors


@pytest.mark.parametrize("args, message", [
    (["--calibrate"], "--calibrate is for a simulated hand with real motors: add --hand realistic"),
    (["--calibrate", "--emulated", "--hand", "realistic"], "--calibrate and --emulated"),
])
def test_models_study_options_refused_in_one_line(args, message):
    out = subprocess.run([*CLI, "models", *args], capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and out.stderr.count("\n") == 1 and message in out.stderr, out.stderr


def test_smoothing_keeps_a_quadratic_and_averages_counts():
    from drake_leap.systems.model_fits import smooth_deformation

    t = np.linspace(0.0, 1.0, 80)
    smooth = 1e-3 * (1 + 2 * t - 3 * t ** 2)
    np.testing.assert_allclose(smooth_deformation(smooth), smooth, atol=1e-15)
    counts = np.round(smooth / 4e-5) * 4e-5  # read in 40 µm steps: Δx over a tick is mostly the steps'
    rate_error = np.std(np.diff(counts) - np.diff(smooth))
    assert np.std(np.diff(smooth_deformation(counts)) - np.diff(smooth)) < 0.25 * rate_error  # measured 0.19


def test_the_spring_is_still_the_papers_and_other_models_mislead_it():
    spring, _, _ = simulate(Scenario(object="lemon", **SHORT))
    assert spring["estimate_model"] == "spring" and spring["object_model"] == "spring" and spring["model_fits"] is None
    assert spring["parameters"] == {"stiffness_n_per_m": pytest.approx(spring["estimated_stiffness_n_per_mm"] * 1e3)}
    relaxing, _, _ = simulate(Scenario(object="lemon", object_model="standard_linear_solid", **SHORT))
    assert relaxing["estimate_model"] == "spring"
    assert relaxing["error_percent"] > 2.0  # the unrelaxed force read as stiffness


def test_scenario_yaml_names_the_model_and_its_parameters(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("object: tomato\nobject_model: kelvin_voigt\nobject_parameters: {damping_n_s_per_m: 3.0}\n"
                    "estimate_model: kelvin_voigt\n")
    scenario = load_scenario(path)
    assert scenario.true_model().parameters == {"stiffness_n_per_m": 36.0, "damping_n_s_per_m": 3.0}
    out = subprocess.run([*CLI, "simulate", "--scenario", str(path), "--duration", "2", "--json"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["object_model"] == "kelvin_voigt" and result["estimate_model"] == "kelvin_voigt"
    assert set(result["parameters"]) == set(result["parameter_intervals"]) == {"stiffness_n_per_m", "damping_n_s_per_m"}
    assert result["parameters"]["stiffness_n_per_m"] == pytest.approx(36.0, rel=0.01)


@pytest.mark.parametrize("args, message", [
    (["--object-model", "hunt_crossley", "--object-parameter", "exponent=-1"], "exponent must be positive"),
    (["--object-model", "standard_linear_solid", "--object-parameter", "relaxation_time_s=0"], "relaxation_time_s must be positive"),
    (["--object-model", "standard_linear_solid", "--object-parameter", "instantaneous_stiffness_n_per_m=10"],
     "relaxed stiffness 36 N/m is above the instantaneous one 10 N/m"),
    (["--object-model", "kelvin_voigt", "--object-parameter", "damping=2"], "unknown parameter damping"),
    (["--object-parameter", "stiffness_n_per_m"], "expected KEY=NUMBER"),
])
def test_bad_model_parameters_end_in_one_line(args, message):
    out = subprocess.run([*CLI, "simulate", "--object", "tomato", *args], capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and out.stdout == ""
    assert out.stderr.count("\n") == 1 and message in out.stderr, out.stderr


def test_a_stateful_object_is_freed_with_its_station():
    import gc
    import weakref

    _, _, station = simulate(Scenario(object="lemon", object_model="burgers", duration_s=0.2, hold_s=0.0))
    contact = station.finger.GetSubsystemByName("spring_object")
    assert type(contact).__name__ == "ObjectContact"
    alive = weakref.ref(contact)
    del station, contact
    gc.collect()
    assert alive() is None


@pytest.mark.parametrize("text, message", [
    ("object_parameters: [1, 2]\n", "object_parameters must be a mapping of names to numbers"),
    ("object_model: 5\n", "object_model must be a name"),
])
def test_bad_model_keys_in_yaml_end_in_one_line(tmp_path, text, message):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        load_scenario(path)


def test_yaml_numbers_in_the_parameters_read_as_numbers(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("object_model: hunt_crossley\nobject_parameters: {damping_s_per_m: 5e0}\n")
    assert load_scenario(path).true_model()["damping_s_per_m"] == 5.0


def test_the_cost_of_each_object_model_is_measured_against_the_spring():
    """``drake-leap models --cost``: a trial per object model, its wall time over the spring's."""
    out = subprocess.run([*CLI, "models", "--cost", "--repeats", "1", "--json"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert set(result) == set(MODELS) and result["spring"]["ratio_to_spring"] == 1.0
    assert all(r["trial_wall_s"] > 0 and r["fit_wall_s"] >= 0 for r in result.values())


def test_the_spring_estimator_is_never_confidently_wrong_on_a_viscoelastic_object():
    """models --spring, reduced: on every model the default estimator's converged estimates hold the
    quasi-static stiffness; the relaxing objects (standard linear solid, Burgers) are never converged."""
    from drake_leap.analysis.model_study import spring_honesty, spring_honesty_text

    counts = spring_honesty(objects=("lemon",), extra=False)
    assert set(counts) == {"spring", "kelvin_voigt", "hunt_crossley", "standard_linear_solid", "burgers"}
    assert all(c["converged_inside"] == c["converged"] for c in counts.values())
    assert counts["spring"]["converged"] == 1
    assert counts["standard_linear_solid"]["converged"] == counts["burgers"]["converged"] == 0
    assert "0 of 1 converged" in spring_honesty_text(counts)
