"""The LEAP index finger model: model files, planar kinematics and dynamics queries.

All planar quantities live in the hand frame H (the URDF's ``palm`` frame): the three flexion axes are
parallel to H's z axis, so a fingertip position is the pair (x, y) of H. Joint order everywhere is
``JOINTS`` (LEAP motors 1, 2, 3). Everything here is a query of a MultibodyPlant of the URDF: the
controller, the observer and the simulated finger block share it, so no dynamics is written twice.
"""

import math
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

JOINTS = ("mcp_flexion", "pip", "dip")
# The bodies that move with each joint (a "segment"): its links' masses scale together.
SEGMENTS = (("mcp_bracket", "proximal"), ("middle",), ("distal",))
FINGER_URL = "package://drake_leap/leap_finger.urdf"
THUMB_URL = "package://drake_leap/leap_thumb.urdf"


def models_folder() -> Path:
    """The folder of the URDFs and ``package.xml``: installed, it is the ``drake_leap.models`` package;
    in a source checkout (run from the repository, not installed) it is the repository's ``models/``."""
    try:
        return Path(str(files("drake_leap.models")))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[2] / "models"


def make_parser(plant: MultibodyPlant) -> Parser:
    """A parser that resolves ``package://drake_leap`` to the models folder."""
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(models_folder() / "package.xml"))
    return parser


def hand_pose(squeeze_axis_H, rpy_deg=None) -> RigidTransform:
    """Pose of the hand frame H in the world.

    With ``rpy_deg`` None the finger plane is vertical and the squeeze axis points straight down
    (along gravity), as in the paper; otherwise the palm's roll-pitch-yaw in degrees.
    """
    if rpy_deg is not None:
        return RigidTransform(RollPitchYaw(np.deg2rad(rpy_deg)), np.zeros(3))
    n = np.array([squeeze_axis_H[0], squeeze_axis_H[1], 0.0])
    z = np.array([0.0, 0.0, 1.0])
    basis_H = np.column_stack([np.cross(z, n), n, z])
    # n -> -z_W (down), z_H -> y_W (horizontal plane normal), hence z x n -> -x_W.
    basis_W = np.array([[-1.0, 0, 0], [0, 0, 1], [0, -1, 0]])
    return RigidTransform(RotationMatrix(basis_W @ basis_H.T), np.zeros(3))


def finger_urdf(mass_scales=None) -> str:
    """The finger URDF's text, with each segment's mass and inertia scaled by ``mass_scales`` (3,:
    the bodies moving with MCP, PIP, DIP; None: as written)."""
    text = (models_folder() / "leap_finger.urdf").read_text()
    if mass_scales is None:
        return text
    ElementTree.register_namespace("drake", "http://drake.mit.edu")
    root = ElementTree.fromstring(text)
    for link in root.iter("link"):
        scale = next((s for s, names in zip(mass_scales, SEGMENTS) if link.get("name") in names), None)
        inertial = link.find("inertial")
        if scale is None or inertial is None:
            continue
        mass = inertial.find("mass")
        mass.set("value", repr(float(mass.get("value")) * scale))
        inertia = inertial.find("inertia")
        for key, value in inertia.attrib.items():
            inertia.set(key, repr(float(value) * scale))
    return ElementTree.tostring(root, encoding="unicode")


def add_finger(plant: MultibodyPlant, X_WH: RigidTransform, mass_scales=None, armature=None):
    """Adds the finger URDF to ``plant``, palm welded to the world at ``X_WH``.

    Args:
        mass_scales: true segment masses over the URDF's (3,); None: the URDF's.
        armature: reflected rotor inertia of each joint's motor, kg·m² (3,); None: the URDF's.
    """
    if mass_scales is None:
        (finger,) = make_parser(plant).AddModelsFromUrl(FINGER_URL)
    else:
        (finger,) = make_parser(plant).AddModelsFromString(finger_urdf(mass_scales), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("palm", finger), X_WH)
    if armature is not None:
        for joint, value in zip(JOINTS, armature):
            actuator = plant.GetJointActuatorByName(joint + "_motor", finger)
            actuator.set_default_rotor_inertia(float(value) / actuator.default_gear_ratio() ** 2)
    return finger


def make_finger_plant(X_WH: RigidTransform, mass_scales=None) -> MultibodyPlant:
    """The robot-only plant (finger welded to the world), finalized: the controller's and observer's
    model (``mass_scales``: the segment masses a calibration identified, over the URDF's)."""
    plant = MultibodyPlant(time_step=0.0)
    add_finger(plant, X_WH, mass_scales=None if mass_scales is None else list(mass_scales))
    plant.Finalize()
    return plant


@dataclass(frozen=True)
class FingerGeometry:
    """Planar geometry of the finger, measured from a plant so that it cannot drift from the URDF.

    Attributes:
        base: position of the MCP flexion axis in H, m (2,).
        lengths: segment lengths L1, L2, L3, m (3,).
        lower, upper: joint limits, rad (3,).
        effort: actuator effort limits, N·m (3,).
    """

    base: np.ndarray
    lengths: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    effort: np.ndarray

    @staticmethod
    def from_plant(plant: MultibodyPlant) -> "FingerGeometry":
        context = plant.CreateDefaultContext()
        plant.SetPositions(context, np.zeros(plant.num_positions()))
        palm = plant.GetFrameByName("palm")
        frames = [plant.GetJointByName(j).frame_on_child() for j in JOINTS]
        frames.append(plant.GetFrameByName("fingertip"))
        points = []
        for frame in frames:
            X_HF = plant.CalcRelativeTransform(context, palm, frame)
            points.append(X_HF.translation())
        points = np.array(points)
        if not np.allclose(points[:, 2], points[0, 2]):
            raise ValueError("finger model is not planar in the palm's x-y plane")
        for j in JOINTS:
            joint = plant.GetJointByName(j)
            axis_H = plant.CalcRelativeTransform(context, palm, joint.frame_on_parent()).rotation() @ joint.revolute_axis()
            if not np.allclose(axis_H, [0, 0, 1]):
                raise ValueError(f"joint '{j}' axis is not the palm's z axis")
        joints = [plant.GetJointByName(j) for j in JOINTS]
        return FingerGeometry(
            base=points[0, :2],
            lengths=np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1),
            lower=np.array([j.position_lower_limits()[0] for j in joints]),
            upper=np.array([j.position_upper_limits()[0] for j in joints]),
            effort=np.array([plant.GetJointActuatorByName(j + "_motor").effort_limit() for j in JOINTS]),
        )


def link_angles(q):
    """Absolute angles of the three segments in H: q1, q1+q2, q1+q2+q3 (over the last axis)."""
    return np.cumsum(q, axis=-1)


def forward_kinematics(q, geometry: FingerGeometry):
    """Fingertip position in H, m (eq. 2-3). Plain floats: it runs several times a tick."""
    (x, y), (l1, l2, l3) = geometry.base.tolist(), geometry.lengths.tolist()
    t1, t2, t3 = link_angles(q).tolist()
    return np.array([x + (l1 * math.cos(t1) + l2 * math.cos(t2) + l3 * math.cos(t3)),
                     y + (l1 * math.sin(t1) + l2 * math.sin(t2) + l3 * math.sin(t3))])


def planar_jacobian(q, geometry: FingerGeometry):
    """d(fingertip position)/dq, 2x3 (or ...x2x3 for q ...x3): column j sums the segments from joint j outwards."""
    theta = link_angles(q)
    segments = geometry.lengths[:, None] * np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
    return np.swapaxes(np.flip(np.cumsum(np.flip(segments, -2), axis=-2), -2), -1, -2)


def squeeze_axis(q):
    """Unit pad normal of the distal segment in H: the direction the fingertip presses the object."""
    pitch = np.sum(q)
    return np.array([-np.sin(pitch), np.cos(pitch)])


def inverse_kinematics(tip, pitch, geometry: FingerGeometry):
    """Closed-form IK with the paper's constraint q1+q2+q3 = pitch (eq. 4), curled (q2 >= 0) branch,
    for one tip (2,) or many (..., 2) at once.

    Raises:
        ValueError: if a point is out of reach or its solution violates a joint limit (the first such).
    """
    L1, L2, L3 = geometry.lengths
    tip = np.asarray(tip, float)
    w = tip - geometry.base - L3 * np.array([np.cos(pitch), np.sin(pitch)])
    c2 = (np.sum(w * w, axis=-1) - L1**2 - L2**2) / (2 * L1 * L2)
    q2 = np.arccos(np.clip(c2, -1.0, 1.0))
    q1 = np.arctan2(w[..., 1], w[..., 0]) - np.arctan2(L2 * np.sin(q2), L1 + L2 * c2)
    q = np.stack([q1, q2, pitch - q1 - q2], axis=-1)
    # The first knot that fails, as one by one: out of reach, else its first joint past a limit.
    out = np.ravel(np.abs(c2) > 1.0)
    outside = ~((q >= geometry.lower) & (q <= geometry.upper)).reshape(-1, 3)  # NaN is outside
    bad = np.flatnonzero(out | np.any(outside, axis=-1))
    if bad.size:
        k = bad[0]
        if out[k]:
            raise ValueError(f"fingertip target {np.round(tip.reshape(-1, 2)[k] * 1e3, 1)} mm is out of the finger's reach")
        j = int(np.flatnonzero(outside[k])[0])
        qi, lo, hi = q.reshape(-1, 3)[k, j], geometry.lower[j], geometry.upper[j]
        raise ValueError(f"fingertip target needs joint '{JOINTS[j]}' at {qi:.3f} rad, outside its limits [{lo:.3f}, {hi:.3f}]")
    return q


class FingerDynamics:
    """The terms of the momentum observer, from a MultibodyPlant (no hand-derived dynamics).

    With p = M(q) v, the plant obeys ṗ = τ + Cᵀ(q,v) v − g(q) + τ_ext (Drake: τ_g = −g).
    """

    # Step along v, rad, of the central difference giving Ṁv. Against AutoDiff of the kinetic energy
    # (∂T/∂q = Cᵀv) it agrees within 5e-11 N·m over the joints' range and speeds, seven orders below a
    # current step, at a third of the cost (AutoDiff was half of the observer's tick).
    STEP_RAD = 1e-6

    def __init__(self, plant: MultibodyPlant):
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._tip = plant.GetFrameByName("fingertip")
        self._palm = plant.GetFrameByName("palm")

    def terms(self, q, v):
        """(p, β, J) at (q, v): momentum M(q)v, N·m·s; β = Cᵀ(q,v)v + τ_g(q), N·m, what ṗ is besides
        the motor and external torques; fingertip Jacobian in the finger plane (x, y of H), m/rad, 2x3."""
        p, beta = momentum_terms(self._plant, self._context, q, v, self.STEP_RAD)
        J = self._plant.CalcJacobianTranslationalVelocity(self._context, JacobianWrtVariable.kV, self._tip, np.zeros(3),
                                                          self._palm, self._palm)
        return p, beta, J[:2]


def momentum_terms(plant: MultibodyPlant, context, q, v, step=FingerDynamics.STEP_RAD):
    """(p, β) of any plant at (q, v), leaving ``context`` at q: momentum M(q)v, N·m·s, and
    β = Cᵀ(q,v)v + τ_g(q), N·m (``FingerDynamics``), with Ṁv by a central difference of ``step`` rad."""
    q, v = np.asarray(q, float), np.asarray(v, float)
    plant.SetPositionsAndVelocities(context, np.concatenate([q, v]))
    p = plant.CalcMassMatrix(context) @ v
    beta = plant.CalcGravityGeneralizedForces(context) - plant.CalcBiasTerm(context)  # τ_g − C v
    speed = float(np.max(np.abs(v)))
    if speed > 0.0:  # Cᵀv = Ṁv − C v, with Ṁv = dM/dt v along the motion
        e = step / speed
        plant.SetPositions(context, q + e * v)
        ahead = plant.CalcMassMatrix(context)
        plant.SetPositions(context, q - e * v)
        beta += (ahead - plant.CalcMassMatrix(context)) @ v / (2.0 * e)
        plant.SetPositions(context, q)
    return p, beta
