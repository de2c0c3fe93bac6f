"""The pinch grasp, simulated: the hand closes its index and thumb on a free object, a hand that placed
it lets go, and the pads alone hold it (docs/pinch.md). Each joint is held by its motor's position
loop (``systems.pinch_grasp``); the index and thumb follow a closing plan of goal angles, the
pinch block's ``position_command``, whether the block is simulated or the hardware's. What is measured is the grasp itself:
whether the object stays, how it slid, the forces at both pads.
"""

import time
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import ContactResults
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from drake_leap.pinch.estimate import NUMBERED, PRECISION, hand_estimate
from drake_leap.runlog import pinch_log_writer
from drake_leap.systems.leap_hand import FINGERS, by_motor_id, make_hand_plant, pinch_pose, position_indices

from drake_leap.systems.pinch_grasp import SlipMeter, make_pinch_hand
from drake_leap.systems.spring_object import RETARDATION_TIME_S
from drake_leap.visualization import add_grasp_visualization, recorded_to

FRICTION = 0.8  # μ of a fruit's skin on the pads' plastic, about (an assumption: docs/pinch.md)
DENSITY = {"sponge_ball": 100.0}  # kg/m³, by object; any other is a fruit's, about water's
WATER = 1000.0
# The pinch's logs, by logger: the block's contract, a hand's measured tick lengths, the simulation's truth.
LOGS = {"object_state": "object_log", "state": "state_log", "torque": "torque_log", "interval": "interval_log"}


@dataclass(frozen=True)
class Grasp:
    """A pinch grasp's settings (SI units).

    Attributes:
        stiffness: the object's stiffness between the pads, N/m.
        diameter: its diameter, m.
        density: its density, kg/m³ (a fruit's is about water's), for its mass.
        friction: μ of the object against the pads.
        squeeze: how far the plan closes the pads beyond the object's surface, m: the grip.
        gap: how far apart from its surface the pads start, m.
        close_s, release_s: the closing's end, when the placing hand lets go, s.
        press_depth, press_s: after a settle, the index presses this much further (m) at a constant
            speed over ``press_s`` and comes back as fast (a press and a release), then holds.
        palm_rpy_deg: the palm's orientation (default facing down: the squeeze axis is about
            horizontal, so friction carries the weight).
        joint_stiffness: each joint's position loop, N·m/rad (its damping critical on the rotor's
            reflected inertia).
        retardation_time: the object's damping over its stiffness, s (SAP's relaxation time).
        time_step: the plant's discrete step, s; the joints are logged, and observed, at every step
            (the loops' torque changes at each).
    """

    stiffness: float = 79.0
    diameter: float = 0.036
    density: float = 1000.0
    friction: float = FRICTION
    squeeze: float = 0.012
    gap: float = 0.004
    close_s: float = 0.5
    release_s: float = 0.7
    press_depth: float = 0.004
    press_s: float = 1.0
    palm_rpy_deg: tuple = (0.0, 0.0, 0.0)
    joint_stiffness: float = 10.0
    retardation_time: float = RETARDATION_TIME_S
    time_step: float = 2e-3

    SETTLE_S = 0.3  # after release, before the press

    @property
    def press_start_s(self):
        return self.release_s + self.SETTLE_S

    @property
    def end_s(self):
        return self.press_start_s + 2 * self.press_s + 0.2

    @property
    def mass(self):
        return self.density * np.pi / 6.0 * self.diameter ** 3

    def palm_pose(self):
        return RigidTransform(RollPitchYaw(np.radians(self.palm_rpy_deg)), [0.0, 0.0, 0.3])


def closing_plan(plant, grasp: Grasp):
    """(the joints' goal angles against time, rad, by motor ID (16), the object's start centre): the
    index and thumb from ``gap`` outside the object's surface to ``squeeze`` inside it by
    ``close_s``, held; then the index's press and release. Constant speeds between the knots (a
    first-order hold)."""
    _, q_open, centre = pinch_pose(plant, grasp.diameter, grasp.gap)
    _, q_grip, _ = pinch_pose(plant, grasp.diameter, -grasp.squeeze)
    _, q_pressed, _ = pinch_pose(plant, grasp.diameter, -grasp.squeeze - grasp.press_depth)
    thumb = position_indices(plant, FINGERS["thumb"])
    q_open[thumb] -= 0.05  # the thumb starts a little open too: both close on the object
    q_pressed[thumb] = q_grip[thumb]  # the thumb holds still; only the index presses
    t = grasp.press_start_s
    times = [0.0, grasp.close_s, t, t + grasp.press_s, t + 2 * grasp.press_s, grasp.end_s]
    knots = by_motor_id(plant) @ np.column_stack([q_open, q_grip, q_grip, q_pressed, q_grip, q_grip])
    return PiecewisePolynomial.FirstOrderHold(times, knots), centre


def simulated_pinch_hand(grasp: Grasp, torque_limits=None):
    """The simulated pinch block for ``grasp`` (``systems.pinch_grasp``), each motor's torque within
    ``torque_limits`` (N·m by motor ID; None: none): (block, plant, centre, plan)."""
    X_WH = grasp.palm_pose()
    control = make_hand_plant(X_WH)
    plan, centre = closing_plan(control, grasp)
    start = by_motor_id(control).T @ plan.value(0.0)[:, 0]
    block, plant = make_pinch_hand(X_WH=X_WH, start_configuration=start, stiffness=grasp.stiffness, diameter=grasp.diameter,
                                   mass=grasp.mass, friction=grasp.friction, centre=centre, release_s=grasp.release_s,
                                   retardation_time=grasp.retardation_time, time_step=grasp.time_step,
                                   joint_stiffness=grasp.joint_stiffness, torque_limits=torque_limits)
    return block, plant, centre, plan


def pinch_diagram(grasp: Grasp, hand, period):
    """The closing plan driving a pinch block ``hand`` (simulated or the hardware's: the contract's
    ports), its ``state``, ``torque_measured`` and (a hand's) ``reading_interval`` logged every
    ``period``; (builder, the block as added)."""
    builder = DiagramBuilder()
    hand = builder.AddNamedSystem("pinch_hand", hand)
    plan = builder.AddNamedSystem("closing_plan", TrajectorySource(closing_plan(make_hand_plant(grasp.palm_pose()), grasp)[0]))
    builder.Connect(plan.get_output_port(), hand.GetInputPort("position_command"))
    ports = {"state": "state", "torque": "torque_measured", "interval": "reading_interval"}
    for name, port in ports.items():
        if hand.HasOutputPort(port):  # a hand's block measures its ticks' lengths; the simulated one has none
            log = builder.AddNamedSystem(LOGS[name], VectorLogSink(hand.GetOutputPort(port).size(), publish_period=period))
            builder.Connect(hand.GetOutputPort(port), log.get_input_port())
    return builder, hand


def grasp_diagram(grasp: Grasp, meshcat=None):
    """The simulated pinch block driven by the closing plan, logged, its truth too (the object's
    state, Drake's slip), drawn in ``meshcat`` (the hand, the object and the contact forces) if
    given; (diagram, plant, centre)."""
    block, plant, centre, _ = simulated_pinch_hand(grasp)
    builder, hand = pinch_diagram(grasp, block, grasp.time_step)
    port = hand.GetOutputPort("object_state")
    log = builder.AddNamedSystem(LOGS["object_state"], VectorLogSink(port.size(), publish_period=grasp.time_step))
    builder.Connect(port, log.get_input_port())
    meter = builder.AddNamedSystem("slip_meter", SlipMeter(grasp.release_s))
    builder.Connect(hand.GetOutputPort("contact_results"), meter.get_input_port())
    if meshcat is not None:
        add_grasp_visualization(builder, hand, meshcat, centre)
    return builder.Build(), plant, centre


def logged(diagram, context):
    """Every pinch log the diagram has (``LOGS``), by name, and their ``time``: one row per tick (a
    tick's length as a vector, the rest as arrays of rows)."""
    logs = {}
    for name, logger in LOGS.items():
        if diagram.HasSubsystemNamed(logger):
            log = diagram.GetSubsystemByName(logger).FindLog(context)
            logs["time"], logs[name] = log.sample_times(), log.data().T
    if "interval" in logs:
        logs["interval"] = logs["interval"][:, 0]
    return logs


def pad_forces(plant, results: ContactResults):
    """The object's contact forces on it at each pad, N (world), by pad link name."""
    forces = {}
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        a, b = plant.get_body(info.bodyA_index()).name(), plant.get_body(info.bodyB_index()).name()
        force = np.asarray(info.contact_force())  # on B, from A
        if b == "object":
            forces[a] = forces.get(a, 0.0) + force
        elif a == "object":
            forces[b] = forces.get(b, 0.0) - force
    return forces


def still_held(grasp: Grasp, moved, forces):
    """Drake's truth of a grasp: the object ``moved`` (m) less than its radius since release, and
    both pads touch it (``forces``: ``pad_forces``)."""
    return bool(moved < 0.5 * grasp.diameter and {"fingertip", "thumb_fingertip"} <= set(forces))


def grasp_from_scenario(scenario, target, check=False):
    """The pinch a scenario (``grasp: pinch``) asks for, of ``target`` (``Scenario.target``): its
    stiffness, diameter and damping, the object's density (``DENSITY``), ``friction_coefficient``
    (None: ``FRICTION``), the press ``depth_mm`` deep over ``duration_s`` (None: the grasp's own), the
    plant stepping at ``plant_time_step_s``. On a hand ``target`` may be None: the grasp then needs
    only the object's ``diameter_mm`` (what a simulation would hold keeps ``Grasp``'s defaults).
    ``check``: refuse (ValueError, one line) an object the pinch cannot close on."""
    duration = scenario.__dict__["duration_s"]  # as given: None is the pinch's own, not the planar finger's
    if target is None and scenario.diameter_mm is None:
        raise ValueError("the pinch closes on the object's diameter: give --diameter MM (or --object NAME)")
    held = {} if target is None else {"stiffness": target.stiffness, "density": DENSITY.get(target.name, WATER),
                                      "retardation_time": target.retardation_time_s}
    grasp = Grasp(diameter=(scenario.diameter_mm if target is None else target.diameter_mm) * 1e-3, **held,
                  friction=FRICTION if scenario.friction_coefficient is None else scenario.friction_coefficient,
                  press_depth=scenario.depth_mm * 1e-3, press_s=Grasp.press_s if duration is None else duration,
                  time_step=scenario.plant_time_step_s)
    if check:
        closing_plan(make_hand_plant(grasp.palm_pose()), grasp)
    return grasp


def run_grasp(grasp: Grasp, meshcat=None):
    """Simulates the grasp and its press; returns Drake's truth of how it ended: the object's drop and
    how far it moved from release to the end (m), how far its contacts slid after release (m:
    ``SlipMeter``; Drake's friction creeps some micrometres a second while it sticks), the pads' force on it
    at the end (N, by pad link), whether it is still held, and the logs (``time``, hand ``state``
    [q, v], joint ``torque``, ``object_state``)."""
    diagram, plant, centre = grasp_diagram(grasp, meshcat)
    simulator = Simulator(diagram)
    hand = diagram.GetSubsystemByName("pinch_hand")
    context = simulator.get_mutable_context()
    hand_context = hand.GetMyContextFromRoot(context)
    simulator.AdvanceTo(grasp.release_s)
    at_release = hand.GetOutputPort("object_state").Eval(hand_context)[4:7].copy()
    simulator.AdvanceTo(grasp.end_s)
    moved = hand.GetOutputPort("object_state").Eval(hand_context)[4:7] - at_release
    forces = pad_forces(plant, hand.GetOutputPort("contact_results").Eval(hand_context))
    logs = logged(diagram, context)
    slid = diagram.GetSubsystemByName("slip_meter").slid(context)
    return {"drop_m": float(-moved[2]), "moved_m": float(np.linalg.norm(moved)), "start_centre": centre, "slid_m": slid,
            "pad_forces_n": forces,
            "held": still_held(grasp, np.linalg.norm(moved), forces),
            "logs": logs}


def pinch_trial(grasp: Grasp, meshcat=None, precision=PRECISION):
    """One pinch, all of it: the grasp (``run_grasp``, Drake's truth), and what the hand's own
    measurements make of it: the squeeze and the pads' separation per tick and the ``estimate``: the
    stiffness with its interval and status (``pinch_stiffness``) if the object stayed, else
    ``measured_outcome``'s ``stopped`` with its reason."""
    result = run_grasp(grasp, meshcat)
    force, separation, estimate = hand_estimate(grasp, make_hand_plant(grasp.palm_pose()), result["logs"], precision)
    return result | {"squeeze_n": force[0], "separation_m": separation, "estimate": estimate}


def simulate_pinch(scenario, meshcat=None, html_path=None, log_path=None):
    """``drake-leap simulate --grasp pinch``: the scenario's pinch (``grasp_from_scenario``), its
    summary as ``summary.summarize``'s in the keys they share (stiffness in N/mm; the truth only to
    judge it): the estimate, its 95 % interval and status, and the grasp's truth beside it; its log
    (the hand's readings, ``runlog.PINCH_HEADER``) written to ``log_path`` if given."""
    start = time.perf_counter()
    target = scenario.target()
    grasp = grasp_from_scenario(scenario, target)
    plant = make_hand_plant(grasp.palm_pose())
    writer = None if log_path is None else pinch_log_writer(log_path, scenario, by_motor_id(plant), "simulation")
    with recorded_to(meshcat, html_path):
        trial = pinch_trial(grasp, meshcat, scenario.precision_percent / 100.0)
    if writer is not None:
        writer.write(trial["logs"], final=True)
    return pinch_summary(target, grasp, trial["estimate"], trial["logs"]["time"], trial["separation_m"], "ideal") | {
        "truth_held": trial["held"], "truth_moved_mm": 1e3 * trial["moved_m"], "truth_slid_mm": 1e3 * trial["slid_m"],
        "wall_time_s": time.perf_counter() - start}


def pinch_summary(target, grasp: Grasp, estimate, t, separation, hand):
    """A pinch's summary in ``summary.summarize``'s keys where they share them (stiffness in N/mm):
    the estimate, its 95 % interval and status, and the error against ``target``'s stiffness when one
    is known (None on a hand holding an unknown object)."""
    k = estimate["stiffness_n_per_m"]
    numbered = estimate["status"] in NUMBERED
    true = None if target is None else target.stiffness_n_per_mm
    return {"object": None if target is None else target.name, "grasp": "pinch", "hand": hand,
            "friction_coefficient": grasp.friction if hand != "hardware" else None, "true_stiffness_n_per_mm": true,
            "estimated_stiffness_n_per_mm": 1e-3 * k if numbered else None,
            "stiffness_interval_n_per_mm": [None if b is None else 1e-3 * b for b in estimate["interval_n_per_m"]],
            "half_width_percent": estimate["half_width_percent"], "status": estimate["status"],
            "error_percent": 100.0 * (1e-3 * k / true - 1.0) if numbered and true is not None else None,
            "stiffness_lower_bound_n_per_mm": (1e-3 * estimate["interval_n_per_m"][0]
                                               if estimate["status"] == "stiffer_than_measurable" else None),
            "note": estimate.get("note"), "stop_reason": estimate.get("stop_reason"),
            "deepest_deformation_mm": 1e3 * pads_approach(grasp, t, separation)}


def pads_approach(grasp: Grasp, t, separation):
    """How far the pads came together in the press, m, from where they were when it began."""
    pressing = t >= grasp.press_start_s
    return float(np.interp(grasp.press_start_s, t, separation) - separation[pressing].min()) if pressing.any() else 0.0


def pinch_line(r):
    """``simulate_pinch``'s result in one line, the estimate in the words of its status."""
    if r["estimated_stiffness_n_per_mm"] is None:
        said = f"{r['status']}: {r['stop_reason'] or r['note']}"
    else:
        low, high = r["stiffness_interval_n_per_mm"]
        verb = "K =" if r["status"] == "converged" else "K ≈"
        said = (f"{r['status']}, {verb} {r['estimated_stiffness_n_per_mm']:.5f} N/mm (95 % interval [{low:.5f}, {high:.5f}], "
                f"±{r['half_width_percent']:.1f} %)")
        if r["error_percent"] is not None:
            said += f"; true {r['true_stiffness_n_per_mm']:g}, error {r['error_percent']:+.2f} %"
    held = f"pinch, μ {r['friction_coefficient']:g}" if r["friction_coefficient"] is not None else "pinch, on the hand"
    line = f"{r['object'] or 'the object'} ({held}): {said}; pads' approach {r['deepest_deformation_mm']:.2f} mm"
    if "truth_held" in r:
        line += "; Drake's truth: " + (f"held, {r['truth_moved_mm']:.1f} mm from where it was let go" if r["truth_held"] else "it fell")
    return f"{line}; {r['wall_time_s']:.2f} s wall"
