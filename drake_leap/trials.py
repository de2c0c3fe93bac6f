"""Running trials: one simulated squeeze (``simulate``) or one on Dynamixel motors (``run_on_hand``),
with the run log written whatever happens and the safety limits (the summary is ``summary``'s)."""

import os
import time
from dataclasses import asdict, replace

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

from drake_leap.runlog import LogError, LogWriter
from drake_leap.scenario import XL330_COULOMB_FRICTION_NM, Scenario
from drake_leap.station import Station, encoder_resolution_mm, make_diagram, make_simulator
from drake_leap.summary import summarize
from drake_leap.systems.estimator import deformation
from drake_leap.visualization import recorded_to


def simulate(scenario: Scenario, log_path=None, meshcat=None, html_path=None, realtime=False, free_space=False,
             finger=None, overwrite=False):
    """Runs one simulated trial (``free_space``: with nothing to press, see ``station.make_diagram``).

    Args:
        scenario: the trial.
        finger: a finger block of your own with the contract's ports (``station.make_diagram``), in
            place of the scenario's simulated hand; judged only against the ``target`` it tells.
        log_path: if given, the CSV run log is written there as the run goes (see ``run_station``).
        meshcat: a Meshcat to draw the run in (see ``visualization.start_meshcat``).
        html_path: if given (with ``meshcat``), a self-contained replay of the run is saved there.
        realtime: pace the simulation at wall-clock speed (to watch it live).
        overwrite: replace an existing log; without it one is refused (ValueError), as the command line does.

    Returns:
        (summary dict, logs dict, station).

    Raises:
        RunStopped: the run ended early (its ``summary`` is that of what was recorded).
    """
    check_log_path(log_path, overwrite)
    start = time.perf_counter()
    station = make_diagram(scenario, finger=finger, meshcat=meshcat, free_space=free_space)
    simulator = make_simulator(station)
    if realtime:
        simulator.set_target_realtime_rate(1.0)
    with recorded_to(meshcat, html_path):
        logs = run_station(station, simulator, log_path, monitors=[safety_monitor(station)], start=start)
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
    # A block that reads in the tick's unrestricted update (a hand) shows the loggers its reading at
    # the end a tick later: run that tick too, so that its log has the rows a simulated one has.
    end = station.scenario.end_time + getattr(station.finger, "sensor_lag_ticks", 0) * station.scenario.period
    try:
        if simulator.get_target_realtime_rate() > 0:
            # A paced run's clock starts after the first tick, which does the start-up work (the
            # first commands, torque on): else the pacing would rush the next ticks to catch up.
            simulator.AdvanceTo(min(0.5 * station.scenario.period, end))
            simulator.ResetStatistics()
        simulator.AdvanceTo(end)
    except (RunStopped, LogError, *stops) as e:
        stopped = e if isinstance(e, RunStopped) else RunStopped(str(e))
    except Exception as e:  # a fault (a motor, the bus): raised as it is, with the summary of what was recorded
        e.summary = recorded_summary(station, station.logs(context), start, str(e))
        raise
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


def recorded_summary(station: Station, logs, start, reason):
    """The summary of what a run recorded before a fault ended it; None if too little was recorded."""
    try:
        return summarize(station, logs, time.perf_counter() - start, reason)
    except Exception:  # nothing to summarize (the fault came before the first tick was logged)
        return None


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


def check_log_path(log_path, overwrite):
    """Refuses, before any work, a log over an existing file without ``overwrite``, and over anything
    but a regular file (a link, a device, a folder) at all."""
    if log_path is None:
        return
    if os.path.islink(log_path) or (os.path.exists(log_path) and not os.path.isfile(log_path)):
        raise ValueError(f"the log {log_path} exists and is not a regular file: refusing to replace it")
    if os.path.exists(log_path) and not overwrite:
        raise ValueError(f"the log {log_path} exists: give overwrite=True (--overwrite) to replace it")


def check_hand_calibration(scenario: Scenario):
    """Refuses, before the bus is opened, a calibration of a simulated hand for a hand on a bus: its
    friction and gains are another hand's."""
    if scenario.calibration is None or scenario.method != "project":
        return
    from drake_leap.calibration.file import load_calibration

    label = load_calibration(scenario.calibration).hand or ""
    if label.startswith("simulated"):
        raise ValueError(f"--calibration {scenario.calibration} is of a {label}, not of the hand on the bus: "
                         "calibrate this hand (drake-leap calibrate --port ...)")


def check_unpaced_port(realtime, config):
    """Refuses (ValueError, one line) an unpaced run (``realtime`` False) on anything but a /dev/pts/N
    port: unpaced, simulated time would run ahead of the wall clock, and a press be far too fast."""
    if realtime is False and not str(config.port).startswith("/dev/pts/"):
        raise ValueError(f"an unpaced run is for the lock-step emulator (a /dev/pts/N port) only, not {config.port}")


def paced_run(realtime, bus, config):
    """Whether the run on the open ``bus`` keeps to the wall clock (``realtime`` None: as the bus says);
    refuses an unpaced run against the emulator in real time, whose physics would be left behind."""
    if realtime is False and bus.paced:
        raise ValueError(f"an unpaced run is for the lock-step emulator only: the emulator on {config.port} runs in real time")
    return bus.paced if realtime is None else realtime


def run_on_hand(scenario: Scenario, config, log_path=None, realtime=True, bus_class=None, overwrite=False):
    """The same squeeze and estimation on a hand (or the emulator) through Dynamixel motors.

    The contact configuration is the finger's measured pose at start-up (place it in contact first).
    Torque is off on every exit path: the bus is closed by a ``with``, on errors and Ctrl-C too.

    Args:
        scenario: the trial (its object or stiffness, if given, only to report an error against).
        config: a ``hardware.HardwareConfig``.
        log_path: the CSV run log, written whatever happens.
        realtime: pace the diagram at wall-clock speed; only the lock-step emulator (a /dev/pts/N
            port) may run unpaced. None: unpaced if the port is the lock-step emulator (it says so).
        bus_class: the bus to use (default ``hardware.DynamixelBus``; the benchmark times one).
        overwrite: replace an existing log (``check_log_path``).

    Returns:
        (summary dict, logs dict, station).
    """
    from drake_leap.hardware import DynamixelBus, HardwareFinger, LateLoop

    check_unpaced_port(realtime, config)
    check_log_path(log_path, overwrite)
    check_hand_calibration(scenario)
    start = time.perf_counter()
    with (bus_class or DynamixelBus)(config, rate_hz=scenario.rate_hz, check_read_time=True) as bus:
        state, _ = bus.read_state()
        realtime = paced_run(realtime, bus, config)
        scenario = replace(scenario, contact_configuration_rad=[float(q) for q in state[:3]], motor=config.motor)
        if scenario.deformation_resolution_mm == 0.0:
            scenario = replace(scenario, deformation_resolution_mm=encoder_resolution_mm(scenario))
        if scenario.joint_friction_bound_nm is None:  # real gearboxes, whatever the scenario's hand
            scenario = replace(scenario, joint_friction_bound_nm=XL330_COULOMB_FRICTION_NM)
        # The controller knows the motors' real limit: the current limit, not the URDF's stall torque.
        limit = config.current_limit_ma * 1e-3 * config.torque_constant_nm_per_a
        # A late tick is absorbed (the observer integrates over the time it really took); a command held
        # longer than max_command_age_ms stops it: the motors' watchdog should never be what notices.
        finger = HardwareFinger(bus, scenario.period, guard=deformation_guard(scenario),
                                max_command_age_s=1e-3 * config.max_command_age_ms if realtime else None)
        finger.target = scenario.target()  # what the user says the hand holds, only to report an error against
        station = make_diagram(scenario, finger=finger, torque_limit=limit)
        simulator = make_simulator(station)
        if realtime:
            simulator.set_target_realtime_rate(1.0)
        logs = run_station(station, simulator, log_path, monitors=[safety_monitor(station)], start=start,
                           stops=(LateLoop,))
    return summarize(station, logs, time.perf_counter() - start), logs, station
