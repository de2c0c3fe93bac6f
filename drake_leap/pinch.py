"""The pinch grasp, simulated: the hand closes its index and thumb on a free object, a hand that placed
it lets go, and the pads alone hold it (docs/pinch.md). Each joint is held by its own position loop
(Drake's JointStiffnessController, gravity compensated, on the hand-only plant), as the LEAP hand's
motors hold theirs; the index and thumb follow a closing plan. What is measured is the grasp itself:
whether the object stays, how it slid, the forces at both pads.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import ContactResults
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import JointStiffnessController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from drake_leap.systems.hands import NOMINAL_ARMATURE
from drake_leap.systems.leap_hand import FINGERS, make_hand_plant, pinch_pose
from drake_leap.systems.pinch_grasp import make_pinch_hand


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
        close_s, release_s, end_s: the closing's end, when the placing hand lets go, the end, s.
        palm_rpy_deg: the palm's orientation (default facing down: the squeeze axis is about
            horizontal, so friction carries the weight).
        joint_stiffness: each joint's position loop, N·m/rad (its damping critical on the rotor's
            reflected inertia).
    """

    stiffness: float = 79.0
    diameter: float = 0.036
    density: float = 1000.0
    friction: float = 0.8
    squeeze: float = 0.012
    gap: float = 0.004
    close_s: float = 0.5
    release_s: float = 0.7
    end_s: float = 1.5
    palm_rpy_deg: tuple = (0.0, 0.0, 0.0)
    joint_stiffness: float = 10.0

    @property
    def mass(self):
        return self.density * np.pi / 6.0 * self.diameter ** 3

    def palm_pose(self):
        return RigidTransform(RollPitchYaw(np.radians(self.palm_rpy_deg)), [0.0, 0.0, 0.3])


def closing_plan(plant, grasp: Grasp):
    """(desired hand state trajectory [q, v] (32), the object's start centre): the index and thumb
    from ``gap`` outside the object's surface to ``squeeze`` inside it, by ``close_s``, then held."""
    _, q_open, centre = pinch_pose(plant, grasp.diameter, grasp.gap)
    _, q_closed, _ = pinch_pose(plant, grasp.diameter, -grasp.squeeze)
    thumb = list(FINGERS["thumb"])
    q_open[thumb] -= 0.05  # the thumb starts a little open too: both close on the object
    times = [0.0, grasp.close_s, grasp.end_s]
    q = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        times, np.column_stack([q_open, q_closed, q_closed]), np.zeros(16), np.zeros(16))
    return q, centre


def grasp_diagram(grasp: Grasp):
    """The pinch block, the joints' position loops and the closing plan, wired; (diagram, plant, centre)."""
    X_WH = grasp.palm_pose()
    control = make_hand_plant(X_WH)
    q, centre = closing_plan(control, grasp)
    builder = DiagramBuilder()
    block, plant = make_pinch_hand(X_WH=X_WH, start_configuration=q.value(0.0)[:, 0], stiffness=grasp.stiffness, diameter=grasp.diameter, mass=grasp.mass,
                                   friction=grasp.friction, centre=centre, release_s=grasp.release_s)
    hand = builder.AddNamedSystem("pinch_hand", block)
    kp = np.full(16, grasp.joint_stiffness)
    kd = 2.0 * np.sqrt(kp * NOMINAL_ARMATURE)  # critical on the XL330's reflected rotor inertia
    controller = builder.AddNamedSystem("joint_loops", JointStiffnessController(control, kp, kd))
    plan = builder.AddNamedSystem("closing_plan", TrajectorySource(q, output_derivative_order=1))
    builder.Connect(hand.GetOutputPort("state"), controller.get_input_port_estimated_state())
    builder.Connect(plan.get_output_port(), controller.get_input_port_desired_state())
    builder.Connect(controller.get_output_port_actuation(), hand.GetInputPort("actuation"))
    log = builder.AddNamedSystem("object_log", VectorLogSink(13, publish_period=0.01))
    builder.Connect(hand.GetOutputPort("object_state"), log.get_input_port())
    return builder.Build(), plant, centre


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


def run_grasp(grasp: Grasp):
    """Simulates the grasp; returns how it ended: the object's drop and slide after release (m), the
    pads' normal and tangential force on it at the end (N), and whether it is still held."""
    diagram, plant, centre = grasp_diagram(grasp)
    simulator = Simulator(diagram)
    simulator.Initialize()
    context = simulator.get_mutable_context()
    simulator.AdvanceTo(grasp.release_s)
    at_release = diagram.GetSubsystemByName("pinch_hand").GetOutputPort("object_state").Eval(
        diagram.GetSubsystemContext(diagram.GetSubsystemByName("pinch_hand"), context))[4:7].copy()
    simulator.AdvanceTo(grasp.end_s)
    hand = diagram.GetSubsystemByName("pinch_hand")
    hand_context = diagram.GetSubsystemContext(hand, context)
    end = hand.GetOutputPort("object_state").Eval(hand_context)[4:7]
    forces = pad_forces(plant, hand.GetOutputPort("contact_results").Eval(hand_context))
    moved = end - at_release
    return {"drop_m": float(-moved[2]), "moved_m": float(np.linalg.norm(moved)), "start_centre": centre,
            "pad_forces_n": forces,
            "held": bool(np.linalg.norm(moved) < 0.5 * grasp.diameter and len(forces) >= 2)}
