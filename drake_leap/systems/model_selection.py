"""Which object model: fit the candidates, choose by the information criterion, and report the result
in the summary's words (parameters with SI units in their keys, their 95 % intervals, and the
quasi-static stiffness every model answers "how stiff is it?" with).

``estimate_model`` is one of ``object_models.MODELS`` or ``auto``; ``spring`` is the paper's online RLS
(``estimator``), which the summary reports as it always has.
"""

import numpy as np

from drake_leap.systems.estimator import t975
from drake_leap.systems.model_fits import CRITERION, Fit, Series, fit, smooth_deformation
from drake_leap.systems.object_models import MODELS, quasi_static_stiffness

ESTIMATE_MODELS = MODELS + ("auto",)


def check_estimate_model(name):
    if name not in ESTIMATE_MODELS:
        raise ValueError(f"unknown estimate model '{name}' (known: {', '.join(ESTIMATE_MODELS)})")


def make_series(x, force, period, observer_gain, min_deformation, fit_offset=False, smooth=False):
    """The fits' Series from per-row deformation (m) and observed force (N): rows past the gate
    (``fit_offset``: fit the contact origin's offset too, on a hand; ``smooth``: x read through
    encoders, smoothed first, ``smooth_deformation``)."""
    x, force = np.asarray(x, float), np.asarray(force, float)
    if smooth:
        x = smooth_deformation(x)
    rows = (x >= min_deformation) & np.isfinite(force)
    rows[0] = False
    return Series(x, np.where(np.isfinite(force), force, 0.0), period, observer_gain, rows, fit_offset)


def fit_models(series: Series, names):
    """{name: Fit} of each candidate (fits that fail numerically are left out)."""
    fits = {}
    for name in names:
        try:
            fits[name] = fit(name, series)
        except (np.linalg.LinAlgError, ValueError, TypeError):
            continue
    return fits


def choose(fits):
    """The name of the fit with the lowest criterion."""
    return min(fits, key=lambda name: fits[name].criterion)


def quasi_static_interval(fit_: Fit, depth):
    """(quasi-static stiffness, standard error, 95 % low, high), N/m, at the measured ``depth`` (m; with
    the fit's contact offset added), by the delta method: the statistical part from the parameters'
    standard errors, the timing bias carried through whole."""
    depth = depth + fit_.contact_offset
    keys = list(fit_.model.parameters)
    values = np.array([fit_.model[k] for k in keys])
    k_qs = quasi_static_stiffness(fit_.model, depth)
    gradient = []
    for i, v in enumerate(values):
        step = 1e-6 * max(abs(v), 1e-6)
        bumped = dict(fit_.model.parameters)
        bumped[keys[i]] = v + step
        gradient.append((quasi_static_stiffness(type(fit_.model)(fit_.model.name, bumped), depth) - k_qs) / step)
    # The parameters' errors are correlated; without their covariance here, combine them as if not
    # (an overestimate where they compensate, as k and n of Hunt–Crossley do).
    se = float(np.sqrt(sum((g * fit_.standard_errors[k]) ** 2 for g, k in zip(gradient, keys))))
    bias = abs(sum(g * fit_.biases[k] for g, k in zip(gradient, keys)))
    half = t975(max(fit_.samples - len(keys), 1)) * se + bias
    return k_qs, float(np.hypot(se, bias / np.sqrt(3.0))), k_qs - half, k_qs + half


def fit_report(fit_: Fit, depth):
    """One fit as JSON-ready values: parameters, intervals, quasi-static stiffness (N/mm) and interval."""
    k_qs, _, low, high = quasi_static_interval(fit_, depth)
    return {
        "parameters": dict(fit_.model.parameters),
        "parameter_intervals": fit_.intervals,
        "quasi_static_stiffness_n_per_mm": k_qs * 1e-3,
        "quasi_static_interval_n_per_mm": [low * 1e-3, high * 1e-3],
        "residual_rms_n": float(np.sqrt(fit_.sse / fit_.samples)),
        "contact_offset_mm": fit_.contact_offset * 1e3,
        CRITERION.lower(): fit_.criterion,
    }


def model_estimate(series: Series, estimate_model, depth):
    """The model estimate of a trial: (chosen name, its report, {name: report} of every fit), or None
    for ``spring`` (the paper's online RLS answers)."""
    check_estimate_model(estimate_model)
    if estimate_model == "spring":
        return None
    names = MODELS if estimate_model == "auto" else (estimate_model,)
    fits = fit_models(series, names)
    if not fits:
        raise ValueError(f"no {estimate_model} fit was possible (too little contact?)")
    chosen = choose(fits)
    reports = {name: fit_report(f, depth) for name, f in fits.items()}
    return chosen, reports[chosen], reports
