"""A trial's own data checked against what its estimate assumes: that the object holds its force
like a spring in a hold (``with_relaxation_check``), and that the hand is what its calibration saw
(``friction_agreement``).

The cycle estimate fits F = K x + f sgn ẋ; f is the friction the calibrated torque model left, seen
as a pressing force. The calibration's free-space press measured the same level with nothing to
press (``free_space_friction_n``, with its half-width). A hand whose gearboxes changed since (worn,
warm, another lubricant) shows another f under every press, and its estimates are off by what the
calibration no longer describes; the trial sees it without a press of nothing.

The level grows with the load the gearboxes carry, which the free-space press does not load. Where
the calibration recorded its reference press's level under its largest force, the trial's expected
level is the line between the two presses at the trial's largest force (the load's share measured,
per hand and pose); the comparison allows for the half-widths of all three (in quadrature:
independent presses) and for ``LOAD_FRICTION_SHARE`` of the trial's largest pressing force, what the
realistic hands of seeds 1–4 showed unchanged beyond the half-widths (at most 0.7 %, palm down,
before the reference's level was recorded), rounded up (docs/uncertainty.md).
"""

import numpy as np

from drake_leap.calibration.file import LOOP_OF_PRESS, free_space_press_of
from drake_leap.calibration.interval import Z95
from drake_leap.scenario import Scenario
from drake_leap.systems.cycle_estimator import hac_friction

LOAD_FRICTION_SHARE = 0.01


def friction_agreement(samples, calibration, origin=False):
    """The trial's friction level (its fit, the origin fitted with ``origin``) against its calibration's: {"friction_change_n": f − f_free,
    "friction_tolerance_n": what it may be, "agrees": whether it is within}, N; None when either is
    missing (no release in the trial, or a calibration without a free-space friction)."""
    if calibration is None or calibration.free_space_friction_n is None:
        return None
    f, half, peak = friction_under_load(samples, origin)
    if f is None:
        return None
    load = max(peak, 0.0)
    expected, spread = expected_friction(calibration, load)
    change = f - expected
    tolerance = float(np.hypot(half, spread)) + LOAD_FRICTION_SHARE * load
    return {"friction_change_n": float(change), "friction_tolerance_n": tolerance, "agrees": bool(abs(change) <= tolerance)}


def friction_under_load(samples, origin=False):
    """(f, its 95 % half-width, the largest pressing force learnt), N: the friction level a press's
    cycle fit (the origin fitted with ``origin``) found beyond the model's, and the load it was found
    under; Nones where the fit has no release."""
    f, se = hac_friction(samples, origin=origin)
    if not (np.isfinite(f) and np.isfinite(se)):
        return None, None, None
    rows = np.asarray(samples, float)
    return float(f), float(Z95 * se), float(np.max(rows[rows[:, 3] > 0.5, 2]))


def expected_friction(calibration, peak):
    """(level, its 95 % half-width), N: the friction level a trial pressing up to ``peak`` N should show,
    on the line through the free-space press's level (no load) and the reference press's (under its
    largest force), where both were recorded; else the free-space press's."""
    c = calibration
    if c.reference_friction_n is None:
        return c.free_space_friction_n, c.free_space_friction_half_width_n
    a = peak / c.reference_peak_force_n
    level = (1.0 - a) * c.free_space_friction_n + a * c.reference_friction_n
    return float(level), float(np.hypot((1.0 - a) * c.free_space_friction_half_width_n, a * c.reference_friction_half_width_n))


def disagreement_note(agreement):
    """One line saying what the trial saw and what to do."""
    return (f"check_calibration: the gearboxes' friction level moved by {agreement['friction_change_n']:+.4f} N since the "
            f"calibration (it may move {agreement['friction_tolerance_n']:.4f} N): the hand is not what the calibration saw, "
            "and the interval does not allow for that; calibrate it again (drake-leap calibrate), or check it (drake-leap check)")


def loop_note(calibration, s: Scenario):
    """One line if the calibration's presses ran another loop (rate, kp, kd) than ``s``'s, else None:
    its friction levels and its scale were measured with stick and slip at that loop, not this one."""
    if calibration is None or calibration.free_space_stiffness_n_per_m is None:  # no press recorded
        return None
    theirs, ours = (list(map(float, press[LOOP_OF_PRESS])) for press in (calibration.free_space_press, free_space_press_of(s)))
    if all(np.isclose(a, b, rtol=1e-9) for a, b in zip(theirs, ours)):
        return None
    return (f"the calibration pressed at {theirs[0]:g} Hz (kp {theirs[1]:g}, kd {theirs[2]:g}), this run at {ours[0]:g} Hz "
            f"(kp {ours[1]:g}, kd {ours[2]:g}): calibrate again with this loop, or give this run the calibration's "
            f"--rate {theirs[0]:g} --kp {theirs[1]:g} --kd {theirs[2]:g}")


def hold_relaxation(times, x, force, s: Scenario, latched_at=None):
    """How the object behaved in the hold after a press to depth, where a spring holds its force:
    (relative change of force over the hold, F/x at its start and at its end, N/mm), the first
    5/K_O of the hold skipped (the observer catching up); None without such a hold (0.2 s at least).
    ``latched_at``: the press ended early then (s), and its hold is the governor's settle."""
    hold = (s.duration_s, times[-1]) if latched_at is None else (latched_at, latched_at + s.governor_settings().settle)
    start = hold[0] + 5.0 / s.observer_gain_per_s
    rows = np.flatnonzero((times >= start) & (times <= hold[1] + 1e-9))
    # At least 0.2 s of it, to within a tick (the settle's end need not fall on one).
    if s.press_protocol != "press" or rows.size < 2 or times[rows[-1]] - start < 0.2 - s.period - 1e-9 or x[rows[0]] <= 0:
        return None
    first, last = rows[0], rows[-1]
    if force[first] <= 0 or x[last] <= 0:
        return None
    k_start, k_end = force[first] / x[first] * 1e-3, force[last] / x[last] * 1e-3
    return float(force[last] / force[first] - 1.0), float(k_start), float(k_end)


def with_relaxation_check(estimate, times, x, force, s: Scenario, latched_at=None):
    """The spring estimate, honest about an object that is not a spring: when its force relaxed in the
    hold by more than half the precision (a viscoelastic object), the interval widens to take the
    stiffness at the hold's start and end, the status is at most ``not_converged`` and a note says so."""
    relaxed = hold_relaxation(times, x, force, s, latched_at)
    if relaxed is None or abs(relaxed[0]) <= 0.5e-2 * s.precision_percent or estimate["status"] not in ("converged", "not_converged"):
        return estimate
    change, k_start, k_end = relaxed
    low, high = estimate["stiffness_interval_n_per_mm"]
    note = (f"the force changed by {100 * change:+.1f} % in the hold, where a spring holds it: the object is not a spring "
            "(viscoelastic?); the interval takes the stiffness at the hold's start and end (try --estimate-model auto)")
    return estimate | {"stiffness_interval_n_per_mm": [min(low, k_start, k_end), max(high, k_start, k_end)],
                       "status": "not_converged", "model_note": note}
