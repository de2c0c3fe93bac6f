"""The emulator's parity with simulation (``drake-leap bench --emulator-parity``): on a seeded realistic
hand, the calibrated pipeline simulated and through the lock-step emulator, side by side.

Both sides run the same procedure with the same settings: a free-space calibration with a reference
press (``calibration.calibrate``: simulated, or through the bus with the real SDK over a pty), then the
trial with that calibration (``trials.simulate`` or ``trials.run_on_hand``). The emulated hand's
physics is the simulated finger block itself, so whatever differs is the path's: what the host
reads, when, and through which conversions. The emulator runs in this process.
"""

import contextlib
import json
import os
import tempfile
from dataclasses import replace

import numpy as np

from drake_leap.analysis.realistic import REFERENCE_N_PER_MM
from drake_leap.calibration.routine import calibrate
from drake_leap.calibration.file import PER_JOINT, save_calibration
from drake_leap.scenario import Scenario, real_motor_scenario
from drake_leap.systems.spring_object import OBJECTS
from drake_leap.trials import RunStopped, run_on_hand, simulate

OBJECTS_DEFAULT = ("mango", "potato")
# The SDK waits 2 x LATENCY_TIMER + 2 ms for a reply (34 ms by default); in this process the
# emulator's thread, which steps the finger's physics before it replies, shares the interpreter with
# the SDK's busy polling. A reply that comes never waits for the timeout: a long one costs nothing.
PATIENT_LATENCY_MS = 1000


@contextlib.contextmanager
def patient_sdk(ms=PATIENT_LATENCY_MS):
    """The SDK's reply timeout raised to ``ms`` for the block (restored after)."""
    import dynamixel_sdk.port_handler as port_handler

    saved, port_handler.LATENCY_TIMER = port_handler.LATENCY_TIMER, ms
    try:
        yield
    finally:
        port_handler.LATENCY_TIMER = saved


def emulated_hand(scenario: Scenario, config, reference_n_per_mm=None):
    """A lock-step emulated hand (not started) holding ``scenario``'s object or, given a reference,
    in free space for the sweeps and then holding the reference."""
    from drake_leap.emulator.hand import make_emulated_hand

    return make_emulated_hand(scenario, config, free_space=reference_n_per_mm is not None,
                              then_reference_n_per_mm=reference_n_per_mm)[0]


@contextlib.contextmanager
def saved(calibration):
    """The calibration written to a temporary YAML: its path."""
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "calibration.yaml")
        save_calibration(calibration, path)
        yield path


def _summary(run, scenario, *args, **kwargs):
    """A trial's summary; for a run stopped at a limit, that of what it recorded (``stop_reason``)."""
    try:
        return run(scenario, *args, **kwargs)[0]
    except RunStopped as e:
        return e.summary


def hand_config(scenario: Scenario):
    """The default hardware config for the scenario's motor type, but with the host's current limit at
    the motors' own: simulation has no host limit (the default 350 mA, the Lite hand's safe value,
    clamps the 100 Hz loop's commands at the sweeps' turns, which the simulated motors take whole)."""
    from drake_leap.hardware import HardwareConfig
    from drake_leap.systems.hands import MOTOR_TYPES

    motor = MOTOR_TYPES[scenario.motor]
    return HardwareConfig(motor=scenario.motor, torque_constant_nm_per_a=motor.torque_constant,
                          current_limit_ma=float(motor.current_limit_ma))


def simulated_calibration(scenario: Scenario, reference_n_per_mm=REFERENCE_N_PER_MM):
    return calibrate(replace(scenario, object=None, stiffness_n_per_mm=None), reference_stiffness_n_per_mm=reference_n_per_mm)[0]


def emulated_calibration(scenario: Scenario, reference_n_per_mm=REFERENCE_N_PER_MM):
    config = hand_config(scenario)
    with patient_sdk(), emulated_hand(scenario, config, reference_n_per_mm) as emulator:
        config.port = emulator.port_path
        return calibrate(scenario, config=config, reference_stiffness_n_per_mm=reference_n_per_mm)[0]


def simulated_trial(scenario: Scenario, calibration):
    with saved(calibration) as path:
        return _summary(simulate, replace(scenario, calibration=path))


def emulated_trial(scenario: Scenario, calibration):
    config = hand_config(scenario)
    with patient_sdk(), emulated_hand(scenario, config) as emulator, saved(calibration) as path:
        config.port = emulator.port_path
        return _summary(run_on_hand, replace(scenario, calibration=path), config, realtime=False)


def calibration_difference(simulated, emulated):
    """Per field (the per-joint values, not their deviations, and the reference scale): the largest
    |emulated − simulated| over the joints, and the same relative to |simulated|."""
    out = {}
    for name in [f for f in PER_JOINT if not f.endswith("_sd")] + ["reference_scale"]:
        a, b = np.atleast_1d(getattr(simulated, name)), np.atleast_1d(getattr(emulated, name))
        with np.errstate(divide="ignore", invalid="ignore"):
            relative = np.where(a != 0, np.abs(b - a) / np.abs(a), np.where(b == a, 0.0, np.inf))
        out[name] = {"absolute": float(np.max(np.abs(b - a))), "relative": float(np.max(relative))}
    return out


# What a summary may differ in between the paths: the wall clock (the run's time, a hand's lateness),
# the calibration file's name, and simulation's truth ports (a hand has none).
NOT_COMPARED = ("wall_time_s", "paced", "late_ticks", "max_lateness_ms", "max_command_age_ms", "mean_tick_interval_ms", "worst_tick_interval_ms", "calibration",
                "peak_true_force_n")


def summary_difference(simulated, emulated, relative=1e-9):
    """The summary fields (beyond ``NOT_COMPARED``) whose values differ by more than ``relative`` (or,
    near zero, by more than that in their own unit: an error of 0.01 %)."""
    def same(a, b):
        if isinstance(a, str) and isinstance(b, str) and a.startswith("{") and b.startswith("{"):
            a, b = json.loads(a), json.loads(b)  # a model's parameters and intervals, as the summary encodes them
        if isinstance(a, dict) and isinstance(b, dict):
            return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
        if isinstance(a, (int, float, list)) and isinstance(b, (int, float, list)) and not isinstance(a, bool):
            a, b = np.asarray(a, float), np.asarray(b, float)
            return a.shape == b.shape and bool(np.allclose(a, b, rtol=relative, atol=relative, equal_nan=True))
        return a == b

    keys = sorted((simulated.keys() | emulated.keys()) - set(NOT_COMPARED))
    return [k for k in keys if not same(simulated.get(k), emulated.get(k))]


def parity_grid(seeds=(1, 2), objects=OBJECTS_DEFAULT, base: Scenario = None, reference_n_per_mm=REFERENCE_N_PER_MM):
    """For each seed, both calibrations; then each object's trial on both paths.

    Args:
        seeds: the realistic hands.
        objects: Table I objects.
        base: the settings of both sides (default: the real-motor loop, ``scenario.real_motor_scenario``,
            as ``bench --realistic``; ``scenario.hardware_scenario()`` for the hardware path's defaults).

    Returns:
        dict: rows (seed, object, both estimates in N/mm, their difference and errors in %, the stop
        reasons), per seed the calibrations' difference, and the worst |difference| in %.
    """
    unknown = [name for name in objects if name not in OBJECTS]
    if unknown:
        raise ValueError(f"unknown object {unknown[0]!r}: one of {', '.join(OBJECTS)}")
    base, rows, calibrations = base or real_motor_scenario(), [], {}
    if base.actuation_delay_ms is None:  # a hand tells no delay: both sides given the emulated hand's, one plant step
        base = base.with_changes(actuation_delay_ms=1e3 * base.plant_time_step_s)  # the loop left to the hand's
    for seed in seeds:
        hand = base.with_changes(hand="realistic", seed=seed, stiffness_n_per_mm=None, diameter_mm=None)
        sim, emu = simulated_calibration(hand, reference_n_per_mm), emulated_calibration(hand, reference_n_per_mm)
        calibrations[seed] = calibration_difference(sim, emu)
        for name in objects:
            scenario = replace(hand, object=name)
            a, b = simulated_trial(scenario, sim), emulated_trial(scenario, emu)
            ka, kb = a["estimated_stiffness_n_per_mm"], b["estimated_stiffness_n_per_mm"]
            rows.append({"seed": seed, "object": name, "simulated_n_per_mm": ka, "emulated_n_per_mm": kb,
                         "difference_percent": 100.0 * (kb - ka) / ka, "simulated_error_percent": a["error_percent"],
                         "emulated_error_percent": b["error_percent"], "summary_fields_differing": summary_difference(a, b),
                         "stop_reasons": [a["stop_reason"], b["stop_reason"]]})
    return {"rows": rows, "calibration_difference": calibrations, "seeds": list(seeds), "objects": list(objects),
            "depth_mm": base.depth_mm, "forgetting": base.forgetting, "rate_hz": base.with_changes(hand="realistic").rate_hz,
            "worst_difference_percent": float(max(abs(r["difference_percent"]) for r in rows))}


def parity_text(result):
    """The grid as text: a line per trial, a line per seed's calibrations."""
    lines = [f"emulated against simulated, calibrated realistic hand ({result['depth_mm']:g} mm, "
             f"λ {result['forgetting']:g}, {result['rate_hz']:g} Hz): K in N/mm"]
    for r in result["rows"]:
        stopped = "".join(f"; {side} stopped: {why}" for side, why in zip(("simulated", "emulated"), r["stop_reasons"]) if why)
        stopped += f"; summaries differ in {', '.join(r['summary_fields_differing'])}" if r["summary_fields_differing"] else ""
        lines.append(f"  seed {r['seed']:>2} {r['object']:<12} simulated {r['simulated_n_per_mm']:.5f} "
                     f"({r['simulated_error_percent']:+.2f} %)  emulated {r['emulated_n_per_mm']:.5f} "
                     f"({r['emulated_error_percent']:+.2f} %)  difference {r['difference_percent']:+.2e} %{stopped}")
    for seed, fields in result["calibration_difference"].items():
        worst = max(fields.items(), key=lambda item: item[1]["relative"])
        lines.append(f"  seed {seed:>2} calibrations: largest relative difference {worst[1]['relative']:.1e} ({worst[0]})")
    lines.append(f"  worst |difference| {result['worst_difference_percent']:.2e} % (target 0.5 %)")
    return "\n".join(lines)
