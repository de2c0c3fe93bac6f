"""The object-model study: every model on the six Table I objects (catalogue parameters) and on two
objects of other parameters, each estimated with ``auto`` (so that one trial gives the fit of every
candidate, the true model's among them, and the one the criterion chose); the errors of the true
model's fit and the confusion table of the choice."""

import contextlib
import os
import tempfile
from dataclasses import replace

import numpy as np

from drake_leap.scenario import Scenario
from drake_leap.systems.object_models import MODELS, PARAMETERS
from drake_leap.systems.spring_object import OBJECTS
from drake_leap.trials import simulate

# Two objects beyond the catalogue: other stiffnesses and diameters, and parameters in other ratios
# than the catalogue's (given as multiples of the object's K, N/m, and in seconds).
EXTRA_OBJECTS = {
    "soft_custom": (0.05, 45.0, {
        "kelvin_voigt": lambda K: {"damping_n_s_per_m": 0.1 * K},
        "hunt_crossley": lambda K: {"stiffness_n_per_m_pow_n": K / 5e-3 ** 0.3, "exponent": 1.3, "damping_s_per_m": 5.0},
        "standard_linear_solid": lambda K: {"instantaneous_stiffness_n_per_m": 1.5 * K, "relaxation_time_s": 0.3},
        "burgers": lambda K: {"maxwell_stiffness_n_per_m": 2.5 * K, "maxwell_viscosity_n_s_per_m": 60 * K,
                              "kelvin_stiffness_n_per_m": 5 / 3 * K, "kelvin_viscosity_n_s_per_m": 0.2 * K},
    }),
    "firm_custom": (0.1, 55.0, {
        "kelvin_voigt": lambda K: {"damping_n_s_per_m": 0.02 * K},
        "hunt_crossley": lambda K: {"stiffness_n_per_m_pow_n": K / 5e-3 ** 0.8, "exponent": 1.8, "damping_s_per_m": 15.0},
        "standard_linear_solid": lambda K: {"instantaneous_stiffness_n_per_m": 3.0 * K, "relaxation_time_s": 1.0},
        "burgers": lambda K: {"maxwell_stiffness_n_per_m": 4 * K, "maxwell_viscosity_n_s_per_m": 20 * K,
                              "kelvin_stiffness_n_per_m": 4 / 3 * K, "kelvin_viscosity_n_s_per_m": 0.8 * K},
    }),
}


def study_scenarios(base: Scenario = None, models=MODELS, objects=None, extra=True):
    """The study as data: (object label, scenario) for each object and model, estimated with ``auto``."""
    base = base or Scenario()
    out = []
    for name in objects or OBJECTS:
        for model in models:
            out.append((name, replace(base, object=name, stiffness_n_per_mm=None, diameter_mm=None, object_model=model,
                                      object_parameters={}, estimate_model="auto")))
    for name, (k, diameter, overrides) in (EXTRA_OBJECTS.items() if extra else ()):
        for model in models:
            parameters = overrides[model](k * 1e3) if model in overrides else {}
            out.append((name, replace(base, object=None, stiffness_n_per_mm=k, diameter_mm=diameter, object_model=model,
                                      object_parameters=parameters, estimate_model="auto")))
    return out


def parameter_errors(true_parameters, estimated):
    """Relative error, %, of each parameter (the exponent: its difference, as it is)."""
    return {key: (estimated[key] - value) if key == "exponent" else 100.0 * (estimated[key] - value) / value
            for key, value in true_parameters.items()}


def study_row(label, summary):
    """One trial's row: the true model's fit against the truth, the choice, the paper's RLS."""
    truth, fits = summary["object_model"], summary["model_fits"] or {}
    fit = fits.get(truth)
    k_true = summary["true_stiffness_n_per_mm"]
    return {
        "object": label,
        "object_model": truth,
        "chosen": summary["estimate_model"],
        "parameter_errors": None if fit is None else parameter_errors(summary["true_parameters"], fit["parameters"]),
        "truth_in_intervals": None if fit is None else all(
            low <= summary["true_parameters"][key] <= high for key, (low, high) in fit["parameter_intervals"].items()),
        "quasi_static_error_percent": None if fit is None else 100.0 * (fit["quasi_static_stiffness_n_per_mm"] - k_true) / k_true,
        "paper_rls_error_percent": None,  # filled from the logs by run_model_study
        "true_stiffness_n_per_mm": k_true,
        "wall_time_s": summary["wall_time_s"],
    }


def run_model_study(base: Scenario = None, runner=simulate, **kwargs):
    """Rows of ``study_row`` for ``study_scenarios(base, **kwargs)`` (serially), each trial run by
    ``runner`` (scenario → (summary, logs, station): ``simulate``, or a hand's run)."""
    rows = []
    for label, scenario in study_scenarios(base, **kwargs):
        summary, logs, _ = runner(scenario)
        row = study_row(label, summary)
        k_rls = float(logs["stiffness"][-1, 0]) * 1e-3
        row["paper_rls_error_percent"] = 100.0 * (k_rls - row["true_stiffness_n_per_mm"]) / row["true_stiffness_n_per_mm"]
        rows.append(row)
    return rows


@contextlib.contextmanager
def calibrated(base: Scenario):
    """``base`` with a calibration of its simulated hand (free space, then a reference press on a
    ``realistic.REFERENCE_N_PER_MM`` object, as ``drake-leap bench --realistic``), its YAML in a
    folder that lives as long as the context; also the calibration's hand time, s."""
    from drake_leap.analysis.realistic import REFERENCE_N_PER_MM, calibration_trial

    result, _ = calibration_trial(replace(base, object=None, stiffness_n_per_mm=REFERENCE_N_PER_MM))
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "calibration.yaml")
        with open(path, "w") as f:
            f.write(result["calibration_yaml"])
        yield replace(base, calibration=path), result["hand_time_s"]


def confusion(rows, models=MODELS):
    """{true model: {chosen model: count}}."""
    table = {m: {c: 0 for c in models} for m in models}
    for r in rows:
        table[r["object_model"]][r["chosen"]] += 1
    return table


def worst_errors(rows):
    """Per model: the largest |error| of each parameter (%; the exponent absolute) and of the
    quasi-static stiffness (%) over the rows."""
    out = {}
    for model in MODELS:
        mine = [r for r in rows if r["object_model"] == model and r["parameter_errors"] is not None]
        if not mine:
            continue
        out[model] = {key: max(abs(r["parameter_errors"][key]) for r in mine) for key in PARAMETERS[model]}
        out[model]["quasi_static_percent"] = max(abs(r["quasi_static_error_percent"]) for r in mine)
        out[model]["truth_in_intervals"] = sum(bool(r["truth_in_intervals"]) for r in mine)
        out[model]["trials"] = len(mine)
    return out


def study_text(rows):
    """The study as text: the worst errors per model, then the confusion table."""
    lines = ["worst error of the true model's fit over the objects (% ; exponent: absolute)"]
    for model, errors in worst_errors(rows).items():
        parts = [f"{key} {value:.3f}" for key, value in errors.items() if key not in ("truth_in_intervals", "trials")]
        lines.append(f"  {model:<22} " + ", ".join(parts) + f"; truth in all intervals {errors['truth_in_intervals']}/{errors['trials']}")
    lines.append("auto's choice (rows: true model; columns: chosen)")
    table = confusion(rows)
    short = {m: m[:6] for m in MODELS}
    lines.append(f"  {'':<22} " + " ".join(f"{short[m]:>7}" for m in MODELS))
    for m in MODELS:
        lines.append(f"  {m:<22} " + " ".join(f"{table[m][c]:>7d}" for c in MODELS))
    correct = sum(table[m][m] for m in MODELS)
    lines.append(f"  correct: {correct} of {len(rows)}")
    paper = [abs(r["paper_rls_error_percent"]) for r in rows]
    lines.append(f"the paper's RLS (last estimate) against the quasi-static stiffness: up to {np.max(paper):.1f} % off")
    return "\n".join(lines)


def model_demo(base: Scenario = None, models=MODELS):
    """One trial per model on ``base``'s object, each estimated with its own model: {model: dict of
    ``summary`` and the series (per tick) ``deformation_mm``, ``true_deformation_mm``, ``true_force_n``,
    ``observed_force_n``, ``fitted_force_n`` (the fitted model's prediction of the observed force),
    ``rls_n_per_mm`` (the paper's RLS estimate) and ``time_s``}, for the notebook's loops."""
    from drake_leap.systems.model_fits import predict
    from drake_leap.summary import fit_force, reads_encoders
    from drake_leap.systems.model_selection import make_series
    from drake_leap.systems.object_models import ObjectModel

    base = base or Scenario()
    out = {}
    for model in models:
        scenario = replace(base, object_model=model, estimate_model=model)
        summary, logs, station = simulate(scenario)
        settings = scenario.estimator_settings()
        x, force = logs["deformation"][:, 0], fit_force(logs, station.scenario, station.squeeze_axis)
        series = make_series(x, force, settings.period, settings.observer_gain, settings.min_deformation,
                             smooth=reads_encoders(scenario))
        fitted = predict(ObjectModel(summary["estimate_model"], summary["parameters"]), series)
        out[model] = {"summary": summary, "deformation_mm": x * 1e3, "true_deformation_mm": logs["true_deformation"][:, 0] * 1e3,
                      "true_force_n": logs["true_contact_force"][:, 0], "observed_force_n": force, "fitted_force_n": fitted,
                      "rls_n_per_mm": logs["stiffness"][:, 0] * 1e-3, "time_s": logs["time"]}
    return out


def model_words(r):
    """The object model's estimate: its parameters with their 95 % intervals (and, with auto, what was
    chosen from what); None for the paper's spring on a spring."""
    if r.get("estimate_model", "spring") == "spring" and r.get("object_model", "spring") == "spring":
        return None
    if r["estimate_model"] == "spring":
        return f"object {r['object_model']}, estimated as the paper's spring"
    values = ", ".join(f"{key} {value:.4g} [{low:.4g}, {high:.4g}]" for (key, value), (low, high)
                       in zip(r["parameters"].items(), r["parameter_intervals"].values()))
    chosen = (f", chosen by BIC from {', '.join(r['model_fits'])}" if r.get("model_fits") else "")
    return (f"estimated as {r['estimate_model']}{chosen}: {values}; K is the quasi-static stiffness at "
            f"{r['known_at_deformation_mm']:.2f} mm (object {r['object_model']})")


def demo_rows(demo):
    """Per model of ``model_demo``: (model, the true quasi-static stiffness, the paper's RLS's last
    estimate and the model's, N/mm; each parameter's error, %, the exponent's as a difference;
    whether the truth is inside every 95 % interval)."""
    rows = []
    for model, run in demo.items():
        s = run["summary"]
        inside = all(low <= s["true_parameters"][key] <= high for key, (low, high) in s["parameter_intervals"].items())
        rows.append((model, s["true_stiffness_n_per_mm"], float(run["rls_n_per_mm"][-1]), s["estimated_stiffness_n_per_mm"],
                     parameter_errors(s["true_parameters"], s["parameters"]), inside))
    return rows


def demo_text(rows):
    """``demo_rows`` as text: two lines per model."""
    lines = []
    for model, k_true, k_rls, k_model, errors, inside in rows:
        lines.append(f"{model:<22} quasi-static {k_true:.5f} N/mm; paper's RLS {k_rls:.5f} ({100 * (k_rls - k_true) / k_true:+.2f} %); "
                     f"model {k_model:.5f} ({100 * (k_model - k_true) / k_true:+.3f} %)")
        lines.append("    " + ", ".join(f"{key} {err:+.3f}" for key, err in errors.items()) + f"; truth inside the intervals: {inside}")
    return "\n".join(lines)


def spring_honesty(base: Scenario = None, runner=simulate, extra=True, objects=None):
    """The default spring estimator on every model and object of the study: per model, the trials,
    those ``converged``, and of those the ones whose interval holds the truth (the object's
    quasi-static stiffness at the depth reached); a viscoelastic object must not be confidently wrong."""
    out = {}
    for _, scenario in study_scenarios(base, objects=objects, extra=extra):
        summary = runner(replace(scenario, estimate_model="spring"))[0]
        low, high = summary["stiffness_interval_n_per_mm"]
        k = summary["true_stiffness_n_per_mm"]
        inside = (low is None or low <= k) and (high is None or k <= high)
        counts = out.setdefault(scenario.object_model, {"trials": 0, "converged": 0, "converged_inside": 0})
        counts["trials"] += 1
        counts["converged"] += summary["status"] == "converged"
        counts["converged_inside"] += summary["status"] == "converged" and inside
    return out


def spring_honesty_text(counts):
    lines = ["the default spring estimator on each object model: converged, and of those the truth inside the interval"]
    for model, c in counts.items():
        lines.append(f"  {model:<22} {c['converged']} of {c['trials']} converged, {c['converged_inside']} of those with the truth inside")
    return "\n".join(lines)
