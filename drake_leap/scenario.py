"""The scenario (what to press, how, with which gains) and the one factory that wires the diagram.

The finger block is the one swappable part: ``make_diagram(scenario)`` builds the simulated finger,
``make_diagram(scenario, finger=block)`` wires any block with the same ports (DESIGN.md's contract).
"""

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Optional

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import LogVectorOutput

from drake_leap.controller import check_gains, make_controller
from drake_leap.estimator import EstimatorSettings, StiffnessEstimator, check_forgetting, deformation
from drake_leap.finger import (
    FingerGeometry, forward_kinematics, hand_pose, make_finger_plant, make_simulated_finger, prime_hold, squeeze_axis,
)
from drake_leap.runlog import append_rows, log_table, start_log
from drake_leap.observer import MomentumObserver, check_observer_gain
from drake_leap.spring_object import SpringObject, lookup_object
from drake_leap.trajectory import check_reachable, make_squeeze_trajectory

DEFAULT_DIAMETER_MM = 50.0
SETTLE_TOLERANCE = 0.02


@dataclass
class Scenario:
    """One squeeze-and-estimate trial. Lengths in mm and stiffness in N/mm, as the paper reports them.

    Attributes:
        object: a Table I object (lemon, mango, orange, potato, tomato, sponge_ball).
        stiffness_n_per_mm: a custom object's stiffness; overrides ``object`` (reported as "custom").
        diameter_mm: a custom object's diameter (default 50 mm).
        depth_mm: commanded deformation, mm.
        duration_s: time of the cubic press, s; then held for ``hold_s``.
        rate_hz: control, observer and estimator rate, Hz.
        forgetting: RLS forgetting factor λ, in (0, 1].
        observer_gain: K_O, 1/s, below 2·rate; None is half the rate (K_O·h = 0.5: 25 1/s at 50 Hz).
        kp, kd: gains of the feedback-linearised loop, 1/s² and 1/s.
        compensation: subtract the observed external torque in the controller (eq. 9).
        contact_configuration_rad: joint angles at first contact; their sum is held during the press.
        hand_rpy_deg: palm orientation in the world; None presses straight down along gravity.
        plant_time_step_s: the simulated plant's discrete step, s.
        max_force_n: on a real hand, the run stops if the observed pressing force exceeds this, N.
        max_deformation_mm: ... or the measured deformation exceeds this (None: depth + 2 mm), mm.
    """

    object: Optional[str] = "mango"
    stiffness_n_per_mm: Optional[float] = None
    diameter_mm: Optional[float] = None
    depth_mm: float = 5.0
    duration_s: float = 4.0
    hold_s: float = 1.0
    rate_hz: float = 50.0
    forgetting: float = 0.5
    observer_gain: Optional[float] = None
    kp: float = 900.0
    kd: float = 60.0
    compensation: bool = True
    contact_configuration_rad: list[float] = field(default_factory=lambda: [0.4, 0.5, 0.4])
    hand_rpy_deg: Optional[list[float]] = None  # (Drake 1.51 cannot fill Optional[List[float]])
    plant_time_step_s: float = 2e-3
    max_force_n: float = 2.0
    max_deformation_mm: Optional[float] = None

    @property
    def period(self):
        return 1.0 / self.rate_hz

    @property
    def observer_gain_per_s(self):
        return 0.5 * self.rate_hz if self.observer_gain is None else self.observer_gain

    @property
    def deformation_limit_mm(self):
        return self.depth_mm + 2.0 if self.max_deformation_mm is None else self.max_deformation_mm

    @property
    def end_time(self):
        return self.duration_s + self.hold_s

    def target(self) -> Optional[SpringObject]:
        """The object pressed (its name, true stiffness and diameter); None if neither is given (on a
        real hand the object may be unknown)."""
        if self.stiffness_n_per_mm is not None:
            k = self.stiffness_n_per_mm
            if not (isinstance(k, (int, float)) and math.isfinite(k) and k > 0):
                raise ValueError(f"stiffness must be a positive number of N/mm, got {k}")
            return SpringObject("custom", float(k), self.diameter_mm or DEFAULT_DIAMETER_MM)
        if self.object is None:
            return None
        obj = lookup_object(self.object)
        return SpringObject(obj.name, obj.stiffness_n_per_mm, self.diameter_mm or obj.diameter_mm, obj.paper_estimate_n_per_mm)

    def validate(self, require_object=True):
        """Raises ValueError naming the first bad value; returns the target (None if not required and
        not given)."""
        def positive(name, value):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive, got {value:g}")

        target = self.target()
        if target is None and require_object:
            raise ValueError("give an object or a stiffness")
        positive("rate", self.rate_hz)
        positive("duration", self.duration_s)
        positive("depth", self.depth_mm)
        positive("plant time step", self.plant_time_step_s)
        positive("force limit", self.max_force_n)
        positive("deformation limit", self.deformation_limit_mm)
        if not (math.isfinite(self.hold_s) and self.hold_s >= 0):
            raise ValueError(f"hold must be zero or positive, got {self.hold_s:g}")
        check_forgetting(self.forgetting)
        check_observer_gain(self.observer_gain_per_s, self.period)
        check_gains(self.kp, self.kd, self.period)
        if target is not None:
            positive("diameter", target.diameter_mm)
        if target is not None and self.depth_mm >= target.diameter_mm:
            raise ValueError(f"depth {self.depth_mm:g} mm is not less than the object's diameter {target.diameter_mm:g} mm")
        if len(self.contact_configuration_rad) != 3:
            raise ValueError("contact configuration needs 3 joint angles")
        check_reachable(self.contact_configuration_rad, self.depth_mm * 1e-3, self.geometry())
        return target

    def estimator_settings(self):
        return EstimatorSettings(self.forgetting, self.observer_gain_per_s, self.period)

    def hand_pose(self):
        return hand_pose(squeeze_axis(self.contact_configuration_rad), self.hand_rpy_deg)

    def geometry(self):
        return FingerGeometry.from_plant(make_finger_plant(self.hand_pose()))


def hardware_scenario(**overrides) -> Scenario:
    """The hardware path's defaults: an 8 mm press and λ = 0.95, with the object unknown.

    Why: the start pose, read through 4096-count encoders, puts the contact origin up to ~0.1 mm off,
    which biases K by about that over the deformation; velocity and current resolution add noise. On
    the emulated hand (real resolution), at the paper's 5 mm and λ = 0.5 the six objects came within
    0.86-1.73 %; at 8 mm and λ = 0.95 within 0.70 % (worst lemon). 8 mm is within the paper's own
    experiment (10 mm). The paper's settings stay one option away (--depth 5 --forgetting 0.5).
    """
    return replace(Scenario(object=None, depth_mm=8.0, forgetting=0.95), **overrides)


def load_scenario(filename, defaults: Scenario = None) -> Scenario:
    """A scenario from a YAML file (Drake's typed loader; missing keys keep ``defaults``)."""
    try:
        return yaml_load_typed(schema=Scenario, filename=str(filename), defaults=defaults or Scenario())
    except OSError as e:
        raise ValueError(f"scenario file {filename}: {e.strerror}") from None
    except (RuntimeError, ValueError, TypeError) as e:
        raise ValueError(f"scenario file {filename}: {str(e).splitlines()[0]}") from None


@dataclass
class Station:
    """The built diagram and the handles a user needs.

    ``diagram`` exports the finger block's ports (``state``, ``torque_measured`` and, in simulation,
    ``true_contact_force``, ``true_deformation``) and the estimation chain's (``external_torque``,
    ``tip_force``, ``stiffness`` in N/m, ``covariance``, ``deformation`` in m). ``loggers`` maps the same
    names to VectorLogSinks sampled at the control rate.
    """

    scenario: Scenario
    target: SpringObject
    diagram: object
    finger: object
    loggers: dict

    @property
    def squeeze_axis(self):
        """The squeeze axis in the finger plane of the hand frame (unit 2-vector)."""
        return squeeze_axis(self.scenario.contact_configuration_rad)

    def prime_controller(self, context):
        """Latches the controller's first command into the simulated motors' hold (``finger.prime_hold``)."""
        prime_hold(self.finger, context)

    def logs(self, context):
        """Time series recorded so far: {"time": (N,), name: (N, size)}. A run stopped mid-tick (an
        error, Ctrl-C) may have published some loggers one sample more: all are cut to the shortest."""
        found = {name: logger.FindLog(context) for name, logger in self.loggers.items()}
        n = min(log.num_samples() for log in found.values())
        # A block that reads its sensors in the tick's unrestricted update (the hardware) shows each
        # reading to the loggers a tick late; shift what comes from it so that every row means what
        # it means in simulation: the state at the tick, the estimate of the tick before.
        lag = getattr(self.finger, "sensor_lag_ticks", 0)
        out = {"time": next(iter(found.values())).sample_times()[: n - lag]}
        for name, log in found.items():
            shift = lag if name in ("state", "torque_measured", "deformation") else 0
            out[name] = log.data().T[shift: n - lag + shift]
        return out


def make_diagram(scenario: Scenario, finger=None, meshcat=None, torque_limit=None) -> Station:
    """Builds the whole diagram for ``scenario``.

    Args:
        scenario: the trial.
        finger: another finger block with the contract's ports (hardware); None simulates it.
        meshcat: draw the simulated finger and the object there (pydrake Meshcat).
        torque_limit: the controller's saturation, N·m (default the URDF's effort limits).
    """
    target = scenario.validate(require_object=finger is None)
    X_WH = scenario.hand_pose()
    plant = make_finger_plant(X_WH)
    geometry = FingerGeometry.from_plant(plant)
    q0 = np.asarray(scenario.contact_configuration_rad, float)
    h = scenario.period

    builder = DiagramBuilder()
    if finger is None:
        finger, _ = make_simulated_finger(
            X_WH=X_WH, contact_configuration=q0, stiffness=target.stiffness,
            diameter=target.diameter_mm * 1e-3, period=h, time_step=scenario.plant_time_step_s,
        )
    finger = builder.AddSystem(finger)
    trajectory = builder.AddSystem(
        make_squeeze_trajectory(contact_configuration=q0, depth=scenario.depth_mm * 1e-3, duration=scenario.duration_s,
                                hold=scenario.hold_s, geometry=geometry, knot_period=h)
    )
    controller = builder.AddSystem(
        make_controller(plant, kp=scenario.kp, kd=scenario.kd, compensation=scenario.compensation,
                        effort=geometry.effort if torque_limit is None else np.minimum(geometry.effort, torque_limit), period=h)
    )
    observer = builder.AddNamedSystem("momentum_observer", MomentumObserver(plant, gain=scenario.observer_gain_per_s, period=h))
    estimator = builder.AddNamedSystem(
        "stiffness_estimator",
        StiffnessEstimator(contact_configuration=q0, geometry=geometry, settings=scenario.estimator_settings()),
    )

    if meshcat is not None and finger.HasOutputPort("query_object"):
        from drake_leap.visualization import add_visualization

        tip_H = forward_kinematics(q0, geometry)
        add_visualization(builder, finger, meshcat, diameter=target.diameter_mm * 1e-3,
                          p_WContact=X_WH @ np.append(tip_H, 0.0),
                          squeeze_axis_W=X_WH.rotation() @ np.append(squeeze_axis(q0), 0.0))
    state, torque = finger.GetOutputPort("state"), finger.GetOutputPort("torque_measured")
    builder.Connect(trajectory.GetOutputPort("desired_state"), controller.GetInputPort("desired_state"))
    builder.Connect(trajectory.GetOutputPort("desired_acceleration"), controller.GetInputPort("desired_acceleration"))
    builder.Connect(state, controller.GetInputPort("state"))
    builder.Connect(controller.GetOutputPort("actuation"), finger.GetInputPort("actuation"))
    builder.Connect(state, observer.GetInputPort("state"))
    builder.Connect(torque, observer.GetInputPort("torque_measured"))
    builder.Connect(observer.GetOutputPort("external_torque"), controller.GetInputPort("external_torque"))
    builder.Connect(state, estimator.GetInputPort("state"))
    builder.Connect(observer.GetOutputPort("tip_force"), estimator.GetInputPort("tip_force"))

    outputs = {"state": state, "torque_measured": torque}
    for name in ("true_contact_force", "true_deformation"):
        if finger.HasOutputPort(name):
            outputs[name] = finger.GetOutputPort(name)
    for name in ("external_torque", "tip_force"):
        outputs[name] = observer.GetOutputPort(name)
    for name in ("stiffness", "covariance", "deformation"):
        outputs[name] = estimator.GetOutputPort(name)
    loggers = {}
    for name, port in outputs.items():
        builder.ExportOutput(port, name)
        loggers[name] = LogVectorOutput(port, builder, h)
    diagram = builder.Build()
    diagram.set_name("stiffness_perception")
    return Station(scenario, target, diagram, finger, loggers)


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


def summarize(station: Station, logs, wall_time):
    """The result of a trial as a JSON-ready dict (stiffness in N/mm, lengths in mm)."""
    target = station.target
    k_true = None if target is None else target.stiffness_n_per_mm
    k_est = float(logs["stiffness"][-1, 0]) * 1e-3  # the estimate in the log's last row
    x = logs["deformation"][:, 0]
    t_settle = x_settle = None
    if k_true is not None:
        t_settle, x_settle = settle(logs["time"], logs["stiffness"][:, 0] * 1e-3, x, k_true)
    s = station.scenario
    return {
        "object": None if target is None else target.name,
        "true_stiffness_n_per_mm": k_true,
        "estimated_stiffness_n_per_mm": k_est,
        "error_percent": None if k_true is None else 100.0 * (k_est - k_true) / k_true,
        "max_deformation_mm": float(np.max(x) * 1e3),
        "settle_time_s": t_settle,
        "settle_deformation_mm": None if x_settle is None else x_settle * 1e3,
        "wall_time_s": wall_time,
        "depth_mm": s.depth_mm,
        "duration_s": s.duration_s,
        "rate_hz": s.rate_hz,
        "forgetting": s.forgetting,
        "observer_gain": s.observer_gain_per_s,
        "compensation": s.compensation,
    }


def make_simulator(station: Station) -> Simulator:
    """A simulator for the station, its controller primed. Explicit Euler: the only continuous state is the
    InverseDynamicsController's PID integral, unused (Ki = 0), so error control would only cost time."""
    simulator = Simulator(station.diagram)
    ResetIntegratorFromFlags(simulator, "explicit_euler", station.scenario.period)
    station.prime_controller(simulator.get_mutable_context())
    return simulator


def simulate(scenario: Scenario, log_path=None, meshcat=None, html_path=None, realtime=False):
    """Runs one simulated trial.

    Args:
        scenario: the trial.
        log_path: if given, the CSV run log is written there, also when the run stops on an error or
            Ctrl-C (with what was recorded up to then).
        meshcat: a Meshcat to draw the run in (see ``visualization.start_meshcat``).
        html_path: if given (with ``meshcat``), a self-contained replay of the run is saved there.
        realtime: pace the simulation at wall-clock speed (to watch it live).

    Returns:
        (summary dict, logs dict, station).
    """
    start = time.perf_counter()
    station = make_diagram(scenario, meshcat=meshcat)
    simulator = make_simulator(station)
    if realtime:
        simulator.set_target_realtime_rate(1.0)
    if html_path is not None:
        meshcat.StartRecording(set_visualizations_while_recording=True)
    try:
        logs = run_station(station, simulator, log_path)
    finally:
        if html_path is not None:
            meshcat.StopRecording()
            meshcat.PublishRecording()
            with open(html_path, "w") as f:
                f.write(meshcat.StaticHtml())
    return summarize(station, logs, time.perf_counter() - start), logs, station


def run_station(station: Station, simulator: Simulator, log_path=None):
    """Advances to the scenario's end; the log is written (if asked) whatever happens on the way.

    Returns:
        the logs dict.
    """
    context = simulator.get_context()
    if log_path is not None:
        start_log(log_path, asdict(station.scenario))
    try:
        simulator.AdvanceTo(station.scenario.end_time)
    finally:
        logs = station.logs(context)
        if log_path is not None:
            append_rows(log_path, log_table(logs, station.squeeze_axis))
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
    """A Simulator monitor that stops the run (an error naming the limit) once the observed pressing
    force or the measured deformation goes past the scenario's limits. It sees the values of the
    tick before (it runs as a step ends, before the next reading); the hardware block's guard checks
    the deformation of each reading before the command is written."""
    scenario, n = station.scenario, station.squeeze_axis
    force_port = station.diagram.GetOutputPort("tip_force")
    deformation_port = station.diagram.GetOutputPort("deformation")

    def monitor(context):
        force = -float(n @ force_port.Eval(context))
        x_mm = deformation_port.Eval(context)[0] * 1e3
        if force > scenario.max_force_n:
            raise SafetyStop(f"observed force {force:.2f} N is beyond the limit of {scenario.max_force_n:g} N")
        if x_mm > scenario.deformation_limit_mm:
            raise SafetyStop(f"deformation {x_mm:.2f} mm is beyond the limit of {scenario.deformation_limit_mm:g} mm")
        return EventStatus.Succeeded()

    return monitor


class SafetyStop(RuntimeError):
    """A run stopped at a safety limit (force or deformation)."""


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
    from drake_leap.hardware import DynamixelBus, HardwareFinger

    if not realtime and not str(config.port).startswith("/dev/pts/"):
        # Unpaced, simulated time would run ahead of the wall clock: the press would be far too fast.
        raise ValueError(f"an unpaced run is for the lock-step emulator (a /dev/pts/N port) only, not {config.port}")
    start = time.perf_counter()
    with (bus_class or DynamixelBus)(config) as bus:
        state, _ = bus.read_state()
        scenario = replace(scenario, contact_configuration_rad=[float(q) for q in state[:3]])
        # The controller knows the motors' real limit: the current limit, not the URDF's stall torque.
        limit = config.current_limit_ma * 1e-3 * config.torque_constant_nm_per_a
        finger = HardwareFinger(bus, scenario.period, guard=deformation_guard(scenario))
        station = make_diagram(scenario, finger=finger, torque_limit=limit)
        simulator = make_simulator(station)
        simulator.set_monitor(safety_monitor(station))
        if realtime:
            simulator.set_target_realtime_rate(1.0)
        logs = run_station(station, simulator, log_path)
    return summarize(station, logs, time.perf_counter() - start), logs, station
