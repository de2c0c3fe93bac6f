"""The calibrated cycle estimate's 95 % interval: what the trial's fit, the reference press's force
scale and the free-space stiffness each leave uncertain (docs/uncertainty.md), and, uncalibrated, the
worst-case bound that stays."""

import numpy as np

from drake_leap.scenario import Scenario, friction_force_bound_n
from drake_leap.systems.cycle_estimator import Z95, force_error_gain, hac_fit, origin_sensitivity
from drake_leap.systems.estimator import relative_half_width

TORQUE_CONSTANT_SPREAD = 0.10  # the XL330's torque constant about its nominal (BAM: 0.30-0.39 N·m/A)


def within_precision(k, low, high, scenario: Scenario):
    """Whether the interval [low, high] of a positive estimate k is within the scenario's precision."""
    return relative_half_width(k, low, high) <= scenario.precision_percent / 100.0


def scale_uncertainty(calibration):
    """How far a calibration's force scale may be off, relative: its reference press's own uncertainty,
    else (none pressed, or a file from before it was recorded) the torque constant's spread."""
    spread = calibration.reference_uncertainty
    return TORQUE_CONSTANT_SPREAD if spread is None else spread


def free_space_half_width(calibration, scenario: Scenario, k):
    """What the calibration's free-space stiffness â (half-width h, N/m) may have put the cycle estimate
    ``k`` (N/mm) off, N/mm, with r = K/K_ref. Its error e moves an estimate it was subtracted from by e,
    and, through a reference press it was subtracted from too, by e·r the other way: h·|1 − r| when
    both took it. A press it was not subtracted from has a stiffness of its own, unknown, taken as
    large as |â| + h; through the reference press, which fixed the scale, that press's part enters
    times r. Without a reference: h subtracted, |â| + h not."""
    c = calibration
    if c.free_space_stiffness_n_per_m is None:
        return 0.0
    h, applies = c.free_space_half_width, c.free_space_applies(scenario)
    size = abs(c.free_space_stiffness_n_per_m) + h
    if c.reference_stiffness_n_per_mm is None:
        return 1e-3 * (h if applies else size)
    ratio = abs(k) / c.reference_stiffness_n_per_mm
    if applies and c.free_space_in_reference:
        return 1e-3 * h * abs(1.0 - ratio)
    return 1e-3 * ((h if applies else size) + ratio * (h if c.free_space_in_reference else size))


def origin_fitted(scenario: Scenario):
    """Whether the cycle fit takes the contact origin as unknown and fits it (an intercept): wherever it
    is known only to ``deformation_resolution_mm`` (read through encoders), not exactly."""
    return scenario.deformation_resolution_mm > 0


def origin_share(samples, scenario: Scenario):
    """How far the contact origin, known to ``deformation_resolution_mm`` (half an encoder count at the
    tip on real motors; 0 on the ideal hand), may have moved a cycle fit of ``samples``, relative to K:
    0 where the fit takes the origin as unknown (``origin_fitted``)."""
    g = origin_sensitivity(samples, origin=origin_fitted(scenario))
    return 1e-3 * scenario.deformation_resolution_mm * abs(g) if np.isfinite(g) else 0.0


def uniform_half_width(bound):
    """The 95 % half-width a uniform error within ±``bound`` takes among normal ones: 1.96 of its
    standard deviations, bound/√3."""
    return Z95 * bound / np.sqrt(3.0)


def cycle_summary(k, standard_error, samples, scenario: Scenario, calibration=None):
    """The cycle estimate's part of a summary (N/mm): its 95 % interval and status (docs/uncertainty.md),
    from the ``samples`` its fit learnt (rows [φ m, σ, F N, learnt]).

    With a ``calibration`` (the station's) the interval is statistical: 1.96 standard deviations of the
    sum of four independent errors, each measured: the trial's fit (``standard_error``, N/mm:
    Newey–West over its samples), the force scale's (its reference press's own, relative u at 95 %, as
    K̂·u/(1 − u)), the free-space stiffness's (``free_space_half_width``, at 95 %) and the contact
    origin's (``origin_share``, relative, uniform within it: K̂·origin/√3). Uncalibrated,
    the fit cannot see friction that is not one level times the sign of the motion, nor the torque
    constant, so the interval stays a bound however wide: 1.96 standard errors plus the scenario's
    friction force bound at every joint on every sample, through the fit
    (``cycle_estimator.force_error_gain``), plus the torque constant's spread (±10 % of the nominal on
    the XL330), plus the origin's bound K̂·origin."""
    friction, origin = friction_force_bound_n(scenario), origin_share(samples, scenario)
    if calibration is not None:
        u = scale_uncertainty(calibration)  # of the reference's estimate: the true K is within K̂/(1 ± u)
        parts = (standard_error, u / (1.0 - u) * abs(k) / Z95, free_space_half_width(calibration, scenario, k) / Z95,
                 uniform_half_width(abs(k) * origin) / Z95)
        half = Z95 * float(np.sqrt(sum(p * p for p in parts)))
    else:
        bias = abs(k) * origin
        if friction > 0:  # real motors: their friction through the fit (1/m), their torque constant's spread
            gain = force_error_gain(samples, origin=origin_fitted(scenario))
            bias = friction * gain * 1e-3 + TORQUE_CONSTANT_SPREAD * abs(k) + bias
        half = Z95 * standard_error + bias
    return {"estimated_stiffness_n_per_mm": k, "stiffness_interval_n_per_mm": [k - half, k + half],
            "status": "converged" if within_precision(k, k - half, k + half, scenario) else "not_converged"}


def estimate_at_cycle(cycle, samples, scenario: Scenario, calibration):
    """The calibrated estimate at the end of ``cycle`` (1, 2, ...) from the samples learnt so far (rows
    [φ m, σ, F N, learnt]), as (K, low, high), N/m: the fit of both branches, less the free-space
    stiffness of as many cycles, over what the reference press's estimate then was of its whole one,
    with the interval of those cycles' records (``Calibration.at_cycle``, ``cycle_summary``); NaNs
    before both branches were learnt, or where the calibration recorded no such cycle."""
    view, fit = calibration.at_cycle(cycle), hac_fit(samples, origin=origin_fitted(scenario))
    if view is None or fit is None or not fit.both:
        return float("nan"), float("nan"), float("nan")
    view, ratio = view
    k = (fit.coefficients[0] - view.free_space_stiffness_n_per_m) / ratio
    standard_error = float(np.sqrt(max(fit.covariance[0, 0], 0.0))) / ratio
    low, high = cycle_summary(1e-3 * k, 1e-3 * standard_error, samples, scenario, view)["stiffness_interval_n_per_mm"]
    return float(k), 1e3 * low, 1e3 * high
