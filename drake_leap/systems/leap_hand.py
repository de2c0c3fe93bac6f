"""The full LEAP hand (``models/leap_hand.urdf``): its joints by motor ID, and the pinch it makes.

Joints are named by their Dynamixel IDs, "0".."15"; per finger abduction, MCP flexion, PIP, DIP:
index 0-3, middle 4-7, ring 8-11, thumb 12-15 (the URDF's header has the chains); each joint's motor is
"motor_<ID>", with its rotor's reflected inertia.

The pinch of the paper holds an object between the index pad and the thumb pad. The poses it uses form
one family: the thumb opposed and still (``THUMB_PINCH``), the index's MCP a little bent back and its
PIP and DIP along the line through two poses a study found (pads facing, 36 and 70 mm apart plus their
radii; docs/pinch.md) and, closer than the PIP's limit allows, its MCP flexing, parametrised by how
far it has closed (``index_pose``). For any object the
pinch is where on that line the pads are its diameter apart (``pinch_pose``).
"""

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant

from drake_leap.systems.finger_model import make_parser

HAND_URL = "package://drake_leap/leap_hand.urdf"
JOINTS = tuple(str(i) for i in range(16))
FINGERS = {"index": (0, 1, 2, 3), "middle": (4, 5, 6, 7), "ring": (8, 9, 10, 11), "thumb": (12, 13, 14, 15)}
PAD_RADIUS_M = 0.008
PAD_FRAMES = {"index": "index_tip_point", "thumb": "thumb_tip_point"}

# The pinch family (rad, by motor ID): the thumb opposed, the index closing along a line in (PIP, DIP).
THUMB_PINCH = {12: 1.426, 13: 0.008, 14: 1.760, 15: -1.239}
INDEX_MCP = -0.214
INDEX_LINE = (np.array([1.664, 0.191]), np.array([0.782, 0.965]))  # PIP, DIP at s = 0 and s = 1
FAMILY_RANGE = (-0.55, 2.2)
PIP_END = -0.25  # where the PIP nears its limit: closer than that, the MCP flexes instead
OUT_OF_THE_WAY = {5: -0.2, 9: -0.2}  # middle and ring MCPs bent back a little, the rest straight


def add_leap_hand(plant: MultibodyPlant, X_WH: RigidTransform):
    """Adds the hand, its palm welded at ``X_WH``; returns its model instance."""
    (hand,) = make_parser(plant).AddModelsFromUrl(HAND_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("palm_lower", hand), X_WH)
    return hand


def make_hand_plant(X_WH: RigidTransform) -> MultibodyPlant:
    """The hand alone, welded at ``X_WH``, finalized: the controllers' model."""
    plant = MultibodyPlant(time_step=0.0)
    add_leap_hand(plant, X_WH)
    plant.Finalize()
    return plant


def position_indices(plant: MultibodyPlant, motors):
    """Where the joints of these motor IDs sit in the plant's positions (the URDF's chain order puts
    each finger's MCP flexion before its abduction, so an ID is not a position)."""
    return [plant.GetJointByName(str(m)).position_start() for m in motors]


def by_motor_id(plant: MultibodyPlant):
    """The 16×16 permutation P with q_by_id = P q (q in the plant's order): row i is motor ID i."""
    P = np.zeros((16, 16))
    P[np.arange(16), position_indices(plant, range(16))] = 1.0
    return P


def index_pose(plant: MultibodyPlant, s):
    """The hand's 16 joint angles in ``plant``'s order, rad, with the index at ``s`` along the pinch
    family (0: its 36 mm pose, 1: its 70 mm one, beyond either as far as the limits allow; below
    ``PIP_END`` the MCP flexes a radian per unit of s) and the thumb opposed."""
    angles = THUMB_PINCH | OUT_OF_THE_WAY | {1: INDEX_MCP + max(PIP_END - s, 0.0)}
    angles[2], angles[3] = INDEX_LINE[0] + max(s, PIP_END) * (INDEX_LINE[1] - INDEX_LINE[0])
    q = np.zeros(16)
    q[position_indices(plant, angles)] = list(angles.values())
    return q


def pad_points(plant: MultibodyPlant, context, q):
    """(index pad centre, thumb pad centre), m, in the world, at joint angles ``q`` (16) of the
    hand-only ``plant``."""
    plant.SetPositions(context, q)
    return tuple(plant.GetFrameByName(PAD_FRAMES[f]).CalcPoseInWorld(context).translation() for f in ("index", "thumb"))


def pinch_pose(plant: MultibodyPlant, diameter, gap=0.0):
    """(s, q, the object's centre in the world, m): where on the pinch family the pads' surfaces are
    ``diameter`` + ``gap`` apart (m), by bisection (the pads part monotonically as s grows); the
    centre half way between the pads. ValueError when the family cannot reach it."""
    context = plant.CreateDefaultContext()

    def separation(s):
        index, thumb = pad_points(plant, context, index_pose(plant, s))
        return float(np.linalg.norm(index - thumb)) - 2 * PAD_RADIUS_M

    target, (low, high) = diameter + gap, FAMILY_RANGE
    if not separation(low) <= target <= separation(high):
        raise ValueError(f"the pinch reaches objects {1e3 * separation(low):.0f} to {1e3 * separation(high):.0f} mm "
                         f"across, not {1e3 * diameter:.0f} mm")
    for _ in range(50):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if separation(middle) < target else (low, middle)
    s = 0.5 * (low + high)
    index, thumb = pad_points(plant, context, index_pose(plant, s))
    return s, index_pose(plant, s), 0.5 * (index + thumb)
