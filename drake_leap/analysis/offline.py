"""Offline estimation on a recorded log, with the online code: replay the observer and the RLS tick by
tick from the logged joint angles, velocities and measured torques, and fit force on deformation.
A log of the press-and-release protocol is also run through the online diagram itself, its finger
block the recording (``systems.recorded_finger``): its estimate is the cycle estimator's, as online.

A log from simulation, the emulator or a real hand serves alike: only the contract's signals (state and
torque_measured) are read, plus the scenario in the header for the model and the contact configuration.
"""

from dataclasses import fields, replace

import numpy as np

from drake_leap.systems.estimator import deformation, estimator_step, initial_estimate
from drake_leap.systems.finger_model import FingerDynamics, FingerGeometry, make_finger_plant, squeeze_axis
from drake_leap.systems.observer import check_observer_gain, force_step, held_torque, observer_step, tip_force
from drake_leap.runlog import RunLog
from drake_leap.systems.torque_model import joint_torque
from drake_leap.scenario import Scenario
from drake_leap.station import make_diagram, make_simulator, scenario_calibration, torque_model
from drake_leap.press_release import estimates_by_cycle
from drake_leap.summary import (
    honest_ends, interval_summary, model_summary, settle, true_stiffness_n_per_mm, with_cycle_estimate,
)
from drake_leap.systems.recorded_finger import RecordedFinger


def scenario_of(log: RunLog, **overrides) -> Scenario:
    """The log's scenario, with overrides (e.g. forgetting, observer_gain) where not None, pressing as
    the run pressed: a calibration given now would make a press's log a press and release."""
    known = {f.name for f in fields(Scenario)}
    values = {k: v for k, v in log.scenario.items() if k in known}
    try:
        scenario = Scenario(**values)
        scenario.validate(require_object=False)  # a hand's log may name no object
    except ValueError as e:
        raise ValueError(f"log {log.path}, line 2: its scenario: {e}") from None
    scenario = replace(scenario, **{"protocol": scenario.press_protocol} | {k: v for k, v in overrides.items() if v is not None})
    scenario.validate(require_object=False)  # the overrides (options) named as options
    return scenario


# What no LEAP finger records (XL330-M288: 0.52 N·m stall, 10.8 rad/s at no load): a log beyond these
# is not of a finger, and replaying it would give a number that means nothing.
PLAUSIBLE = {**{f"q{i}_rad": 2 * np.pi for i in (1, 2, 3)}, **{f"v{i}_rad_per_s": 100.0 for i in (1, 2, 3)},
             **{f"tau{i}_nm": 10.0 for i in (1, 2, 3)}}


def check_rows(log: RunLog, scenario: Scenario):
    """Raises ValueError naming the line if the rows are not one control period apart, or a joint
    angle, velocity or torque is beyond ``PLAUSIBLE``."""
    steps = np.diff(log["time_s"])
    off = np.flatnonzero(np.abs(steps - scenario.period) > 1e-6 * scenario.period + 1e-9)
    if off.size:
        raise ValueError(f"log {log.path}, line {off[0] + 5}: {steps[off[0]]:g} s after the row before, "
                         f"not the control period {scenario.period:g} s of its scenario")
    for name, bound in PLAUSIBLE.items():
        beyond = np.flatnonzero(np.abs(log[name]) > bound)
        if beyond.size:
            raise ValueError(f"log {log.path}, line {beyond[0] + 4}: {name} {log[name][beyond[0]]:g} is beyond "
                             f"what a finger records ({bound:g})")


def _columns(log: RunLog, names):
    return np.column_stack([log[name] for name in names])


STATE_COLUMNS = [f"q{i}_rad" for i in (1, 2, 3)] + [f"v{i}_rad_per_s" for i in (1, 2, 3)]
TORQUE_COLUMNS = [f"tau{i}_nm" for i in (1, 2, 3)]


def log_calibration(log: RunLog, scenario: Scenario):
    """The calibration the replay takes (``station.scenario_calibration``): for a simulated hand's log
    (it has the truth) only that hand's, as online."""
    return scenario_calibration(scenario, simulated=bool(np.all(np.isfinite(log["true_force_n"]))))


def cycle_estimate_n_per_mm(log: RunLog, calibration=None):
    """The cycle estimator's stiffness at each row of a press-and-release log, N/mm (NaN before it has
    learnt), as online (``replay_diagram``); None for a log whose estimate is the RLS's."""
    scenario = scenario_of(log, calibration=calibration)
    if not estimates_by_cycle(scenario):
        return None
    check_rows(log, scenario)
    log_calibration(log, scenario)
    return replay_diagram(log, scenario)[1]["cycle_stiffness"][:, 0] * 1e-3


def replay_diagram(log: RunLog, scenario: Scenario):
    """The log through the online diagram (``station.make_diagram``), its finger block the recording:
    (the station, its logs), row for row the log's ticks."""
    intervals = log.columns.get("reading_interval_s")
    recorded = intervals is not None and np.all(np.isfinite(intervals))  # a hand's run: what its observer integrated over
    finger = RecordedFinger(_columns(log, STATE_COLUMNS), _columns(log, TORQUE_COLUMNS), scenario.period,
                            intervals if recorded else None)
    station = make_diagram(scenario, finger=finger)
    simulator = make_simulator(station)
    simulator.AdvanceTo(finger.end_time)
    return station, station.logs(simulator.get_context())


def replay(log: RunLog, scenario: Scenario):
    """Runs the observer and the estimator over the log.

    Returns:
        dict of series with the log's own timing (each row the values before that tick's update, as the
        online ports show them): ``tip_force`` (N, 2), ``observed_force`` (N), ``deformation`` (m),
        ``lagged_deformation`` (m), ``stiffness`` (N/m), ``covariance``, ``standard_error`` (N/m),
        ``interval`` (N, 2: the 95 % interval of the stiffness, N/m).
    """
    q, v = np.hsplit(_columns(log, STATE_COLUMNS), 2)
    tau = _columns(log, TORQUE_COLUMNS)
    calibration = log_calibration(log, scenario)
    plant = make_finger_plant(scenario.hand_pose(), mass_scales=None if calibration is None else calibration.mass_scale)
    dynamics, geometry = FingerDynamics(plant), FingerGeometry.from_plant(plant)
    settings = scenario.estimator_settings()
    delay = 1e-3 * (scenario.actuation_delay_ms or 0.0)  # a log from before the delay was recorded: none
    tau = np.vstack([tau[:1], held_torque(tau[1:], tau[:-1], delay, settings.period)])
    if calibration is not None:
        model = torque_model(scenario, calibration)
        tau = np.array([joint_torque(t, vk, model) for t, vk in zip(tau, v)])
    check_observer_gain(settings.observer_gain, settings.period)
    q0 = np.asarray(scenario.contact_configuration_rad, float)
    n = squeeze_axis(q0)

    N = len(q)
    out = {"tip_force": np.zeros((N, 2)), "deformation": np.zeros(N), "lagged_deformation": np.zeros(N),
           "stiffness": np.zeros(N), "covariance": np.zeros(N), "standard_error": np.zeros(N),
           "interval": np.zeros((N, 2))}
    p_prev, beta_prev, J_prev = dynamics.terms(q[0], v[0])
    r, F, F_fit = np.zeros(3), np.zeros(2), np.zeros(2)
    out["fit_force"] = np.zeros((N, 2))
    theta, P, phi, stats, interval = initial_estimate(settings)
    x_prev = deformation(q[0], q0, geometry)
    for k in range(N):
        out["tip_force"][k], out["fit_force"][k], out["stiffness"][k], out["covariance"][k] = F, F_fit, theta[0], P[0, 0]
        out["standard_error"][k], out["interval"][k] = interval[0], interval[1:]
        out["lagged_deformation"][k] = phi[0]
        x = deformation(q[k], q0, geometry)
        out["deformation"][k] = x
        if k == 0:
            continue
        # The same order as online: the estimator pairs the observer's previous force with its φ.
        theta, P, phi, stats, interval = estimator_step(theta, P, phi, stats, interval, x_prev, x, -float(n @ F), settings)
        x_prev = x
        p, beta, J = dynamics.terms(q[k], v[k])
        r, r_prev = observer_step(r, p, p_prev, tau[k], beta, beta_prev, settings.observer_gain, settings.period), r
        F = tip_force(r, J)
        F_fit = force_step(F_fit, r, r_prev, J, J_prev, settings.observer_gain, settings.period)
        p_prev, beta_prev, J_prev = p, beta, J
    out["observed_force"], out["fit_force"] = -(out["tip_force"] @ n), -(out["fit_force"] @ n)
    return out


def linear_fit(deformation_m, force_n, min_deformation):
    """Least-squares line force = K·x + b over the samples with x ≥ min_deformation: (K N/mm, b N), or Nones."""
    pressed = deformation_m >= min_deformation
    if np.count_nonzero(pressed) < 2:
        return None, None
    slope, intercept = np.polyfit(deformation_m[pressed], force_n[pressed], 1)
    return float(slope * 1e-3), float(intercept)


def interval_difference(interval, log: RunLog):
    """Largest difference of the replayed interval from the logged one, relative to the logged stiffness
    (0 where both are infinite, before anything was learnt)."""
    logged = np.column_stack([log["stiffness_low_n_per_m"], log["stiffness_high_n_per_m"]])
    both_inf = np.isinf(logged) & np.isinf(interval) & (np.sign(logged) == np.sign(interval))
    with np.errstate(invalid="ignore"):
        diff = np.where(both_inf, 0.0, np.abs(interval - logged))
    return float(np.max(diff / np.maximum(np.abs(log["stiffness_n_per_m"]), 1e-12)[:, None]))


def estimate(log: RunLog, forgetting=None, observer_gain=None, calibration=None, estimate_model=None):
    """The offline result of a log, in the keys of ``simulate --json`` plus the fits (``calibration``:
    a calibration YAML for the observer instead of the log's; ``estimate_model``: the object model to
    estimate instead of the log's).

    Returns:
        (result dict, replayed series).
    """
    scenario = scenario_of(log, forgetting=forgetting, observer_gain=observer_gain, calibration=calibration,
                           estimate_model=estimate_model)
    check_rows(log, scenario)
    series = replay(log, scenario)
    truth = None
    if log.scenario.get("stiffness_n_per_mm") is not None or log.scenario.get("object"):
        truth = scenario.target()
    x = log["deformation_m"]
    summary = interval_summary(log["time_s"], series["stiffness"], series["interval"], log["press_phase"],
                               series["observed_force"], x, scenario)
    stiffness = series["stiffness"] * 1e-3
    if estimates_by_cycle(scenario):  # the cycle estimator's, as online
        station, logs = replay_diagram(log, scenario)
        summary, stiffness = with_cycle_estimate(summary, logs, station.scenario, None, station.calibration)
    summary = model_summary(scenario, x, series["fit_force"], summary)
    k_est = summary["estimated_stiffness_n_per_mm"]
    gate = scenario.estimator_settings().min_deformation
    fit_k, fit_b = linear_fit(series["lagged_deformation"], series["observed_force"], gate)
    true_force = log["true_force_n"]
    true_fit = linear_fit(x, true_force, gate)[0] if np.all(np.isfinite(true_force)) else None
    logged = log["stiffness_n_per_m"]
    scale = np.maximum(np.abs(logged), 1e-12)
    t_settle = x_settle = None
    k_true = None if truth is None else true_stiffness_n_per_mm(scenario, x)
    if truth is not None:
        t_settle, x_settle = settle(log["time_s"], stiffness, x, k_true)
    result = {
        "log": log.path,
        "object": None if truth is None else truth.name,
        "true_stiffness_n_per_mm": k_true,
        **summary,
        "error_percent": None if truth is None else 100.0 * (k_est - k_true) / k_true,
        "deepest_deformation_mm": float(np.max(x) * 1e3),
        "settle_time_s": t_settle,
        "settle_deformation_mm": None if x_settle is None else x_settle * 1e3,
        "forgetting": scenario.forgetting,
        "observer_gain": scenario.observer_gain_per_s,
        "offline_fit_n_per_mm": fit_k,
        "offline_fit_intercept_n": fit_b,
        "true_force_fit_n_per_mm": true_fit,
        "estimator": "cycle" if estimates_by_cycle(scenario) else "rls",
        "logged_estimate_n_per_mm": float(logged[-1] * 1e-3),  # the RLS's: the log's stiffness column
        "max_relative_difference_from_logged": float(np.max(np.abs(series["stiffness"] - logged) / scale)),
        "max_interval_difference_from_logged": interval_difference(series["interval"], log),
    }
    return result | honest_ends(summary, float(np.max(x)), scenario), series
