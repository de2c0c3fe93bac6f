"""Running trials: one simulated squeeze (``simulate``) or one on Dynamixel motors (``run_on_hand``),
with the run log written whatever happens, the safety limits, and the summary of a trial."""

import time
from dataclasses import asdict, replace

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

from drake_leap.runlog import LogError, LogWriter
from drake_leap.scenario import Scenario
from drake_leap.station import Station, make_diagram, make_simulator
from drake_leap.systems.estimator import deformation, relative_half_width
from drake_leap.systems.model_selection import make_series, model_estimate
from drake_leap.systems.object_models import PARAMETERS, quasi_static_stiffness
from drake_leap.systems.press_governor import PHASES, PRESSING

SETTLE_TOLERANCE = 0.02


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
    if relative_half_width(k, low, high) <= scenario.precision_percent / 100.0:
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


def cycle_summary(k, standard_error, scenario: Scenario):
    """The cycle estimate's part of a summary (N/mm): its 95 % interval and status."""
    half = 1.96 * standard_error
    converged = np.isfinite(k) and half <= scenario.precision_percent / 100.0 * abs(k)
    return {"estimated_stiffness_n_per_mm": k, "stiffness_interval_n_per_mm": [k - half, k + half],
            "status": "converged" if converged else "not_converged"}


def with_cycle_estimate(estimate, logs, scenario: Scenario, stop_reason):
    """(the estimate, its per-tick stiffness series in N/mm): on press and release the cycle estimate
    (the log's last row) in place of the RLS's ``estimate``, else the RLS's own."""
    if "cycle_stiffness" not in logs:
        return estimate, logs["stiffness"][:, 0] * 1e-3
    series = logs["cycle_stiffness"][:, 0] * 1e-3
    estimate = estimate | cycle_summary(float(series[-1]), float(logs["cycle_standard_error"][-1, 0]) * 1e-3, scenario)
    estimate["status"] = "stopped" if stop_reason is not None else estimate["status"]
    return estimate, series


def summarize(station: Station, logs, wall_time, stop_reason=None):
    """The result of a trial as a JSON-ready dict (stiffness in N/mm, lengths in mm)."""
    target = station.target
    x = logs["deformation"][:, 0]
    force = -(logs["tip_force"] @ station.squeeze_axis)
    s = station.scenario
    estimate = interval_summary(logs["time"], logs["stiffness"][:, 0], logs["stiffness_interval"], logs["press_phase"][:, 0],
                                force, x, s, stop_reason)
    rls_estimate = estimate["estimated_stiffness_n_per_mm"]
    estimate, series = with_cycle_estimate(estimate, logs, s, stop_reason)
    true_model = s.true_model()
    k_true = true_stiffness_n_per_mm(s, x)
    t_settle = x_settle = None
    if k_true is not None:
        t_settle, x_settle = settle(logs["time"], series, x, k_true)
    estimate = model_summary(s, x, force, estimate) | {
        "true_parameters": None if true_model is None else dict(true_model.parameters)}
    if "hunt_crossley_parameters" in logs:  # the online bank's last estimate, beside the fit at the end
        estimate["online_hunt_crossley_parameters"] = dict(zip(PARAMETERS["hunt_crossley"], logs["hunt_crossley_parameters"][-1].tolist()))
    k_est = estimate["estimated_stiffness_n_per_mm"]
    true_force = logs.get("true_contact_force")
    return {
        "object": None if target is None else target.name,
        "true_stiffness_n_per_mm": k_true,
        **estimate,
        "error_percent": None if k_true is None else 100.0 * (k_est - k_true) / k_true,
        "max_deformation_mm": float(np.max(x) * 1e3),
        "peak_true_force_n": None if true_force is None else float(np.max(true_force)),
        "settle_time_s": t_settle,
        "settle_deformation_mm": None if x_settle is None else x_settle * 1e3,
        "wall_time_s": wall_time,
        "depth_mm": s.depth_mm,
        "duration_s": s.duration_s,
        "rate_hz": s.rate_hz,
        "forgetting": s.forgetting,
        "max_force_n": s.max_force_n,
        "observer_gain": s.observer_gain_per_s,
        "compensation": s.compensation,
        "hand": s.hand,
        "seed": s.seed,
        "method": s.method,
        "protocol": s.press_protocol,
        "calibration": s.calibration,
        "estimator": "cycle" if "cycle_stiffness" in logs else "rls",
        "rls_estimate_n_per_mm": rls_estimate,
        **lateness_summary(logs, s.period),
    }


def true_stiffness_n_per_mm(scenario: Scenario, x):
    """The simulated object's quasi-static stiffness at the largest deformation of ``x`` (m), N/mm: the
    Table I (or given) K for the spring; None if no object is known."""
    target, model = scenario.target(), scenario.true_model()
    if target is None:
        return None
    if model.name == "spring":
        return target.stiffness_n_per_mm if not scenario.object_parameters else model["stiffness_n_per_m"] * 1e-3
    return quasi_static_stiffness(model, float(np.max(x))) * 1e-3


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
                         fit_offset=settings.deformation_resolution > 0)
    depth = float(np.max(x))
    if scenario.estimate_model == "spring" or not np.any(series.rows):
        return out
    chosen, report, reports = model_estimate(series, scenario.estimate_model, depth)
    k, (low, high) = report["quasi_static_stiffness_n_per_mm"], report["quasi_static_interval_n_per_mm"]
    status = estimate["status"]
    if status in ("converged", "not_converged"):
        status = "converged" if relative_half_width(k, low, high) <= scenario.precision_percent / 100.0 else "not_converged"
    out.update(estimated_stiffness_n_per_mm=k, stiffness_interval_n_per_mm=[low, high], status=status,
               estimate_model=chosen, parameters=report["parameters"], parameter_intervals=report["parameter_intervals"],
               known_at_deformation_mm=depth * 1e3,
               model_fits=reports if scenario.estimate_model == "auto" else None)
    return out


def lateness_summary(logs, period):
    """On hardware: ticks that ran more than half a period late, and the largest lateness, ms."""
    if "lateness" not in logs:
        return {}
    late = logs["lateness"][:, 0]
    return {"late_ticks": int(np.sum(late > 0.5 * period)),
            "max_lateness_ms": float(np.max(late, initial=0.0) * 1e3)}


def simulate(scenario: Scenario, log_path=None, meshcat=None, html_path=None, realtime=False):
    """Runs one simulated trial.

    Args:
        scenario: the trial.
        log_path: if given, the CSV run log is written there as the run goes (see ``run_station``).
        meshcat: a Meshcat to draw the run in (see ``visualization.start_meshcat``).
        html_path: if given (with ``meshcat``), a self-contained replay of the run is saved there.
        realtime: pace the simulation at wall-clock speed (to watch it live).

    Returns:
        (summary dict, logs dict, station).

    Raises:
        RunStopped: the run ended early (its ``summary`` is that of what was recorded).
    """
    start = time.perf_counter()
    station = make_diagram(scenario, meshcat=meshcat)
    simulator = make_simulator(station)
    if realtime:
        simulator.set_target_realtime_rate(1.0)
    if html_path is not None:
        meshcat.StartRecording(set_visualizations_while_recording=True)
    try:
        logs = run_station(station, simulator, log_path, monitors=[safety_monitor(station)], start=start)
    finally:
        if html_path is not None:
            meshcat.StopRecording()
            meshcat.PublishRecording()
            with open(html_path, "w") as f:
                f.write(meshcat.StaticHtml())
    return summarize(station, logs, time.perf_counter() - start), logs, station


class RunStopped(RuntimeError):
    """A run that ended before its end time for a reason it names (a safety limit, the log, a late
    control loop). ``summary`` is the summary of what it recorded, ``logs`` the logs."""

    summary = None
    logs = None


class SafetyStop(RunStopped):
    """A run stopped at a safety limit (force or deformation)."""


def run_station(station: Station, simulator: Simulator, log_path=None, monitors=(), start=None, stops=()):
    """Advances to the scenario's end, streaming the log (if asked) as it goes.

    The log's rows are appended while the run goes (at most 0.1 s of wall time behind), and the rest
    on any exit: the end, an error, Ctrl-C or a signal (``signals.stop_on_signals``).

    Args:
        monitors: functions of the root context run as each step ends (a safety check); one that
            raises stops the run.
        start: ``time.perf_counter()`` at the trial's start, for the summary of a stopped run.
        stops: more exception types that stop the run as a ``RunStopped`` does (a late loop).

    Returns:
        the logs dict.

    Raises:
        RunStopped: a monitor stopped the run or the log could not be written, with ``summary`` and
            ``logs`` of what was recorded.
    """
    context = simulator.get_context()
    start = time.perf_counter() if start is None else start
    writer = None if log_path is None else LogWriter(log_path, asdict(station.scenario), station.squeeze_axis)

    def monitor(root_context):
        for check in monitors:
            check(root_context)
        if writer is not None and writer.due():
            writer.write(station.logs(root_context))
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    stopped = None
    try:
        if simulator.get_target_realtime_rate() > 0:
            # A paced run's clock starts after the first tick, which does the start-up work (the
            # first commands, torque on): else the pacing would rush the next ticks to catch up.
            simulator.AdvanceTo(min(0.5 * station.scenario.period, station.scenario.end_time))
            simulator.ResetStatistics()
        simulator.AdvanceTo(station.scenario.end_time)
    except (RunStopped, LogError, *stops) as e:
        stopped = e if isinstance(e, RunStopped) else RunStopped(str(e))
    finally:
        logs = station.logs(context)
        if writer is not None:
            try:
                writer.write(logs, final=True)
            except LogError as e:
                stopped = stopped or RunStopped(str(e))
    if stopped is not None:
        stopped.logs, stopped.summary = logs, summarize(station, logs, time.perf_counter() - start, str(stopped))
        raise stopped from None
    return logs


def deformation_guard(scenario: Scenario):
    """A check of each fresh reading against the deformation limit (for ``HardwareFinger``'s guard):
    it stops the run before that tick's command is written."""
    q0, geometry = np.asarray(scenario.contact_configuration_rad, float), scenario.geometry()

    def guard(state, _torque):
        x_mm = deformation(state[:3], q0, geometry) * 1e3
        if x_mm > scenario.deformation_limit_mm:
            raise SafetyStop(f"deformation {x_mm:.2f} mm is beyond the limit of {scenario.deformation_limit_mm:g} mm")

    return guard


def safety_monitor(station: Station):
    """A check for ``run_station``'s monitors that stops the run (an error naming the limit) once the observed pressing
    force or the measured deformation goes past the scenario's limits. It sees the values of the
    tick before (it runs as a step ends, before the next reading); the hardware block's guard checks
    the deformation of each reading before the command is written."""
    scenario, n = station.scenario, station.squeeze_axis
    force_port = station.diagram.GetOutputPort("tip_force")
    deformation_port = station.diagram.GetOutputPort("deformation")

    period = scenario.period

    def monitor(context):
        ticks = context.get_time() / period
        if abs(ticks - round(ticks)) > 1e-6:  # between ticks (plant sub-steps) nothing it reads has changed
            return
        force = -float(n @ force_port.Eval(context))
        x_mm = deformation_port.Eval(context)[0] * 1e3
        if force > scenario.max_force_n:
            raise SafetyStop(f"observed force {force:.2f} N is beyond the limit of {scenario.max_force_n:g} N")
        if x_mm > scenario.deformation_limit_mm:
            raise SafetyStop(f"deformation {x_mm:.2f} mm is beyond the limit of {scenario.deformation_limit_mm:g} mm")

    return monitor


def encoder_resolution_mm(scenario: Scenario):
    """How well the contact origin is known from the start pose read through the encoders, mm: half a
    count (2π/4096 rad) per joint, combined through the fingertip's Jacobian along the squeeze axis."""
    from drake_leap.hardware.units import COUNTS_PER_REV
    from drake_leap.systems.finger_model import planar_jacobian, squeeze_axis

    q0 = np.asarray(scenario.contact_configuration_rad, float)
    lever = squeeze_axis(q0) @ planar_jacobian(q0, scenario.geometry())
    return 0.5 * (2 * np.pi / COUNTS_PER_REV) * float(np.linalg.norm(lever)) * 1e3


def run_on_hand(scenario: Scenario, config, log_path=None, realtime=True, bus_class=None):
    """The same squeeze and estimation on a hand (or the emulator) through Dynamixel motors.

    The contact configuration is the finger's measured pose at start-up (place it in contact first).
    Torque is off on every exit path: the bus is closed by a ``with``, on errors and Ctrl-C too.

    Args:
        scenario: the trial (its object or stiffness, if given, only to report an error against).
        config: a ``hardware.HardwareConfig``.
        log_path: the CSV run log, written whatever happens.
        realtime: pace the diagram at wall-clock speed; only the lock-step emulator (a /dev/pts/N
            port) may run unpaced.
        bus_class: the bus to use (default ``hardware.DynamixelBus``; the benchmark times one).

    Returns:
        (summary dict, logs dict, station).
    """
    from drake_leap.hardware import DynamixelBus, HardwareFinger, LateLoop

    if not realtime and not str(config.port).startswith("/dev/pts/"):
        # Unpaced, simulated time would run ahead of the wall clock: the press would be far too fast.
        raise ValueError(f"an unpaced run is for the lock-step emulator (a /dev/pts/N port) only, not {config.port}")
    start = time.perf_counter()
    with (bus_class or DynamixelBus)(config, rate_hz=scenario.rate_hz) as bus:
        state, _ = bus.read_state()
        scenario = replace(scenario, contact_configuration_rad=[float(q) for q in state[:3]], motor=config.motor)
        if scenario.deformation_resolution_mm == 0.0:
            scenario = replace(scenario, deformation_resolution_mm=encoder_resolution_mm(scenario))
        # The controller knows the motors' real limit: the current limit, not the URDF's stall torque.
        limit = config.current_limit_ma * 1e-3 * config.torque_constant_nm_per_a
        # Late by more than max_lateness_periods for 3 ticks in a row stops it: the motors' watchdog
        # (bus_watchdog_ms) should never be what notices a stalled loop.
        finger = HardwareFinger(bus, scenario.period, guard=deformation_guard(scenario),
                                max_lateness_s=config.max_lateness_periods * scenario.period if realtime else None)
        station = make_diagram(scenario, finger=finger, torque_limit=limit)
        simulator = make_simulator(station)
        if realtime:
            simulator.set_target_realtime_rate(1.0)
        logs = run_station(station, simulator, log_path, monitors=[safety_monitor(station)], start=start,
                           stops=(LateLoop,))
    return summarize(station, logs, time.perf_counter() - start), logs, station
