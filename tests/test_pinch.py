"""The pinch grasp's first part (docs/pinch.md): the full LEAP hand as the LEAP hand is, and a free
sphere that the index and thumb pads alone hold, by Drake's point contact on SAP, under gravity."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant

from drake_leap.pinch import Grasp, run_grasp
from drake_leap.systems.leap_hand import FINGERS, JOINTS, PAD_RADIUS_M, add_leap_hand, make_hand_plant, pad_points, pinch_pose


def test_the_hand_has_the_leap_joint_order_motor_ids_and_masses():
    plant = MultibodyPlant(0.0)
    hand = add_leap_hand(plant, RigidTransform())
    plant.Finalize()
    assert plant.num_positions() == 16 and plant.num_actuated_dofs() == 16
    # per finger abduction, MCP flexion, PIP, DIP by motor ID; in the chain the flexion comes first
    for finger, (abduction, mcp, pip, dip) in FINGERS.items():
        if finger != "thumb":
            assert plant.GetJointByName(str(mcp), hand).parent_body().name() == "palm_lower"
            assert plant.GetJointByName(str(abduction), hand).parent_body() == plant.GetJointByName(str(mcp), hand).child_body()
    assert plant.GetJointByName("12", hand).parent_body().name() == "palm_lower"
    for name in JOINTS:
        assert plant.GetJointActuatorByName(f"motor_{name}", hand).joint().name() == name
    assert plant.CalcTotalMass(plant.CreateDefaultContext(), [hand]) == pytest.approx(0.746, abs=1e-6)


def test_the_pinch_pose_puts_the_pads_an_objects_diameter_apart_or_says_what_it_reaches():
    plant = make_hand_plant(RigidTransform([0.0, 0.0, 0.3]))
    context = plant.CreateDefaultContext()
    for diameter in (0.03, 0.04, 0.055, 0.065):
        _, q, centre = pinch_pose(plant, diameter, gap=0.002)
        index, thumb = pad_points(plant, context, q)
        assert np.linalg.norm(index - thumb) - 2 * PAD_RADIUS_M == pytest.approx(diameter + 0.002, abs=1e-6)
        assert np.allclose(centre, 0.5 * (index + thumb))
        lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
        assert np.all(q >= lower) and np.all(q <= upper)
    with pytest.raises(ValueError, match=r"^the pinch reaches objects \d+ to \d+ mm across, not 120 mm$"):
        pinch_pose(plant, 0.12)


@pytest.mark.parametrize("stiffness, diameter", [(79.0, 0.036), (119.0, 0.037), (34.0, 0.046)])
def test_the_pads_alone_hold_a_free_object_once_the_placing_hand_lets_go(stiffness, diameter):
    grasp = Grasp(stiffness=stiffness, diameter=diameter, friction=0.8)
    result = run_grasp(grasp)
    assert result["held"] and result["moved_m"] < 0.25 * diameter  # still between the pads, through the press
    forces = result["pad_forces_n"]
    assert set(forces) == {"fingertip", "thumb_fingertip"}
    # the pads squeeze it from opposite sides, and their friction carries its weight
    assert np.dot(forces["fingertip"], forces["thumb_fingertip"]) < 0
    assert sum(f[2] for f in forces.values()) == pytest.approx(grasp.mass * 9.81, rel=0.05)


def test_a_slippery_object_falls_out_of_the_same_grasp():
    result = run_grasp(Grasp(friction=0.1))
    assert not result["held"] and result["drop_m"] > 0.05 and result["pad_forces_n"] == {}


def test_both_fingers_observers_give_the_force_the_object_feels_across_gravity():
    """From what the hand measures alone (joint angles, velocities, torques): the force squeezing the
    object, the mean of both pads' along the line between them, across gravity, against the contact
    forces Drake applied (the grasp held still at the end)."""
    from drake_leap.pinch import squeeze_from_both_sides

    grasp = Grasp()
    result = run_grasp(grasp)
    force, _ = squeeze_from_both_sides(make_hand_plant(grasp.palm_pose()), result["logs"])
    true = result["pad_forces_n"]
    across = 0.5 * (np.linalg.norm(true["fingertip"][:2]) + np.linalg.norm(true["thumb_fingertip"][:2]))
    assert force[-1] == pytest.approx(across, rel=0.03)


@pytest.mark.parametrize("friction", [0.8, 0.3, 0.1])
def test_a_fall_is_told_from_what_the_hand_measures(friction):
    """The squeeze from both fingers' observers says whether the object stayed, as Drake's truth does:
    the mango holds at μ 0.8 and falls at 0.3 and 0.1."""
    from drake_leap.pinch import measured_outcome, squeeze_from_both_sides

    grasp = Grasp(stiffness=34.0, diameter=0.046, friction=friction)
    result = run_grasp(grasp)
    force, _ = squeeze_from_both_sides(make_hand_plant(grasp.palm_pose()), result["logs"])
    outcome = measured_outcome(grasp, force, result["logs"]["time"])
    assert (outcome["status"] == "held") == result["held"] == (friction == 0.8)
    if not result["held"]:
        assert outcome["stop_reason"].startswith("the object fell: the pads' squeeze went from 0.3")
