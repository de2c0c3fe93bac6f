"""The station's press-and-release part (``station.make_diagram`` calls it): the cycle estimator
beside the RLS and, stopping at the precision on real motors, its cycle checkpoint, wired to the
observer, the trajectory and the press governor; and the governor's settings that go with them."""

import functools
from dataclasses import replace

import numpy as np

from drake_leap.calibration.interval import estimate_at_cycle, origin_fitted
from drake_leap.scenario import Scenario
from drake_leap.systems.cycle_checkpoint import CycleCheckpoint
from drake_leap.systems.cycle_estimator import CycleEstimator
from drake_leap.systems.trajectory import cycle_end_times

# The cycle estimator learns where the protocol's speed is above this fraction of the press's peak
# (1.5 depth / duration): the joints slide there; near the ends of a move they stick.
CYCLE_GATE = 0.5


def estimates_by_cycle(scenario: Scenario):
    """Whether the diagram's estimate is the cycle estimator's (the project's method on press and release)."""
    return scenario.press_protocol in ("press_release", "rising") and scenario.method == "project"


def free_space_offset(calibration, scenario: Scenario):
    """What to subtract from the scenario's cycle estimate, N/m: the calibration's free-space stiffness
    if it was measured on this press (``Calibration.free_space_applies``), else 0."""
    if calibration is None or not calibration.free_space_applies(scenario):
        return 0.0
    return calibration.free_space_stiffness_n_per_m


def cycle_outputs(cycle):
    """The cycle estimator's outputs the station exports and logs, by their names there."""
    return {name: cycle.GetOutputPort(port) for name, port in (
        ("cycle_stiffness", "stiffness"), ("cycle_standard_error", "stiffness_standard_error"),
        ("cycle_bias_bound", "stiffness_bias_bound"), ("cycle_sample", "learnt_sample"))}


def add_cycle_estimator(builder, scenario, geometry, state, observer, trajectory, governor, calibration=None):
    """The press-and-release estimator, wired (less ``calibration``'s free-space stiffness); returns it."""
    cycle = builder.AddNamedSystem("cycle_estimator", CycleEstimator(
        contact_configuration=scenario.contact_configuration_rad, geometry=geometry, settings=scenario.estimator_settings(),
        min_speed=CYCLE_GATE * 1.5 * scenario.depth_mm * 1e-3 / scenario.duration_s,
        stiffness_offset=free_space_offset(calibration, scenario), fit_origin=origin_fitted(scenario)))
    builder.Connect(state, cycle.GetInputPort("state"))
    builder.Connect(observer.GetOutputPort("pressing_force"), cycle.GetInputPort("pressing_force"))
    builder.Connect(observer.GetOutputPort("pressing_force_bound"), cycle.GetInputPort("pressing_force_bound"))
    builder.Connect(trajectory.GetOutputPort("desired_squeeze_speed"), cycle.GetInputPort("desired_squeeze_speed"))
    builder.Connect(governor.GetOutputPort("press_phase"), cycle.GetInputPort("press_phase"))
    return cycle


def add_cycle_estimates(builder, scenario, geometry, state, observer, trajectory, governor, calibration, checkpointed):
    """On press and release, the cycle estimator and (``checkpointed``: ``stops_at_cycles``) its
    checkpoint: (their outputs to export and log, the checkpoint or None)."""
    if not estimates_by_cycle(scenario):
        return {}, None
    cycle = add_cycle_estimator(builder, scenario, geometry, state, observer, trajectory, governor, calibration)
    if not checkpointed:
        return cycle_outputs(cycle), None
    checkpoint = add_checkpoint(builder, scenario, calibration, cycle)
    return cycle_outputs(cycle) | {"checkpoint_stiffness": checkpoint.GetOutputPort("stiffness"),
                                   "checkpoint_interval": checkpoint.GetOutputPort("stiffness_interval")}, checkpoint


def governor_settings(scenario, checkpointed):
    """The scenario's press governor settings, but on press and release without a cycle checkpoint
    (``checkpointed``: ``stops_at_cycles``) no precision stop: the RLS's interval there is not the estimate's."""
    settings = scenario.governor_settings()
    if estimates_by_cycle(scenario) and not checkpointed:
        settings = replace(settings, precision=None)
    return settings


def stops_at_cycles(scenario, calibration, own_press):
    """Whether the press ends at the precision on real motors, through the cycle checkpoint: on press and
    release, on the scenario's own press (``own_press``), with a calibration made on this press that
    recorded its cycles (``Calibration.at_cycle``)."""
    return (estimates_by_cycle(scenario) and own_press and scenario.stop_at_precision and calibration is not None
            and calibration.free_space_applies(scenario)
            and any(calibration.at_cycle(c) is not None for c in range(1, len(calibration.reference_by_cycle) + 1)))


def add_checkpoint(builder, scenario, calibration, cycle):
    """The cycle checkpoint on the cycle estimator's samples, with the calibration's records of its
    presses' cycles; returns it."""
    ends = cycle_end_times(scenario.press_protocol, scenario.duration_s, scenario.hold_s, scenario.press_cycles)
    checkpoint = builder.AddNamedSystem("cycle_checkpoint", CycleCheckpoint(
        end_times=ends, capacity=int(np.ceil(scenario.end_time / scenario.period)) + 2, period=scenario.period,
        estimate_at=functools.partial(estimate_at_cycle, scenario=scenario, calibration=calibration)))
    builder.Connect(cycle.GetOutputPort("learnt_sample"), checkpoint.GetInputPort("learnt_sample"))
    return checkpoint
