"""``drake-leap run --grasp pinch``: the pinch on a LEAP hand through its 16 motors (``hardware.hand``),
or on the emulated one (``drake-leap emulate --grasp pinch``), and what the hand's own
measurements make of it (``pinch.estimate``): the same closing plan and estimate as the simulated
pinch, the hardware block swapped in for the simulated one."""

import time
from dataclasses import fields

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

from drake_leap.hardware.hand import HandBus, HardwareHand
from drake_leap.pinch.estimate import hand_estimate
from drake_leap.pinch.grasp import closing_plan, grasp_from_scenario, logged, pinch_diagram, pinch_summary
from drake_leap.runlog import LogError, pinch_log_writer, pinch_logs
from drake_leap.scenario import Scenario
from drake_leap.systems.leap_hand import by_motor_id, make_hand_plant
from drake_leap.trials import check_unpaced_port, paced_run

# A bus reading 16 motors: the estimate holds at 100 Hz (docs/pinch.md), and LEAP users read the
# hand at 30-60 Hz with the adapter's default latency (a tick's read is checked against the rate).
PINCH_RATE_HZ = 100.0


def hand_logs(diagram, context, period):
    """The run's logs (``time``, ``state``, ``torque``, ``interval``: ``grasp.logged``), each row at
    the time of its reading: the loggers publish before a tick's read, so each row shows the reading
    a tick before (the first two rows, the start-up read and the first tick's, both at 0: the first
    is dropped)."""
    logs = {name: series[1:] for name, series in logged(diagram, context).items()}
    logs["time"] = logs["time"] - period
    return logs


def run_pinch_on_hand(scenario, config, realtime=True, log_path=None):
    """The pinch ``scenario`` asks for (``grasp_from_scenario``: the object's diameter, the press) on
    the hand ``config`` wires, at ``PINCH_RATE_HZ``; the summary (``pinch_summary``; the error only
    when the object is a named one) with the run's wall time. The motors first come slowly from
    where they are to the plan's first pose (``HandBus.move_to``). Torque goes off on every exit
    (``HandBus``'s ``with``); a fault, a late loop or Ctrl-C propagates in one line, the log (if
    ``log_path``) streamed as the run goes and kept to its last logged reading on every exit (a log
    that cannot be written then does not hide what stopped the run). ``realtime`` False: unpaced,
    for the lock-step emulator only (``trials.check_unpaced_port``)."""
    check_unpaced_port(realtime, config)
    start = time.perf_counter()
    target = scenario.target()
    grasp = grasp_from_scenario(scenario, target)
    period = 1.0 / PINCH_RATE_HZ
    plant = make_hand_plant(grasp.palm_pose())
    plan = closing_plan(plant, grasp)[0]
    writer = None if log_path is None else pinch_log_writer(log_path, scenario, by_motor_id(plant), "hardware")
    run = {}
    try:
        with HandBus(config, by_motor_id(plant), rate_hz=PINCH_RATE_HZ, check_read_time=realtime is not False) as bus:
            paced = paced_run(realtime, bus, config)
            bus.move_to(plan.value(0.0)[:, 0], period)
            drive_plan(grasp, HardwareHand(bus, period, max_command_age_s=1e-3 * config.max_command_age_ms if paced else None),
                       period, paced, writer, run)
    except BaseException:
        final_write(writer, run.get("logs"), quiet=True)
        raise
    logs = run["logs"]
    final_write(writer, logs)
    _, separation, estimate = hand_estimate(grasp, plant, logs, scenario.precision_percent / 100.0)
    return pinch_summary(target, grasp, estimate, logs["time"], separation, "hardware") | {
        "rate_hz": PINCH_RATE_HZ, "ticks": int(len(logs["time"])), "wall_time_s": time.perf_counter() - start,
        "peak_current_ma": float(np.max(np.abs(logs["torque"]))) * 1e3 / config.torque_constant_nm_per_a}


def drive_plan(grasp, hand, period, paced, writer, run):
    """The closing plan through the hardware block ``hand`` to the grasp's end, the log streamed as it
    goes; ``run["logs"]`` holds what was logged, also when it stops on an exception."""
    builder, _ = pinch_diagram(grasp, hand, period)
    diagram = builder.Build()
    simulator = Simulator(diagram)

    def stream(context):
        if writer is not None and writer.due():
            writer.write(hand_logs(diagram, context, period))
        return EventStatus.Succeeded()

    simulator.set_monitor(stream)
    end = grasp.end_s + hand.sensor_lag_ticks * period  # the loggers show the last reading a tick later
    try:
        if paced:
            simulator.set_target_realtime_rate(1.0)
            # The pacing's clock starts after the first tick, which does the start-up work (torque on).
            simulator.AdvanceTo(0.5 * period)
            simulator.ResetStatistics()
        simulator.AdvanceTo(end)
    finally:
        run["logs"] = hand_logs(diagram, simulator.get_context(), period)


def final_write(writer, logs, quiet=False):
    """The log's last rows; ``quiet``: a log that cannot be written is let go (an exception is on its
    way out, and says what stopped the run)."""
    if writer is None or logs is None:
        return
    try:
        writer.write(logs, final=True)
    except LogError:
        if not quiet:
            raise


def estimate_pinch_log(log, precision_percent=None):
    """``drake-leap estimate`` of a pinch's log (``runlog.read_log``'s, kind "pinch"): its scenario's
    grasp, the estimate from its readings alone; the summary (``pinch_summary``)."""
    values = {k: v for k, v in log.scenario.items() if k in {f.name for f in fields(Scenario)}}
    try:
        scenario = Scenario(**values)
        scenario.validate(require_object=False)
        grasp = grasp_from_scenario(scenario, scenario.target())
    except (TypeError, ValueError) as e:
        raise ValueError(f"log {log.path}, line 2: its scenario: {e}") from None
    plant = make_hand_plant(grasp.palm_pose())
    logs = pinch_logs(log, by_motor_id(plant))
    precision = (scenario.precision_percent if precision_percent is None else precision_percent) / 100.0
    _, separation, estimate = hand_estimate(grasp, plant, logs, precision)
    hand = "hardware" if log.scenario.get("recorded_on") == "hardware" else scenario.hand
    return pinch_summary(scenario.target(), grasp, estimate, logs["time"], separation, hand) | {"log": log.path}
