"""The grasped object: a unilateral linear spring between the fingertip and the frozen thumb.

The object pushes back on the fingertip with F = K·max(0, x) along the squeeze axis, where x is how far
the fingertip has moved along that axis past the contact point. Its far side rests on the rigid thumb,
so only K enters the physics; the diameter places the thumb.

    @system
    name: SpringContact
    input_ports:
    - body_poses
    output_ports:
    - spatial_force
    - contact_force
    - deformation
"""

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from drake_leap.systems.lifetime import weak_method


@dataclass(frozen=True)
class SpringObject:
    """An object of the paper's Table I (true stiffness from its test rig) or a user-given one."""

    name: str
    stiffness_n_per_mm: float
    diameter_mm: float
    paper_estimate_n_per_mm: float | None = None  # Table II, simulation column

    @property
    def stiffness(self):
        """K in N/m."""
        return self.stiffness_n_per_mm * 1e3


OBJECTS = {
    o.name: o
    for o in (
        SpringObject("lemon", 0.079, 36, 0.079),
        SpringObject("mango", 0.034, 46, 0.035),
        SpringObject("orange", 0.075, 61, 0.075),
        SpringObject("potato", 0.119, 37, 0.119),
        SpringObject("tomato", 0.036, 40, 0.037),
        SpringObject("sponge_ball", 0.023, 70, 0.024),
    )
}


def lookup_object(name: str) -> SpringObject:
    """The Table I object called ``name`` ("Sponge Ball", "sponge-ball" and "sponge_ball" alike)."""
    key = name.strip().lower().replace(" ", "_").replace("-", "_")
    if key not in OBJECTS:
        raise ValueError(f"unknown object '{name}' (known: {', '.join(OBJECTS)})")
    return OBJECTS[key]


def spring_force(stiffness, deformation):
    """Pressing force of a unilateral spring, N: K·max(0, x)."""
    return stiffness * max(0.0, deformation)


class SpringContact(LeafSystem):
    """Applies the object's reaction to the fingertip through the plant's applied-spatial-force port.

    Ports:
        body_poses (input): the plant's body poses in the world.
        spatial_force (output): list of ExternallyAppliedSpatialForce, on the fingertip body.
        contact_force (output): true pressing force K·max(0, x), N (cheat port, for tests).
        deformation (output): true deformation x, m (cheat port, for tests).
    """

    def __init__(self, *, stiffness, body_index, p_BTip, p_WContact, squeeze_axis_W):
        super().__init__()
        self._K = float(stiffness)
        self._body = int(body_index)
        self._p_BTip = np.asarray(p_BTip, float)
        self._n_W = np.asarray(squeeze_axis_W, float)
        self._n_dot_contact = float(self._n_W @ np.asarray(p_WContact, float))
        self._force = ExternallyAppliedSpatialForce()  # reused: only its force changes per step
        self._force.body_index = body_index
        self._force.p_BoBq_B = self._p_BTip
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareAbstractOutputPort(
            "spatial_force", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]), weak_method(self._calc_spatial_force)
        )
        self.DeclareVectorOutputPort("contact_force", 1, weak_method(self._calc_contact_force))
        self.DeclareVectorOutputPort("deformation", 1, weak_method(self._calc_deformation))

    def _deformation(self, context):
        X_WB = self._poses.Eval(context)[self._body]
        return float(self._n_W @ X_WB.multiply(self._p_BTip)) - self._n_dot_contact

    def _calc_contact_force(self, context, output):
        output.SetAtIndex(0, spring_force(self._K, self._deformation(context)))

    def _calc_deformation(self, context, output):
        output.SetAtIndex(0, self._deformation(context))

    def _calc_spatial_force(self, context, output):
        f = spring_force(self._K, self._deformation(context))
        self._force.F_Bq_W = SpatialForce(np.zeros(3), -f * self._n_W)
        output.set_value([self._force])
