"""The simulated finger block: the sim half of the swap contract (docs/architecture.md).

A MultibodyPlant of the finger and the frozen thumb, the spring-contact object, and the motors
(``motor.Motors``: each command held for a control period, the torque constant, the gearbox's friction,
the reported current) of a named hand (``hands``); a realistic hand also reads its joints through the
motors' encoders::

    @system
    name: simulated_finger
    input_ports:
    - actuation
    output_ports:
    - state
    - torque_measured
    - true_contact_force
    - true_deformation
    - query_object (only when built ``drawable``, for Meshcat)
"""

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, DiscreteContactApproximation, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

from drake_leap.systems.finger_model import (
    THUMB_URL, FingerGeometry, add_finger, forward_kinematics, make_finger_plant, make_parser, squeeze_axis,
)
from drake_leap.systems.hands import HandParameters, ideal_hand
from drake_leap.systems.motor import Encoders, Motors
from drake_leap.systems.object_contact import ObjectContact
from drake_leap.systems.object_models import stiffness_envelope
from drake_leap.systems.spring_object import RETARDATION_TIME_S, SpringContact, stable_plant_step


MAX_PLANT_STEP_S = 5e-3


def make_simulated_finger(*, X_WH, contact_configuration, stiffness, diameter, period, time_step=2e-3,
                          retardation_time=RETARDATION_TIME_S, object_model=None, hand: HandParameters = None,
                          drawable=False):
    """The simulated finger block: plant of finger and frozen thumb, spring-contact object, motors.

    The motors sample the actuation once per control period and hold it (as a Dynamixel holds its last
    goal current); ``torque_measured`` is the torque they report (ideal hand: the torque they apply,
    saturated at the effort limit). A ``stiffness`` of 0 is free space (calibration).

    Args:
        X_WH: hand pose in the world.
        contact_configuration: joint angles at which the fingertip just touches the object, rad.
        stiffness: object stiffness K, N/m.
        diameter: object diameter, m: the thumb pad is welded this far along the squeeze axis (None: no thumb).
        period: control period, s: how long the motors hold each command.
        time_step: the plant's largest discrete step, s; stiff objects get a shorter one that divides
            the period (``stable_plant_step``).
        retardation_time: the object's damping over its stiffness, s (Kelvin–Voigt, see spring_object),
            at most critical damping of the fingertip's effective mass.
        object_model: an ``object_models.ObjectModel`` other than the spring (None or ``spring``: the
            spring of ``stiffness`` and ``retardation_time``), applied by ``object_contact.ObjectContact``.
        hand: the hand's physics (``hands.make_hand``); None is the ideal hand.
        drawable: add a SceneGraph and the ``query_object`` port, for drawing. Only when asked: the
            physics needs no geometry, and pydrake 1.51 never frees about 0.2 MB of each SceneGraph.

    Returns:
        (diagram, plant): the block (ports as in the module docstring; ``query_object``, the scene
        graph's, only if ``drawable``) and its plant.
    """
    q0 = np.asarray(contact_configuration, float)
    finger_plant = make_finger_plant(X_WH)
    geometry = FingerGeometry.from_plant(finger_plant)
    n_H = squeeze_axis(q0)
    if object_model is not None and object_model.name == "spring":
        object_model = None  # the spring of stiffness and retardation_time: SpringContact
    damping, time_step = contact_physics(finger_plant, q0, n_H, stiffness, retardation_time, period, time_step, object_model)
    hand = hand or ideal_hand()
    builder = DiagramBuilder()
    plant, scene_graph = add_plant(builder, time_step, drawable)
    finger = add_finger(plant, X_WH, mass_scales=hand.link_mass_scales, armature=hand.armature)
    tip_H = forward_kinematics(q0, geometry)
    if diameter is not None:  # None: free space, the thumb out of the way
        weld_thumb(plant, finger, tip_H + diameter * n_H, n_H)
    plant.Finalize()
    plant.SetDefaultPositions(finger, q0)

    spring = add_spring_object(builder, plant, X_WH, tip_H, n_H, stiffness, damping, object_model, time_step)
    motors, state = add_motors(builder, plant, finger, hand, spring, period, time_step)

    builder.ExportInput(motors.GetInputPort("actuation"), "actuation")
    builder.ExportOutput(state, "state")
    builder.ExportOutput(motors.GetOutputPort("torque_measured"), "torque_measured")
    builder.ExportOutput(spring.GetOutputPort("contact_force"), "true_contact_force")
    builder.ExportOutput(spring.GetOutputPort("deformation"), "true_deformation")
    if drawable:
        builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    diagram = builder.Build()
    diagram.set_name("simulated_finger")
    return diagram, plant


def add_motors(builder, plant, finger, hand: HandParameters, spring, period, time_step):
    """The hand's motors between the command and the plant (and its encoders, at real resolution);
    returns (motors, the port of the joint state as the block reports it)."""
    motors = builder.AddNamedSystem("motors", Motors(plant, hand.motors, period=period, time_step=time_step, seed=hand.seed))
    builder.Connect(motors.GetOutputPort("joint_torque"), plant.get_actuation_input_port(finger))
    builder.Connect(plant.get_state_output_port(finger), motors.GetInputPort("plant_state"))
    builder.Connect(spring.GetOutputPort("spatial_force"), motors.GetInputPort("applied_spatial_force"))
    state = plant.get_state_output_port(finger)
    if hand.sensor_resolution:
        encoders = builder.AddNamedSystem("encoders", Encoders())
        builder.Connect(state, encoders.get_input_port())
        state = encoders.get_output_port()
    return motors, state


def add_plant(builder, time_step, drawable):
    """The finger's discrete plant, with a SceneGraph only if ``drawable``: (plant, scene graph or None)."""
    scene_graph = None
    if drawable:
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=time_step)
    else:
        plant = builder.AddNamedSystem("plant", MultibodyPlant(time_step))
    # SAP, Drake's supported solver (TAMSI is gone in Drake 1.58): it holds the joint limits as
    # constraints and treats the rotor inertia implicitly.
    plant.set_discrete_contact_approximation(DiscreteContactApproximation.kSap)
    # Unsampled output ports make the plant's step an ordinary discrete update, simultaneous with the
    # controller's, observer's and estimator's ticks and the loggers': all see the state at the tick.
    # (Sampled ports step the plant in the earlier unrestricted phase: the estimation chain would see
    # the state one plant step later than the log records it.)
    plant.SetUseSampledOutputPorts(False)
    return plant, scene_graph


def weld_thumb(plant, finger, p_HPad, n_H):
    """Welds the frozen thumb to the palm with its pad at ``p_HPad`` (hand frame, m), facing the
    fingertip along the squeeze axis ``n_H``: the object's far side rests on it."""
    (thumb,) = make_parser(plant).AddModelsFromUrl(THUMB_URL)
    R_HT = RotationMatrix(np.array([[n_H[0], -n_H[1], 0], [n_H[1], n_H[0], 0], [0, 0, 1.0]]))
    X_HT = RigidTransform(R_HT, np.append(p_HPad, 0.0))
    plant.WeldFrames(plant.GetFrameByName("palm", finger), plant.GetFrameByName("thumb", thumb), X_HT)


def contact_physics(finger_plant, q0, n_H, stiffness, retardation_time, period, max_step, object_model=None):
    """(damping b, N·s/m; plant step, s) of the object: b = K·τ, but at most critical on the fingertip's
    effective mass (a stiffer contact would only need a finer step), and the step that integrates it;
    for an ``object_model`` beyond the spring (None or ``spring``: the spring), the step that integrates its stiffest and most damped
    contact (``object_models.stiffness_envelope``)."""
    # Each command reaches the plant one plant step late: with the measured armature a 10 or 20 ms
    # step (the 50 Hz defaults) lets the closed loop diverge; 5 ms is stable.
    max_step = min(max_step, MAX_PLANT_STEP_S)
    if object_model is not None and object_model.name == "spring":
        object_model = None
    if stiffness == 0 and object_model is None:  # free space: no object, the plant's own step
        return 0.0, period / int(np.ceil(period / max_step - 1e-9))
    mass = tip_mass(finger_plant, q0, n_H)
    damping = min(stiffness * retardation_time, 2.0 * np.sqrt(stiffness * mass))
    step = stable_plant_step(stiffness, damping, mass, period, max_step)
    if object_model is not None:
        step = stable_plant_step(*stiffness_envelope(object_model), mass, period, step)
    return damping, step


def tip_mass(plant, q, n_H):
    """The fingertip's effective mass along the squeeze axis at q, kg: 1 / (nᵀ J M⁻¹ Jᵀ n)."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    tip, palm = plant.GetFrameByName("fingertip"), plant.GetFrameByName("palm")
    J = plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, tip, np.zeros(3), palm, palm)[:2]
    Jn = n_H @ J
    return 1.0 / float(Jn @ np.linalg.solve(plant.CalcMassMatrix(context), Jn))


def add_spring_object(builder, plant, X_WH, tip_H, n_H, stiffness, damping=0.0, model=None, time_step=None):
    """Adds the object as a force element on the fingertip, wired to the plant; returns it (the spring,
    or ``model`` applied at the plant's ``time_step``)."""
    tip = plant.GetFrameByName("fingertip")
    where = dict(body_index=tip.body().index(), p_BTip=tip.GetFixedPoseInBodyFrame().translation(),
                 p_WContact=X_WH @ np.append(tip_H, 0.0), squeeze_axis_W=X_WH.rotation() @ np.append(n_H, 0.0))
    if model is None:
        contact = SpringContact(stiffness=stiffness, damping=damping, **where)
    else:
        contact = ObjectContact(model=model, time_step=time_step, **where)
    spring = builder.AddNamedSystem("spring_object", contact)
    builder.Connect(plant.get_body_poses_output_port(), spring.GetInputPort("body_poses"))
    builder.Connect(plant.get_body_spatial_velocities_output_port(), spring.GetInputPort("body_spatial_velocities"))
    builder.Connect(spring.GetOutputPort("spatial_force"), plant.get_applied_spatial_force_input_port())
    return spring


def actuation_delay(finger):
    """How long after a tick the finger block's motors act on the command computed at it, s: for the
    simulated block one plant step (the plant's step at the tick still takes the command held before:
    Drake updates the motors' hold and the plant at the tick together); for another block (hardware)
    its ``actuation_delay_s``, 0 if it tells none."""
    if hasattr(finger, "HasSubsystemNamed") and finger.HasSubsystemNamed("plant"):
        return float(finger.GetSubsystemByName("plant").time_step())
    return float(getattr(finger, "actuation_delay_s", 0.0))


def prime_hold(finger, root_context):
    """Latches the actuation the simulated finger receives in ``root_context`` into its motors' hold,
    for a caller that fixes the actuation after Initialize (the emulator): a Simulator latches it at
    Initialize itself. A block without ``motors`` (hardware) is left alone."""
    if not (hasattr(finger, "HasSubsystemNamed") and finger.HasSubsystemNamed("motors")):
        return
    motors = finger.GetSubsystemByName("motors")
    motors.latch(motors.GetMyMutableContextFromRoot(root_context))


def start_pose(finger):
    """The joint angles a finger block reports before anything moves, rad (3): on a realistic hand,
    the start pose through its encoders, as a host reads it at start-up."""
    return [float(q) for q in finger.GetOutputPort("state").Eval(finger.CreateDefaultContext())[:3]]
