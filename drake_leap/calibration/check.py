"""The calibration checked in the session, before a batch of trials: the calibration's press of
nothing again, through the calibration, on the hand as it is now (7 s of hand time with the
real-motor loop). A hand that warmed or wore since it was calibrated may show another stiffness with
nothing to press, another friction level beyond the model's (the fit's coefficient of the motion's
sign), or fit the calibrated model far worse (its half-width grows with the friction the model does
not predict). The check measures all three, and says whether the stiffness or the friction level
moved beyond both measurements' own uncertainty or the half-width grew past ``MAX_WIDTH_GROWTH`` times; it corrects nothing (friction that changed acts on an object's press through the load
as well, which a press of nothing cannot see: docs/decisions.md), so a hand that fails it is
calibrated again."""

from dataclasses import replace

import numpy as np

from drake_leap.calibration.file import Calibration
from drake_leap.calibration.presses import with_free_space_press

MAX_WIDTH_GROWTH = 3.0  # beyond this the press of nothing no longer fits the calibrated model


def check_calibration(scenario, calibration: Calibration, config=None):
    """Presses nothing as the trials press (``scenario``'s press; ``config``: the hand on its bus, None:
    the simulated hand), through ``calibration`` without its free-space stiffness.

    Returns:
        a report dict: ``calibrated_n_per_m`` and ``now_n_per_m`` (each with its 95 % half-width),
        their ``shift_n_per_m`` and its half-width, the friction level's ``friction_shift_n`` and its
        half-width (None if the calibration did not record it), ``hand_time_s``, ``status``:
        ``consistent``, or ``check_calibration`` (the hand is not what the calibration saw: calibrate
        again) when either shift is beyond its half-width, the half-width grew more than
        ``MAX_WIDTH_GROWTH`` times, or the press of nothing stopped at a safety limit; and ``reason``.
    """
    from drake_leap.trials import RunStopped

    if calibration.free_space_stiffness_n_per_m is None:
        raise ValueError("the calibration has no press of nothing to check against: calibrate again (drake-leap calibrate)")
    bare = replace(calibration, free_space_stiffness_n_per_m=None, free_space_half_width=0.0, free_space_friction_n=None,
                   free_space_friction_half_width_n=None)
    before, h_before = calibration.free_space_stiffness_n_per_m, calibration.free_space_half_width
    report = {"calibrated_n_per_m": before, "calibrated_half_width_n_per_m": h_before, "now_n_per_m": None,
              "now_half_width_n_per_m": None, "shift_n_per_m": None, "shift_half_width_n_per_m": None,
              "hand_time_s": scenario.end_time}
    try:
        now, seconds = with_free_space_press(scenario, config, bare)
    except RunStopped as e:  # in free space, through the calibration: the model is badly off
        return report | {"status": "check_calibration", "reason": f"the press of nothing stopped: {e}"}
    after, h_after = now.free_space_stiffness_n_per_m, now.free_space_half_width
    half = float(np.hypot(h_before, h_after))
    report |= {"now_n_per_m": after, "now_half_width_n_per_m": h_after, "shift_n_per_m": after - before,
               "shift_half_width_n_per_m": half, "hand_time_s": seconds} | friction_shift(calibration, now)
    if abs(after - before) > half:
        return report | {"status": "check_calibration", "reason": "its stiffness with nothing to press moved"}
    if report["friction_shift_n"] is not None and abs(report["friction_shift_n"]) > report["friction_shift_half_width_n"]:
        return report | {"status": "check_calibration", "reason": "its friction with nothing to press moved"}
    if h_after > MAX_WIDTH_GROWTH * max(h_before, 1e-9):
        return report | {"status": "check_calibration",
                         "reason": f"it fits the calibration {h_after / max(h_before, 1e-9):.1f} times worse"}
    return report | {"status": "consistent", "reason": None}


def friction_shift(before: Calibration, now: Calibration):
    """How far the friction level beyond the model's moved between two presses of nothing, N, with the
    95 % half-width of the difference; None where either press did not record it."""
    if before.free_space_friction_n is None or now.free_space_friction_n is None:
        return {"friction_shift_n": None, "friction_shift_half_width_n": None}
    return {"friction_shift_n": now.free_space_friction_n - before.free_space_friction_n,
            "friction_shift_half_width_n": float(np.hypot(before.free_space_friction_half_width_n,
                                                          now.free_space_friction_half_width_n))}


def check_text(report):
    """The check in one line."""
    r = report
    if r["now_n_per_m"] is None:
        return f"check_calibration: {r['reason']}; the hand has changed since it was calibrated: calibrate it again"
    words = (f"the hand shows {r['now_n_per_m']:+.3f} ± {r['now_half_width_n_per_m']:.3f} N/m with nothing to press, where "
             f"its calibration measured {r['calibrated_n_per_m']:+.3f} ± {r['calibrated_half_width_n_per_m']:.3f}: "
             f"a shift of {r['shift_n_per_m']:+.3f} ± {r['shift_half_width_n_per_m']:.3f} N/m")
    if r.get("friction_shift_n") is not None:
        words += f", and its friction beyond the model's by {1e3 * r['friction_shift_n']:+.1f} ± {1e3 * r['friction_shift_half_width_n']:.1f} mN"
    words += f" ({r['hand_time_s']:.1f} s of hand time)"
    if r["status"] == "consistent":
        return f"consistent: {words}"
    return f"check_calibration: {words}; {r['reason']}: the hand has changed since it was calibrated, calibrate it again"
