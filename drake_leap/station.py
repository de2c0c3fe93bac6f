"""The one factory: ``make_diagram(scenario)`` wires the whole diagram of docs/architecture.md.

The finger block is the one swappable part: ``make_diagram(scenario)`` builds the simulated finger,
``make_diagram(scenario, finger=block)`` wires any block with the same ports (the swap contract).
"""

import weakref
from dataclasses import dataclass, replace

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from drake_leap.calibration.file import gravity_in_hand, load_calibration
from drake_leap.calibration.interval import origin_fitted
from drake_leap.scenario import Scenario, stuck_friction_bound_nm
from drake_leap.press_release import add_cycle_estimates, estimates_by_cycle, governor_settings, stops_at_cycles
from drake_leap.systems.controller import make_controller
from drake_leap.systems.estimator import StiffnessEstimator
from drake_leap.systems.hunt_crossley_estimator import HuntCrossleyEstimator
from drake_leap.systems.kelvin_voigt_estimator import KelvinVoigtEstimator
from drake_leap.systems.finger_model import FingerGeometry, forward_kinematics, make_finger_plant, planar_jacobian, squeeze_axis
from drake_leap.systems.motor import RAD_PER_COUNT, VELOCITY_STEP
from drake_leap.systems.lifetime import release_python_systems
from drake_leap.systems.observer import MomentumObserver
from drake_leap.systems.press_governor import PressGovernor
from drake_leap.systems.simulated_finger import actuation_delay, make_simulated_finger, start_pose
from drake_leap.systems.spring_object import SpringObject
from drake_leap.systems.trajectory import PRESS_PORTS, make_squeeze_trajectory, press_pass_through

# The contract's outputs, then simulation's cheat ports (truth, for tests and reports only) and the
# hardware block's lateness of each tick.
FINGER_OUTPUTS = ("state", "torque_measured", "true_contact_force", "true_deformation", "lateness", "reading_interval")
ESTIMATOR_OUTPUTS = ("stiffness", "covariance", "deformation", "stiffness_standard_error", "stiffness_interval")


@dataclass
class Station:
    """The built diagram and the handles a user needs.

    ``diagram`` exports the finger block's ports (``state``, ``torque_measured`` and, in simulation,
    ``true_contact_force``, ``true_deformation``) and the estimation chain's (``external_torque``,
    ``tip_force``, ``stiffness`` in N/m, ``covariance``, ``deformation`` in m, ``stiffness_standard_error``
    and ``stiffness_interval`` in N/m, the governor's ``press_phase``). ``loggers`` maps the same
    names to VectorLogSinks sampled at the control rate.
    """

    scenario: Scenario
    target: SpringObject
    diagram: object
    finger: object
    loggers: dict
    calibration: object = None  # the calibration.file.Calibration the observer took, if any

    @property
    def squeeze_axis(self):
        """The squeeze axis in the finger plane of the hand frame (unit 2-vector)."""
        return squeeze_axis(self.scenario.contact_configuration_rad)

    def logs(self, context):
        """Time series recorded so far: {"time": (N,), name: (N, size)}, from the root context or the
        station diagram's own (when it sits inside a larger diagram). A run stopped mid-tick (an error,
        Ctrl-C) may have published some loggers one sample more: all are cut to the shortest."""
        found = {name: self._log(logger, context) for name, logger in self.loggers.items()}
        n = min(log.num_samples() for log in found.values())
        # A block that reads its sensors in the tick's unrestricted update (the hardware) shows each
        # reading to the loggers a tick late; shift what comes from it so that every row means what
        # it means in simulation: the state at the tick, the estimate of the tick before.
        lag = getattr(self.finger, "sensor_lag_ticks", 0)
        out = {"time": next(iter(found.values())).sample_times()[: n - lag]}
        for name, log in found.items():
            shift = lag if name in ("state", "torque_measured", "deformation", "reading_interval") else 0
            out[name] = log.data().T[shift: n - lag + shift]
        return out

    def _log(self, logger, context):
        """The logger's log in the station diagram's own context, or in the root context of a larger one."""
        try:
            return logger.GetLog(self.diagram.GetSubsystemContext(logger, context))
        except RuntimeError:  # not the station's context: the root of the diagram it sits in
            return logger.FindLog(context)


def make_diagram(scenario: Scenario, finger=None, press=None, meshcat=None, torque_limit=None, free_space=False) -> Station:
    """Builds the whole diagram for ``scenario``, in the manner of a hardware station.

    Args:
        scenario: the trial.
        finger: another finger block with the contract's ports (docs/architecture.md: ``actuation`` in,
            ``state`` and ``torque_measured`` out, no direct feedthrough from ``actuation``), e.g. the
            hardware block; None simulates the scenario's hand. A block may tell what it holds as
            ``target`` (a ``SpringObject``): the summary judges it against that, and nothing else.
        press: None, the scenario's trajectory; a system with its ports (``PRESS_PORTS``), or ``"input"``:
            the diagram's inputs of those names, for a command source of your own (``add_press``).
        meshcat: draw the simulated finger and the object there (pydrake Meshcat).
        torque_limit: the controller's saturation, N·m (default the URDF's effort limits).
        free_space: simulate the hand with nothing to press, the thumb out of the way (calibration).
    """
    simulated, truth = finger is None, scenario
    finger, scenario, target = finger_block(scenario, finger, meshcat is not None, free_space)
    X_WH, calibration = scenario.hand_pose(), scenario_calibration(scenario, simulated=simulated)
    plant = make_finger_plant(X_WH, mass_scales=None if calibration is None else calibration.mass_scale)
    geometry = FingerGeometry.from_plant(plant)
    q0 = np.asarray(scenario.contact_configuration_rad, float)
    h = scenario.period

    builder = DiagramBuilder()
    finger = builder.AddSystem(finger)
    scenario = with_actuation_delay(scenario, finger)
    trajectory = add_press(builder, press, scenario, q0, geometry)
    controller = builder.AddSystem(make_controller(
        plant, kp=scenario.kp, kd=scenario.kd, compensation=scenario.compensation, period=h, delay=1e-3 * scenario.actuation_delay_ms,
        effort=geometry.effort if torque_limit is None else np.minimum(geometry.effort, torque_limit)))
    observer = builder.AddNamedSystem("momentum_observer", MomentumObserver(
        plant, gain=scenario.observer_gain_per_s, period=h,
        torque_model=torque_model(scenario, calibration), actuation_delay=1e-3 * scenario.actuation_delay_ms,
        squeeze_axis=squeeze_axis(q0), stuck_friction_bound=stuck_friction_bound_nm(scenario)))
    estimator = builder.AddNamedSystem("stiffness_estimator", StiffnessEstimator(
        contact_configuration=q0, geometry=geometry, settings=scenario.estimator_settings()))
    checkpointed = stops_at_cycles(scenario, calibration, press is None)
    governor = builder.AddNamedSystem("press_governor", PressGovernor(
        contact_configuration=q0, squeeze_axis=squeeze_axis(q0), settings=governor_settings(scenario, checkpointed), period=h))

    if meshcat is not None and target is not None and finger.HasOutputPort("query_object"):
        draw(builder, finger, meshcat, target, truth.hand_pose(), truth.contact_configuration_rad, geometry)
    state = finger.GetOutputPort("state")
    connect_loop(builder, finger, controller, observer, estimator)

    extra, watched = add_cycle_estimates(builder, scenario, geometry, state, observer, trajectory, governor, calibration,
                                         checkpointed)
    connect_governor(builder, governor, trajectory, controller, state, observer, watched or estimator)
    loggers = export_and_log(builder, finger, observer, estimator, governor, h, extra)
    connect_reading_interval(builder, finger)
    for model, estimator_class in (("hunt_crossley", HuntCrossleyEstimator), ("kelvin_voigt", KelvinVoigtEstimator)):
        if scenario.estimate_model in (model, "auto"):
            loggers |= add_online_estimator(builder, estimator_class, f"{model}_parameters", scenario, geometry, state, observer)
    diagram = builder.Build()
    diagram.set_name("stiffness_perception")
    station = Station(scenario, target, diagram, finger, loggers, calibration)
    # The diagram lives as long as the station (or whoever holds the diagram itself), then is freed.
    weakref.finalize(station, release_python_systems, diagram)
    return station


def finger_block(scenario: Scenario, finger, drawable, free_space):
    """(the finger block, the scenario as the chain knows it, what the block holds): the scenario's
    simulated hand and object, or a swapped block, checked against the contract, and its own ``target``."""
    simulated = finger is None
    scenario.validate(require_object=simulated and not free_space)
    if not simulated:
        check_contract(finger)
        return finger, scenario, getattr(finger, "target", None)
    target = None if free_space else scenario.target()
    return (*simulated_block(scenario, target, drawable), target)


def add_press(builder, press, scenario: Scenario, q0, geometry):
    """The press source in the builder (``make_diagram``'s ``press``): its system, whose output ports
    are named as ``PRESS_PORTS`` (``desired_squeeze_speed`` only needed by the press and release's
    estimator); ``"input"`` exports them as the diagram's inputs through a pass-through. The press
    governor's force limit applies to any of them."""
    if press is None:
        return builder.AddSystem(make_squeeze_trajectory(
            contact_configuration=q0, depth=scenario.depth_mm * 1e-3, duration=scenario.duration_s, hold=scenario.hold_s,
            geometry=geometry, knot_period=scenario.period, protocol=scenario.press_protocol, cycles=scenario.press_cycles))
    if isinstance(press, str):
        if press != "input":
            raise ValueError(f"press must be None, a system or 'input', got {press!r}")
        source = builder.AddSystem(press_pass_through(len(q0)))
        for name in PRESS_PORTS:
            builder.ExportInput(source.GetInputPort(name), name)
        return source
    for name in PRESS_PORTS[: 3 if estimates_by_cycle(scenario) else 2]:
        if not press.HasOutputPort(name):
            raise ValueError(f"the press system {press.get_name()} has no output port '{name}' (make_diagram's press)")
    return builder.AddSystem(press)


def check_contract(finger):
    """Refuses, in one line, a finger block that does not have the contract's ports, or that feeds
    ``actuation`` straight through to ``state`` or ``torque_measured`` (docs/architecture.md: each
    command acts from the next instant; a feedthrough closes an algebraic loop through the controller)."""
    name = finger.get_name() or type(finger).__name__
    for kind, port, has in (("input", "actuation", finger.HasInputPort), ("output", "state", finger.HasOutputPort),
                            ("output", "torque_measured", finger.HasOutputPort)):
        if not has(port):
            raise ValueError(f"the finger block {name} has no {kind} port '{port}' (the swap contract, docs/architecture.md)")
    u = finger.GetInputPort("actuation").get_index()
    for port in ("state", "torque_measured"):
        if finger.HasDirectFeedthrough(u, finger.GetOutputPort(port).get_index()):
            raise ValueError(f"the finger block {name} feeds 'actuation' straight through to '{port}': the contract's "
                             "blocks act on a command from the next instant (hold it in discrete state, as a motor does)")


def connect_loop(builder, finger, controller, observer, estimator):
    """The paper's loop: the finger's ports to the controller, observer and estimator, and back."""
    state, torque = finger.GetOutputPort("state"), finger.GetOutputPort("torque_measured")
    builder.Connect(state, controller.GetInputPort("state"))
    builder.Connect(controller.GetOutputPort("actuation"), finger.GetInputPort("actuation"))
    builder.Connect(state, observer.GetInputPort("state"))
    builder.Connect(torque, observer.GetInputPort("torque_measured"))
    builder.Connect(observer.GetOutputPort("external_torque"), controller.GetInputPort("external_torque"))
    builder.Connect(state, estimator.GetInputPort("state"))
    builder.Connect(observer.GetOutputPort("tip_force"), estimator.GetInputPort("tip_force"))


def connect_reading_interval(builder, finger):
    """A finger block that measures the time between its readings (the hardware) feeds it to every
    block that integrates over a tick (``reading_interval`` inputs); otherwise they take the period."""
    if finger.HasOutputPort("reading_interval"):
        for system in builder.GetSystems():
            if system.HasInputPort("reading_interval") and not builder.IsConnectedOrExported(system.GetInputPort("reading_interval")):
                builder.Connect(finger.GetOutputPort("reading_interval"), system.GetInputPort("reading_interval"))


def with_actuation_delay(scenario: Scenario, finger):
    """The scenario with its actuation delay resolved: the finger block's own unless it gives one (so
    that the log records the delay the observer took, for offline replay)."""
    if scenario.actuation_delay_ms is not None:
        return scenario
    return replace(scenario, actuation_delay_ms=1e3 * actuation_delay(finger))


def draw(builder, finger, meshcat, target, X_WH, q0, geometry):
    """Adds Meshcat drawing of the simulated finger and the squeezed object."""
    from drake_leap.visualization import add_visualization

    add_visualization(builder, finger, meshcat, diameter=target.diameter_mm * 1e-3,
                      p_WContact=X_WH @ np.append(forward_kinematics(q0, geometry), 0.0),
                      squeeze_axis_W=X_WH.rotation() @ np.append(squeeze_axis(q0), 0.0))


def simulated_finger(scenario: Scenario, target: SpringObject, drawable=False):
    """The scenario's simulated finger block: its hand holding its object (``drawable``: for Meshcat);
    with ``target`` None, in free space."""
    if target is None:  # nothing to press, the thumb out of the way
        contact = {"stiffness": 0.0, "diameter": None}
    else:
        model = scenario.true_model()
        contact = {"stiffness": model["stiffness_n_per_m"] if model.name == "spring" else target.stiffness,
                   "diameter": target.diameter_mm * 1e-3, "retardation_time": target.retardation_time_s, "object_model": model}
    finger, _ = make_simulated_finger(X_WH=scenario.hand_pose(), contact_configuration=scenario.contact_configuration_rad,
                                      period=scenario.period, time_step=scenario.plant_time_step_s,
                                      hand=scenario.hand_parameters(), drawable=drawable, **contact)
    return finger


def simulated_block(scenario: Scenario, target: SpringObject, drawable=False):
    """The simulated finger block, and the scenario as the estimation chain knows it: with the contact
    pose read from the block at start-up (through a realistic hand's encoders), as
    ``trials.run_on_hand`` reads a hand's. The block itself holds the object where the scenario says."""
    finger = simulated_finger(scenario, target, drawable=drawable)
    known = replace(scenario, contact_configuration_rad=start_pose(finger))
    # The chain knows the hand by name only (real motors read through encoders), never its drawn truth.
    if scenario.hand != "ideal" and scenario.deformation_resolution_mm == 0.0:
        known = replace(known, deformation_resolution_mm=encoder_resolution_mm(known))  # the interval allows for it
    return finger, known


def encoder_resolution_mm(scenario: Scenario):
    """How well the contact origin is known from the start pose read through the encoders, mm: half a
    count (2π/4096 rad) per joint, combined through the fingertip's Jacobian along the squeeze axis."""
    q0 = np.asarray(scenario.contact_configuration_rad, float)
    lever = squeeze_axis(q0) @ planar_jacobian(q0, scenario.geometry())
    return 0.5 * RAD_PER_COUNT * float(np.linalg.norm(lever)) * 1e3


def torque_model(scenario: Scenario, calibration):
    """The calibration's torque model (None without one) as the scenario's hand reads its joints: through
    encoders (real motors), a joint one velocity step from rest counts as stuck."""
    if calibration is None:
        return None
    # Half a step above one, so that one step counts however its conversion rounded.
    return calibration.torque_model(still_speed=1.5 * VELOCITY_STEP if origin_fitted(scenario) else 0.0)


def scenario_calibration(scenario: Scenario, simulated):
    """The scenario's calibration (None without one, or for the paper's method), checked against the
    simulated hand's label (a real hand has no label to check), the motor type, the palm pose and the fit."""
    if scenario.calibration is None or scenario.method != "project":
        return None
    calibration = load_calibration(scenario.calibration)
    calibration.check_for(scenario.hand_label if simulated else None, scenario.motor, gravity_in_hand(scenario),
                          origin_fitted(scenario))
    return calibration


def connect_governor(builder, governor, trajectory, controller, state, observer, estimator):
    """The press governor between the trajectory and the controller, with what it watches (the RLS, or
    on real motors stopping at the precision the cycle checkpoint: ``estimator``)."""
    builder.Connect(trajectory.GetOutputPort("desired_state"), governor.GetInputPort("planned_state"))
    builder.Connect(trajectory.GetOutputPort("desired_acceleration"), governor.GetInputPort("planned_acceleration"))
    builder.Connect(state, governor.GetInputPort("state"))
    builder.Connect(observer.GetOutputPort("tip_force"), governor.GetInputPort("tip_force"))
    for name in ("stiffness", "stiffness_interval"):
        builder.Connect(estimator.GetOutputPort(name), governor.GetInputPort(name))
    builder.Connect(governor.GetOutputPort("desired_state"), controller.GetInputPort("desired_state"))
    builder.Connect(governor.GetOutputPort("desired_acceleration"), controller.GetInputPort("desired_acceleration"))


def add_online_estimator(builder, estimator_class, name, scenario, geometry, state, observer):
    """An online object-model estimator (the Hunt–Crossley bank, the Kelvin–Voigt RLS) beside the
    linear one, its output ``name`` exported and logged; returns {name: VectorLogSink}."""
    estimator = builder.AddNamedSystem(name.replace("_parameters", "_estimator"), estimator_class(
        contact_configuration=scenario.contact_configuration_rad, geometry=geometry, settings=scenario.estimator_settings()))
    builder.Connect(state, estimator.GetInputPort("state"))
    builder.Connect(observer.GetOutputPort("tip_force"), estimator.GetInputPort("tip_force"))
    port = estimator.GetOutputPort(name)
    builder.ExportOutput(port, name)
    return {name: LogVectorOutput(port, builder, scenario.period)}


def export_and_log(builder, finger, observer, estimator, governor, period, extra=None):
    """Exports the finger's, observer's, estimator's and governor's outputs (and ``extra``: {name:
    port}) under their names and logs each at the control rate; returns {name: VectorLogSink}."""
    outputs = {name: finger.GetOutputPort(name) for name in FINGER_OUTPUTS if finger.HasOutputPort(name)}
    outputs |= {name: observer.GetOutputPort(name) for name in ("external_torque", "tip_force")}
    outputs |= {name: estimator.GetOutputPort(name) for name in ESTIMATOR_OUTPUTS}
    outputs["press_phase"] = governor.GetOutputPort("press_phase")
    outputs |= extra or {}
    loggers = {}
    for name, port in outputs.items():
        builder.ExportOutput(port, name)
        loggers[name] = LogVectorOutput(port, builder, period)
    return loggers


def make_simulator(station: Station) -> Simulator:
    """A simulator for the station (a plain ``Simulator(station.diagram)`` is the same: the simulated
    motors latch their first command at Initialize). The diagram is discrete throughout (the
    controller's PID integral too, ``controller.make_controller``), so nothing is integrated."""
    return Simulator(station.diagram)
