"""The grasped object: a unilateral Kelvin–Voigt contact between the fingertip and the frozen thumb.

The object pushes back on the fingertip with F = max(0, K·x + b·ẋ) while x > 0 (never pulls), along the
squeeze axis, where x is how far the fingertip has moved along that axis past the contact point. Its
far side rests on the rigid thumb, so only K and b enter the physics; the diameter places the thumb.

The damping is b = K·τ with τ the retardation time (default ``RETARDATION_TIME_S``). Why it is there:
a lossless spring pressed by a finger that is itself lossless conserves energy, and any feedback
sampled and held at the control period pumps energy into a contact mode whose period is near or
below it (for a held position feedback the product of the mode's two eigenvalues is
1 + k/K·(1 − cos ωh) ≥ 1; for velocity feedback it exceeds 1 whenever ωh mod 2π ∈ (π, 2π)). Every real
object dissipates (fruit tissue has retardation times of tens of ms; a wooden ball rebounds with a
restitution well below 1); 5 ms is a small, conservative share of that. It vanishes at rest, so the
stiffness found in a hold is the spring's.

    @system
    name: SpringContact
    input_ports:
    - body_poses
    - body_spatial_velocities
    output_ports:
    - spatial_force
    - contact_force
    - deformation
"""

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from drake_leap.systems.lifetime import weak_method


RETARDATION_TIME_S = 5e-3


@dataclass(frozen=True)
class SpringObject:
    """An object of the paper's Table I (true stiffness from its test rig) or a user-given one."""

    name: str
    stiffness_n_per_mm: float
    diameter_mm: float
    paper_estimate_n_per_mm: float | None = None  # Table II, simulation column
    retardation_time_s: float = RETARDATION_TIME_S  # Kelvin–Voigt damping over stiffness, b = K·τ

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


# What this simulator calls rigid (a wooden ball): 100 N/mm, about the stiffness of the finger's own
# links and the stiffest contact the plant integrates at a few hundred sub-steps per control tick. At the
# 2 N force limit it gives 0.02 mm, a sixth of one encoder count at the tip: to this hand it is rigid.
RIGID = SpringObject("rigid", 100.0, 50.0)


def lookup_object(name: str) -> SpringObject:
    """The Table I object called ``name`` ("Sponge Ball", "sponge-ball" and "sponge_ball" alike), or
    ``rigid`` (``RIGID``)."""
    key = name.strip().lower().replace(" ", "_").replace("-", "_")
    if key == RIGID.name:
        return RIGID
    if key not in OBJECTS:
        raise ValueError(f"unknown object '{name}' (known: {', '.join(OBJECTS)}, {RIGID.name})")
    return OBJECTS[key]


def spring_force(stiffness, deformation, damping=0.0, rate=0.0):
    """Pressing force of a unilateral Kelvin–Voigt contact, N: max(0, K·x + b·ẋ) for x > 0, else 0."""
    if deformation <= 0.0:
        return 0.0
    return max(0.0, stiffness * deformation + damping * rate)


def along_axis(X_WB, p_B, n_W, V_WB=None):
    """Where the body-fixed point ``p_B`` (body frame, m) of a body at pose ``X_WB`` is along the unit
    axis ``n_W`` (world, as a list), m, and, given the body's spatial velocity ``V_WB``, how fast it
    moves along it, m/s (else None). Plain floats: it runs at every plant step, where Drake's
    RigidTransform and SpatialVelocity arithmetic from Python costs five times more."""
    (a, b, c, t0), (d, e, f, t1), (g, h, i, t2) = X_WB.GetAsMatrix34().tolist()
    p0, p1, p2 = p_B
    r0, r1, r2 = a * p0 + b * p1 + c * p2, d * p0 + e * p1 + f * p2, g * p0 + h * p1 + i * p2  # R_WB p_B
    n0, n1, n2 = n_W
    position = n0 * (r0 + t0) + n1 * (r1 + t1) + n2 * (r2 + t2)
    if V_WB is None:
        return position, None
    w0, w1, w2, v0, v1, v2 = V_WB.get_coeffs().tolist()  # the point's velocity is v + ω × r
    return position, n0 * (v0 + w1 * r2 - w2 * r1) + n1 * (v1 + w2 * r0 - w0 * r2) + n2 * (v2 + w0 * r1 - w1 * r0)


def stable_plant_step(stiffness, damping, mass, period, max_step):
    """The largest plant step, s, that divides ``period`` into whole sub-steps, is at most ``max_step``
    and integrates the contact (stiffness K, N/m, damping b, N·s/m, on the fingertip's effective mass
    m, kg, along the squeeze axis) with margin: ω·h ≤ 0.3 and b·h/m ≤ 0.5, since the plant applies the
    object's force explicitly (stable only for ω·h < 2 and b·h/m < 2)."""
    limit = min(max_step, 0.3 / np.sqrt(stiffness / mass), 0.5 * mass / damping if damping > 0 else np.inf)
    return period / int(np.ceil(period / limit - 1e-9))


class SpringContact(LeafSystem):
    """Applies the object's reaction to the fingertip through the plant's applied-spatial-force port.

    Ports:
        body_poses (input): the plant's body poses in the world.
        spatial_force (output): list of ExternallyAppliedSpatialForce, on the fingertip body.
        contact_force (output): true pressing force max(0, K·x + b·ẋ), N (cheat port, for tests).
        deformation (output): true deformation x, m (cheat port, for tests).
    """

    def __init__(self, *, stiffness, body_index, p_BTip, p_WContact, squeeze_axis_W, damping=0.0):
        super().__init__()
        self._K, self._b = float(stiffness), float(damping)
        self._body = int(body_index)
        self._p_BTip = np.asarray(p_BTip, float)
        self._n_W = np.asarray(squeeze_axis_W, float)
        self._p, self._n = self._p_BTip.tolist(), self._n_W.tolist()
        self._n_dot_contact = float(self._n_W @ np.asarray(p_WContact, float))
        self._force = ExternallyAppliedSpatialForce()  # reused: only its force changes per step
        self._force.body_index = body_index
        self._force.p_BoBq_B = self._p_BTip
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._velocities = self.DeclareAbstractInputPort("body_spatial_velocities", AbstractValue.Make([SpatialVelocity()]))
        self.DeclareAbstractOutputPort(
            "spatial_force", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]), weak_method(self._calc_spatial_force)
        )
        self.DeclareVectorOutputPort("contact_force", 1, weak_method(self._calc_contact_force))
        self.DeclareVectorOutputPort("deformation", 1, weak_method(self._calc_deformation))

    def _deformation(self, context):
        return along_axis(self._poses.Eval(context)[self._body], self._p, self._n)[0] - self._n_dot_contact

    def _contact_force(self, context):
        X_WB = self._poses.Eval(context)[self._body]
        x = along_axis(X_WB, self._p, self._n)[0] - self._n_dot_contact
        if x <= 0.0 or self._b == 0.0:
            return spring_force(self._K, x)
        _, rate = along_axis(X_WB, self._p, self._n, self._velocities.Eval(context)[self._body])
        return spring_force(self._K, x, self._b, rate)

    def _calc_contact_force(self, context, output):
        output.SetAtIndex(0, self._contact_force(context))

    def _calc_deformation(self, context, output):
        output.SetAtIndex(0, self._deformation(context))

    def _calc_spatial_force(self, context, output):
        f = self._contact_force(context)
        self._force.F_Bq_W = SpatialForce(np.zeros(3), -f * self._n_W)
        output.set_value([self._force])
