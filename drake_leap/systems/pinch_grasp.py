"""The simulated pinch: the LEAP hand and a free sphere held between the index and thumb pads by
Drake's compliant point contact on SAP, under gravity. Nothing holds the object but the pads (and,
until ``release_s``, a hand that placed it: ``ObjectSupport``). Each joint is held by its motor's own
position loop (Drake's JointStiffnessController, gravity compensated, on the hand-only plant), as
the LEAP hand's motors hold theirs in current-based position control::

    @system
    name: pinch_hand
    input_ports:
    - position_command
    output_ports:
    - state
    - torque_measured
    - object_state
    - contact_results
    - query_object

The first three are the pinch's contract, which the hardware hand has too (docs/architecture.md):
``position_command`` each motor's goal angle by motor ID, rad; ``state`` [q, v] in the hand plant's
joint order, rad and rad/s; ``torque_measured`` each motor's torque by motor ID, N·m (the ideal
motors': what the loop applies). The rest are the simulation's truth and drawing.

The object is its own contact: a sphere of the object's diameter and mass whose point-contact
stiffness makes its stiffness between the pads K (docs/pinch.md: two contacts in series, so each
carries 2K), SAP's linear dissipation with the object's retardation time, and the friction
coefficient against both pads.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import AddContactMaterial, ProximityProperties, RoleAssign, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import (
    AddMultibodyPlantSceneGraph, ContactModel, ContactResults, CoulombFriction, DiscreteContactApproximation,
    ExternallyAppliedSpatialForce, ExternallyAppliedSpatialForceMultiplexer,
)
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.controllers import JointStiffnessController
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import MatrixGain, Saturation

from drake_leap.systems.hands import NOMINAL_ARMATURE
from drake_leap.systems.leap_hand import PAD_FRAMES, PAD_RADIUS_M, add_leap_hand, by_motor_id, make_hand_plant
from drake_leap.systems.lifetime import weak_method

PAD_STIFFNESS_N_PER_M = 1e6  # the pads' plastic: in series with the object's 2K, 0.01-0.03 % of it
PAD_RELAXATION_S = 0.0  # Drake adds the two relaxation times of a contact: the object's is the pair's


def contact_properties(stiffness, relaxation_time, friction):
    """Proximity properties for point contact on SAP: stiffness N/m, relaxation time s, μ."""
    properties = ProximityProperties()
    AddContactMaterial(dissipation=None, point_stiffness=float(stiffness), friction=CoulombFriction(friction, friction),
                       properties=properties)
    properties.AddProperty("material", "relaxation_time", float(relaxation_time))
    return properties


def make_pinch_hand(*, X_WH, start_configuration, stiffness, diameter, mass, friction, centre, time_step=2e-3,
                    retardation_time=0.01, release_s=0.0, joint_stiffness=10.0, torque_limits=None):
    """The pinch block: the hand (palm welded at ``X_WH``, its joints at ``start_configuration``, rad,
    the plant's order) and the object, a sphere of ``diameter`` (m) and ``mass`` (kg) whose stiffness
    between the pads is ``stiffness`` (N/m), starting at ``centre`` (world, m) and held there until
    ``release_s``; ``friction``: μ against the pads and the palm; each joint's position loop
    ``joint_stiffness`` N·m/rad, its damping critical on the rotor's reflected inertia, its torque
    within ``torque_limits`` (N·m by motor ID: a motor's current cap; None: none). Returns
    (diagram, plant)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=time_step)
    plant.set_discrete_contact_approximation(DiscreteContactApproximation.kSap)
    plant.set_contact_model(ContactModel.kPoint)
    hand = add_leap_hand(plant, X_WH)
    instance = plant.AddModelInstance("object")
    body = plant.AddRigidBody("object", instance, SpatialInertia.SolidSphereWithMass(mass, 0.5 * diameter))
    # Two contacts in series, each compressed by half the squeeze: each carries 2K for K between the pads.
    plant.RegisterCollisionGeometry(body, RigidTransform(), Sphere(0.5 * diameter), "object",
                                    contact_properties(2.0 * stiffness, retardation_time, friction))
    plant.RegisterVisualGeometry(body, RigidTransform(), Sphere(0.5 * diameter), "object", np.array([0.9, 0.7, 0.1, 1.0]))
    pads = contact_properties(PAD_STIFFNESS_N_PER_M, PAD_RELAXATION_S, friction)
    for link in ("palm_lower", *(plant.GetFrameByName(frame, hand).body().name() for frame in PAD_FRAMES.values())):
        for geometry in plant.GetCollisionGeometriesForBody(plant.GetBodyByName(link, hand)):
            scene_graph.AssignRole(plant.get_source_id(), geometry, pads, RoleAssign.kReplace)
    plant.Finalize()
    plant.SetDefaultPositions(hand, np.asarray(start_configuration, float))
    # Drake 1.58's name; 1.51 calls it SetDefaultFreeBodyPose.
    set_pose = getattr(plant, "SetDefaultFloatingBaseBodyPose", None) or plant.SetDefaultFreeBodyPose
    set_pose(body, RigidTransform(np.asarray(centre, float)))
    pads_bodies = [plant.GetFrameByName(frame, hand) for frame in PAD_FRAMES.values()]
    loads = (builder.AddNamedSystem("object_support", ObjectSupport(plant, body, centre, release_s)),
             builder.AddNamedSystem("pad_patches", PadPatches(plant, body, 0.5 * diameter, pads_bodies)))
    applied = builder.AddSystem(ExternallyAppliedSpatialForceMultiplexer(len(loads)))
    for i, load in enumerate(loads):
        builder.Connect(plant.get_body_poses_output_port(), load.GetInputPort("body_poses"))
        builder.Connect(plant.get_body_spatial_velocities_output_port(), load.GetInputPort("body_velocities"))
        builder.Connect(load.GetOutputPort("spatial_forces"), applied.get_input_port(i))
    builder.Connect(applied.get_output_port(), plant.get_applied_spatial_force_input_port())
    loops = add_position_loops(builder, make_hand_plant(X_WH), joint_stiffness)
    builder.Connect(plant.get_state_output_port(hand), loops.get_input_port_estimated_state())
    torque = loops.get_output_port_actuation()
    if torque_limits is not None:
        limits = np.asarray(torque_limits, float)
        cap = builder.AddNamedSystem("current_caps", Saturation(-limits, limits))
        builder.Connect(torque, cap.get_input_port())
        torque = cap.get_output_port()
    builder.Connect(torque, plant.get_actuation_input_port(hand))
    builder.ExportOutput(plant.get_state_output_port(hand), "state")
    builder.ExportOutput(torque, "torque_measured")
    builder.ExportOutput(plant.get_state_output_port(instance), "object_state")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    diagram = builder.Build()
    diagram.set_name("pinch_hand")
    return diagram, plant


def add_position_loops(builder, control, joint_stiffness):
    """Each joint's position loop (a motor's, gravity compensated on the hand-only plant ``control``),
    driven by the exported ``position_command`` (by motor ID) at rest: a motor's loop has its goal
    angle alone. Returns the JointStiffnessController."""
    kp = np.full(16, float(joint_stiffness))
    kd = 2.0 * np.sqrt(kp * NOMINAL_ARMATURE)  # critical on the XL330's reflected rotor inertia
    loops = builder.AddNamedSystem("joint_loops", JointStiffnessController(control, kp, kd))
    to_state = builder.AddNamedSystem("goal_as_state", MatrixGain(np.vstack([by_motor_id(control).T, np.zeros((16, 16))])))
    builder.ExportInput(to_state.get_input_port(), "position_command")
    builder.Connect(to_state.get_output_port(), loops.get_input_port_desired_state())
    return loops


class ObjectSupport(LeafSystem):
    """The hand that placed the object: until ``release_s`` a stiff, damped spring holds it at
    ``centre`` and carries its weight, then nothing (the pads alone hold it).

    Ports:
        body_poses (input): the plant's body poses.
        body_velocities (input): the plant's body spatial velocities.
        spatial_forces (output): the force on the object, world frame, N (a list of one, or none).
    """

    def __init__(self, plant, body, centre, release_s, stiffness=200.0, damping_ratio=1.0):
        super().__init__()
        self._index, self._centre, self._release = body.index(), np.asarray(centre, float), float(release_s)
        self._mass = float(body.default_mass())
        self._k, self._c = stiffness, 2.0 * damping_ratio * np.sqrt(stiffness * self._mass)
        # Its spin damped at the same rate: an applied force is explicit in the plant's step, so a
        # coefficient above about I/h would make it unstable.
        self._spin = float(body.default_rotational_inertia().CopyToFullMatrix3()[0, 0]) * np.sqrt(stiffness / self._mass)
        self._gravity = plant.gravity_field().gravity_vector()
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._velocities = self.DeclareAbstractInputPort("body_velocities", plant.get_body_spatial_velocities_output_port().Allocate())
        self.DeclareAbstractOutputPort("spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
                                       weak_method(self._calc))

    def _calc(self, context, output):
        if context.get_time() >= self._release:
            output.set_value([])
            return
        p = self._poses.Eval(context)[self._index].translation()
        v = self._velocities.Eval(context)[self._index]
        force = self._k * (self._centre - p) - self._c * v.translational() - self._mass * self._gravity
        applied = ExternallyAppliedSpatialForce()
        applied.body_index = self._index
        applied.F_Bq_W = SpatialForce(-self._spin * v.rotational(), force)
        output.set_value([applied])


PATCH_SPIN_TIME_S = 0.02  # the patches' damping of the object's spin: I/c, 10 of the plant's 2 ms steps (stable)


class PadPatches(LeafSystem):
    """What the pads' contact patches do that Drake's point contact does not: resist the object's spin
    about each contact's normal, relative to the pad (a patch's torsional friction). Without it a
    sphere held at two points spins freely about the line between them, a wheel on an axle, and under
    gravity swings on it undamped. A viscous stand-in, ``c = I / PATCH_SPIN_TIME_S`` (I the object's
    rotational inertia), equal and opposite on the pad, while the pad touches the object; it takes
    the energy out of that mode and holds no moment at rest (docs/pinch.md).

    Ports:
        body_poses (input): the plant's body poses.
        body_velocities (input): the plant's body spatial velocities.
        spatial_forces (output): the moments on the object and the touching pads, world frame, N·m.
    """

    def __init__(self, plant, body, radius, pad_frames, spin_time=PATCH_SPIN_TIME_S):
        super().__init__()
        self._object, self._reach = body.index(), float(radius) + PAD_RADIUS_M
        self._pads = [(frame.body().index(), frame.GetFixedPoseInBodyFrame().translation()) for frame in pad_frames]
        self._c = float(body.default_rotational_inertia().CopyToFullMatrix3()[0, 0]) / spin_time
        self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareAbstractInputPort("body_velocities", plant.get_body_spatial_velocities_output_port().Allocate())
        self.DeclareAbstractOutputPort("spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
                                       weak_method(self._calc))

    def _calc(self, context, output):
        poses, velocities = self.get_input_port(0).Eval(context), self.get_input_port(1).Eval(context)
        centre, spin = poses[self._object].translation(), velocities[self._object].rotational()
        applied, total = [], np.zeros(3)
        for index, p_BoP in self._pads:
            line = centre - poses[index] @ p_BoP
            distance = np.linalg.norm(line)
            if distance >= self._reach or distance == 0.0:
                continue
            normal = line / distance
            moment = -self._c * float(normal @ (spin - velocities[index].rotational())) * normal
            total += moment
            applied.append(_moment(index, -moment))
        output.set_value(applied + [_moment(self._object, total)] if applied else [])


def _moment(index, moment):
    applied = ExternallyAppliedSpatialForce()
    applied.body_index = index
    applied.F_Bq_W = SpatialForce(moment, np.zeros(3))
    return applied


def fastest_slip(results: ContactResults):
    """The fastest slip speed among the contacts, m/s (0 with none)."""
    return max((results.point_pair_contact_info(i).slip_speed() for i in range(results.num_point_pair_contacts())), default=0.0)


class SlipMeter(LeafSystem):
    """Drake's truth of slip, for judging what the hand concludes (nothing estimates from it): every
    ``period`` after ``start_s``, the fastest contact slip speed times the period, summed, m.

    Ports:
        contact_results (input): the plant's contact results.
    """

    def __init__(self, start_s, period=0.005):
        super().__init__()
        self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self._slid = self.DeclareDiscreteState(1)
        self._start, self._period = float(start_s), float(period)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, weak_method(self._update))

    def _update(self, context, state):
        if context.get_time() >= self._start:
            slip = fastest_slip(self.get_input_port().Eval(context))
            state.get_mutable_vector(self._slid).SetAtIndex(0, context.get_discrete_state(self._slid)[0] + slip * self._period)

    def slid(self, root_context):
        """The slip summed so far, m."""
        return float(self.GetMyContextFromRoot(root_context).get_discrete_state(self._slid)[0])
