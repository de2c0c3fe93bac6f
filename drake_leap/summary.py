"""The summary of a trial: its estimate with the interval and the status (the RLS's, the cycle
estimate's on press and release, or an object model's), against the truth where there is one, and the
hardware's lateness; as a JSON-ready dict (stiffness in N/mm, lengths in mm)."""

import numpy as np

from drake_leap.calibration.interval import Z95, cycle_summary, origin_fitted, within_precision
from drake_leap.consistency import disagreement_note, friction_agreement, loop_note, with_relaxation_check
from drake_leap.scenario import Scenario
from drake_leap.station import Station
from drake_leap.systems.cycle_estimator import hac_standard_error
from drake_leap.systems.finger_model import planar_jacobian
from drake_leap.systems.model_selection import make_series, model_estimate
from drake_leap.systems.object_models import PARAMETERS, quasi_static_stiffness
from drake_leap.systems.observer import lagged_tip_force
from drake_leap.systems.press_governor import PHASES, PRESSING

SETTLE_TOLERANCE = 0.02
# The narrowest an interval is given, relative: the simulation's own resolution (its 2 ms plant step,
# the observer's discrete lag), below which an ideal hand's noise-free RLS interval would claim more
# than the arithmetic holds (its errors reach 1.5e-3 % on the object models, docs/uncertainty.md).
RESOLUTION_FLOOR = 1e-4


def settle(times, estimates, deformation, true_stiffness, tolerance=SETTLE_TOLERANCE):
    """First moment after contact from which the estimate stays within ``tolerance`` of the truth.

    Returns:
        (seconds after contact, deformation then) or (None, None) if it never settles.
    """
    in_contact = np.flatnonzero(deformation > 0)
    if in_contact.size == 0:
        return None, None
    contact = in_contact[0]
    bad = np.flatnonzero(np.abs(estimates[contact:] - true_stiffness) > tolerance * true_stiffness)
    first_good = contact + (bad[-1] + 1 if bad.size else 0)
    if first_good >= len(times):
        return None, None
    return float(times[first_good] - times[contact]), float(deformation[first_good])


def decisive_row(phase):
    """The row whose estimate ended the press (the governor latched on it: the next row shows the new
    phase), or the last row if the press ran as planned. Returns (row, press end: depth, force_limit or
    precision)."""
    latched = np.flatnonzero(phase != PRESSING)
    if latched.size == 0:
        return len(phase) - 1, "depth"
    return max(latched[0] - 1, 0), PHASES[phase[latched[0]]]


def trial_status(k, low, high, press_end, force, x, scenario: Scenario, stop_reason=None):
    """(status, lower bound N/m or None) of an estimate k with interval [low, high], N/m: ``stopped`` at
    a safety limit; ``converged`` if the half-width is within the precision; ``stiffer_than_measurable``
    if the press force came first (the lower bound it proves: the force held over the largest
    deformation it can hide, resolution included); else ``not_converged``."""
    if stop_reason is not None:
        return "stopped", None
    if within_precision(k, low, high, scenario):
        return "converged", None
    if press_end == "force_limit":
        settings = scenario.estimator_settings()
        return "stiffer_than_measurable", force / (max(x, settings.min_deformation) + settings.deformation_resolution)
    return "not_converged", None


def interval_summary(times, stiffness, interval, phase, force, x, scenario: Scenario, stop_reason=None):
    """The estimate's part of a summary (N/mm, mm, N) from the per-tick series (N/m, m, N)."""
    row, press_end = decisive_row(phase)
    k, (low, high) = float(stiffness[row]), interval[row]
    if stop_reason is None:
        # After a hold at the press force, the hold's last row: the finger at rest, the force seen whole.
        row = len(phase) - 1 if press_end == "force_limit" else row
        k, (low, high) = float(stiffness[row]), interval[row]
    low, high = min(low, k * (1 - RESOLUTION_FLOOR)), max(high, k * (1 + RESOLUTION_FLOOR))
    status, bound = trial_status(k, low, high, press_end, float(force[row]), float(x[row]), scenario, stop_reason)
    return {
        "estimated_stiffness_n_per_mm": k * 1e-3,
        "stiffness_interval_n_per_mm": [float(low) * 1e-3, float(high) * 1e-3],
        "status": status,
        "stop_reason": stop_reason,
        "stiffness_lower_bound_n_per_mm": None if bound is None else bound * 1e-3,
        "precision_percent": scenario.precision_percent,
        "press_end": press_end,
        "known_at_time_s": float(times[row]),
        "known_at_deformation_mm": float(x[row]) * 1e3,
        "known_at_force_n": float(force[row]),
    }


def free_space_summary(calibration, scenario: Scenario, cycle):
    """What the calibration's free-space stiffness did to the cycle estimate: its value, N/mm, and
    whether it was subtracted (None, None without one or without a cycle estimate)."""
    if not cycle or calibration is None or calibration.free_space_stiffness_n_per_m is None:
        return {"free_space_stiffness_n_per_mm": None, "free_space_subtracted": None}
    return {"free_space_stiffness_n_per_mm": 1e-3 * calibration.free_space_stiffness_n_per_m,
            "free_space_subtracted": calibration.free_space_applies(scenario)}


def cycle_standard_error(logs, scenario: Scenario):
    """The cycle estimate's standard error at the end of a run of ``scenario`` (as the chain knew it),
    N/m: Newey–West over the samples it learnt (``cycle_estimator.hac_standard_error``); NaN without a
    cycle estimate."""
    if "cycle_sample" not in logs:
        return float("nan")
    return hac_standard_error(logs["cycle_sample"], origin=origin_fitted(scenario))


def cycle_half_width(logs, scenario: Scenario):
    """The cycle estimate's 95 % half-width at the end of a calibrated run but for the force scale's
    part, N/m: 1.96 of its standard errors (``cycle_standard_error``; NaN without a cycle estimate)."""
    return Z95 * cycle_standard_error(logs, scenario)


def with_cycle_estimate(estimate, logs, scenario: Scenario, stop_reason, calibration=None):
    """(the estimate, its per-tick stiffness series in N/mm): on press and release the cycle estimate
    (the log's last row, with the station's ``calibration``) in place of the RLS's ``estimate``, else
    the RLS's own; a press ended at the precision gives the cycle checkpoint's estimate it ended on. A
    calibrated cycle estimate whose friction level disagrees with the calibration's
    (``consistency.friction_agreement``), or whose calibration pressed at another loop
    (``consistency.loop_note``), is ``check_calibration``, with a note."""
    if "cycle_stiffness" not in logs:
        return estimate, logs["stiffness"][:, 0] * 1e-3
    series = logs["cycle_stiffness"][:, 0] * 1e-3
    estimate = estimate | cycle_summary(float(series[-1]), cycle_standard_error(logs, scenario) * 1e-3, logs["cycle_sample"],
                                        scenario, calibration)
    row, press_end = decisive_row(logs["press_phase"][:, 0])
    if press_end == "precision" and "checkpoint_stiffness" in logs:  # the estimate the press ended on, not one after it
        k, (low, high) = 1e-3 * float(logs["checkpoint_stiffness"][row, 0]), 1e-3 * logs["checkpoint_interval"][row]
        estimate |= {"estimated_stiffness_n_per_mm": k, "stiffness_interval_n_per_mm": [float(low), float(high)],
                     "status": "converged" if within_precision(k, low, high, scenario) else "not_converged"}
    notes = [] if not scenario.stop_at_precision or "checkpoint_stiffness" in logs else [
        "the press could not end at the precision: on real motors that needs a calibration of this press that recorded "
        f"its cycles (drake-leap calibrate with the same --protocol {scenario.press_protocol}, --depth, --cycles and loop)"]
    if note := loop_note(calibration, scenario):  # measured at another loop's stick-slip: the interval does not allow for it
        estimate["status"], notes = "check_calibration", [note] + notes
    agreement = friction_agreement(logs["cycle_sample"], calibration, origin_fitted(scenario))
    estimate |= {key: None if agreement is None else agreement[key] for key in ("friction_change_n", "friction_tolerance_n")}
    if agreement is not None and not agreement["agrees"]:
        estimate["status"], notes = "check_calibration", [disagreement_note(agreement)] + notes
    estimate["status"] = "stopped" if stop_reason is not None else estimate["status"]
    return estimate | ({"model_note": "; ".join(notes)} if notes else {}), series


def summarize(station: Station, logs, wall_time, stop_reason=None):
    """The result of a trial as a JSON-ready dict (stiffness in N/mm, lengths in mm): the estimate with
    its 95 % interval and status, and, where the truth is known, the error against it.

    The truth is what the finger block holds as far as the station knows it (``station.target``): the
    scenario's object for the simulated hand, and for a swapped block (hardware, or a block of your
    own) only the ``target`` it tells (``run`` tells the hardware block the ``--object`` given). A block
    that tells none is judged against nothing: ``true_stiffness_n_per_mm`` and ``error_percent`` are None.

    Args:
        station: the station the trial ran (``station.make_diagram``).
        logs: its logs (``Station.logs``).
        wall_time: the trial's wall time, s.
        stop_reason: why the run stopped early, if it did (its status is then ``stopped``).
    """
    target = station.target
    x = logs["deformation"][:, 0]
    force = -(logs["tip_force"] @ station.squeeze_axis)
    s = station.scenario
    estimate = interval_summary(logs["time"], logs["stiffness"][:, 0], logs["stiffness_interval"], logs["press_phase"][:, 0],
                                force, x, s, stop_reason)
    rls_estimate = estimate["estimated_stiffness_n_per_mm"]
    estimate, series = with_cycle_estimate(estimate, logs, s, stop_reason, station.calibration)
    true_model, k_true = judged_against(station, x)
    t_settle = x_settle = None
    if k_true is not None:
        t_settle, x_settle = settle(logs["time"], series, x, k_true)
    if "cycle_stiffness" not in logs and s.estimate_model == "spring":  # after a precision stop, in its settle
        row, press_end = decisive_row(logs["press_phase"][:, 0])
        latched_at = float(logs["time"][row]) if press_end == "precision" else None  # the governor's latch time
        estimate = with_relaxation_check(estimate, logs["time"], x, force, s, latched_at)
    fits_force = force if s.estimate_model == "spring" else fit_force(logs, s, station.squeeze_axis)  # spring: no fit
    estimate = model_summary(s, x, fits_force, estimate) | {
        "true_parameters": None if true_model is None else dict(true_model.parameters)}
    for model in ("hunt_crossley", "kelvin_voigt"):  # the online estimators' last estimates, beside the fits at the end
        if f"{model}_parameters" in logs:
            estimate[f"online_{model}_parameters"] = dict(zip(PARAMETERS[model], logs[f"{model}_parameters"][-1].tolist()))
    k_est = estimate["estimated_stiffness_n_per_mm"]
    true_force = logs.get("true_contact_force")
    return {
        "object": None if target is None else target.name,
        "true_stiffness_n_per_mm": k_true,
        **estimate,
        "error_percent": None if k_true is None else 100.0 * (k_est - k_true) / k_true,
        "deepest_deformation_mm": float(np.max(x) * 1e3),
        "peak_true_force_n": None if true_force is None else float(np.max(true_force)),
        "settle_time_s": t_settle,
        "settle_deformation_mm": None if x_settle is None else x_settle * 1e3,
        "wall_time_s": wall_time,
        **settings_summary(s),
        "estimator": "cycle" if "cycle_stiffness" in logs else "rls",
        "rls_estimate_n_per_mm": rls_estimate,
        **free_space_summary(station.calibration, s, "cycle_stiffness" in logs),
        **lateness_summary(logs, s.period, station.finger),
    } | honest_ends(estimate, float(np.max(x)), s, real_motors=getattr(station.finger, "real_motors", False))


# Statuses with no estimate to give: the data never pressed anything, or do not fit a spring.
NO_ESTIMATE = ("no_contact", "does_not_fit", "slipped")  # slipped: the pinch's object moved in the grasp


def honest_ends(estimate, max_deformation, s: Scenario, real_motors=False):
    """What a summary says at the ends of what it can know: an open bound is None (null in JSON) and
    an interval never reaches below 0; stiffer than measurable, no contact and an estimate that does
    not fit a spring (not positive) have no estimate (None) and no error; a ``note`` says what to do
    when the hand has real motors (a realistic one, or ``real_motors``: a hand's) and no calibration, or
    what to check."""
    k = estimate["estimated_stiffness_n_per_mm"]
    low, high = (None if b is None or not np.isfinite(b) else float(b) for b in estimate["stiffness_interval_n_per_mm"])
    out, notes = {"stiffness_interval_n_per_mm": [None if low is None else max(low, 0.0), high]}, []
    status = estimate["status"]
    min_mm = s.estimator_settings().min_deformation * 1e3
    learnt = not (low is None and high is None)
    if status not in ("stopped", "stiffer_than_measurable") and (max_deformation * 1e3 < min_mm or not learnt):
        status = "no_contact"
        notes.append(f"no contact: nothing was learnt (the deformation reached {max_deformation * 1e3:.3g} mm; learning "
                     f"starts beyond {min_mm:g} mm): was the object there, the start pose in contact, the run long enough?")
    elif status not in ("stopped", "stiffer_than_measurable") and not (k is not None and np.isfinite(k) and k > 0):
        status = "does_not_fit"
        notes.append(f"the data do not fit a spring (fitted K = {k:.4g} N/mm, not positive): check that the object "
                     "was pressed, the joint signs and zero offsets of the hardware config, and the calibration")
    if status in ("stiffer_than_measurable", *NO_ESTIMATE) or (status == "stopped" and not (k is not None and np.isfinite(k))):
        out |= {"estimated_stiffness_n_per_mm": None, "error_percent": None}
        if status == "stiffer_than_measurable":
            out["stiffness_interval_n_per_mm"] = [estimate["stiffness_lower_bound_n_per_mm"], None]
        elif status in NO_ESTIMATE:
            out["stiffness_interval_n_per_mm"] = [None, None]
    real_motors = real_motors or s.hand == "realistic"
    if real_motors and s.method == "project" and s.calibration is None:
        notes.append("real motors, uncalibrated: the interval allows for their published worst case; calibrate the hand "
                     "(drake-leap calibrate ... --reference-stiffness K -o cal.yaml) and give --calibration cal.yaml")
    if estimate.get("model_note"):
        notes.append(estimate["model_note"])
    return out | {"status": status, "note": "; ".join(notes) or None}


def settings_summary(s: Scenario):
    """The scenario's main settings, as a summary reports them (the protocol as run)."""
    return {"depth_mm": s.depth_mm, "duration_s": s.duration_s, "rate_hz": s.rate_hz, "forgetting": s.forgetting,
            "max_force_n": s.max_force_n, "observer_gain": s.observer_gain_per_s, "compensation": s.compensation,
            "hand": s.hand, "seed": s.seed, "method": s.method, "protocol": s.press_protocol, "calibration": s.calibration}


def judged_against(station: Station, x):
    """(true model or None, true stiffness N/mm or None) for ``summarize``: the scenario's object's when
    the station holds it, a swapped block's own ``target`` (its stiffness, as a spring) otherwise."""
    target, s = station.target, station.scenario
    if target is None:
        return None, None
    if target == s.target():
        return s.true_model(), true_stiffness_n_per_mm(s, x)
    return None, target.stiffness_n_per_mm


def true_stiffness_n_per_mm(scenario: Scenario, x):
    """The simulated object's quasi-static stiffness at the largest deformation of ``x`` (m), N/mm: the
    Table I (or given) K for the spring; None if no object is known."""
    target, model = scenario.target(), scenario.true_model()
    if target is None:
        return None
    if model.name == "spring":
        return target.stiffness_n_per_mm if not scenario.object_parameters else model["stiffness_n_per_m"] * 1e-3
    return quasi_static_stiffness(model, float(np.max(x))) * 1e-3


def fit_force(logs, scenario: Scenario, squeeze_axis_H):
    """The pressing force the object-model fits compare with, N per row: each tick's residual (logged
    a row later) lagged in force space through the tick's mean Jacobian (``observer.lagged_tip_force``)."""
    geometry = scenario.geometry()
    jacobians = np.array([planar_jacobian(q, geometry) for q in logs["state"][:-1, :3]])
    settings = scenario.estimator_settings()
    force = lagged_tip_force(logs["external_torque"][1:], jacobians, settings.observer_gain, settings.period)
    return np.concatenate([[0.0], -(force @ squeeze_axis_H)])


def reads_encoders(scenario: Scenario):
    """Whether the joints were read through real encoders: a hand (its deformation resolution is
    set) or a simulated hand other than the ideal one."""
    return scenario.deformation_resolution_mm > 0 or scenario.hand != "ideal"


def model_summary(scenario: Scenario, x, force, estimate):
    """The estimate in the object model's words, added to (and, beyond the spring, replacing the
    stiffness of) ``estimate`` (``interval_summary``'s): ``object_model``, ``estimate_model`` (the one
    used or chosen), ``parameters`` and ``parameter_intervals`` (SI, units in the keys), and with
    ``auto`` every candidate's fit in ``model_fits``. ``estimated_stiffness_n_per_mm`` is the
    quasi-static stiffness at the largest deformation reached; its status is ``converged`` when its
    interval is within the precision (a stop or a press ended by the force keeps its status)."""
    low, high = estimate["stiffness_interval_n_per_mm"]
    out = dict(estimate, object_model=scenario.object_model, estimate_model="spring",
               parameters={"stiffness_n_per_m": estimate["estimated_stiffness_n_per_mm"] * 1e3},
               parameter_intervals={"stiffness_n_per_m": [low * 1e3, high * 1e3]}, model_fits=None)
    settings = scenario.estimator_settings()
    series = make_series(x, force, settings.period, settings.observer_gain, settings.min_deformation,
                         fit_offset=settings.deformation_resolution > 0, smooth=reads_encoders(scenario))
    depth = float(np.max(x))
    if scenario.estimate_model == "spring" or not np.any(series.rows):
        return out
    chosen, report, reports = model_estimate(series, scenario.estimate_model, depth)
    k, (low, high) = report["quasi_static_stiffness_n_per_mm"], report["quasi_static_interval_n_per_mm"]
    status = estimate["status"]
    if status in ("converged", "not_converged"):
        status = "converged" if within_precision(k, low, high, scenario) else "not_converged"
    out.update(estimated_stiffness_n_per_mm=k, stiffness_interval_n_per_mm=[low, high], status=status,
               estimate_model=chosen, parameters=report["parameters"], parameter_intervals=report["parameter_intervals"],
               known_at_deformation_mm=depth * 1e3,
               model_fits=reports if scenario.estimate_model == "auto" else None)
    return out


def lateness_summary(logs, period, finger=None):
    """On hardware: whether the run kept to the wall clock (paced), the ticks that ran late (by more
    than the sweeps' stop limit, else half a period), the largest lateness, the longest the motors
    held a command, and the mean and worst interval between ticks, ms; from the block's own record of
    every tick (``finger.ticks``: (wall clock, lateness) s) where it has one, so that the figures are
    those a stop saw, its last ticks included."""
    if "lateness" not in logs:
        return {}
    ticks, limit_s = getattr(finger, "ticks", None), getattr(finger, "max_lateness_s", None)
    ages = getattr(finger, "command_ages", None)
    late = logs["lateness"][:, 0] if not ticks else np.array([lateness for _, lateness in ticks])
    intervals = np.diff([wall for wall, _ in ticks]) if ticks and len(ticks) > 1 else np.array([])
    return {"paced": bool(getattr(finger, "paced", False)),
            "late_ticks": int(np.sum(late > (0.5 * period if limit_s is None else limit_s))),
            "max_lateness_ms": float(np.max(late, initial=0.0) * 1e3),
            "max_command_age_ms": float(np.max(ages) * 1e3) if ages else None,
            "mean_tick_interval_ms": float(np.mean(intervals) * 1e3) if intervals.size else None,
            "worst_tick_interval_ms": float(np.max(intervals) * 1e3) if intervals.size else None}
