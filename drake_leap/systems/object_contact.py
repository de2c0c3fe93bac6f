"""The grasped object as any model of ``object_models``: the Drake system that applies its force law.

Like ``spring_object.SpringContact`` (same ports), for the models beyond the paper's spring. A model with
internal state (the standard linear solid's and Burgers' dashpots) keeps it as Drake discrete state,
updated at the plant step: the dashpot displacements and the deformation at the last step, from which
the state now follows exactly (first-order hold). The force applied over a plant step is the model's
force at the step's midpoint (deformation, state and rate there), the quadrature of the continuous
law the explicitly applied force allows: evaluated at the step's start instead, the object would act
half a plant step late, which reads as a damping of −K·h/2 (2 % of the catalogue's Kelvin–Voigt c).

    @system
    name: ObjectContact
    input_ports:
    - body_poses
    - body_spatial_velocities
    output_ports:
    - spatial_force
    - contact_force
    - deformation
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from drake_leap.systems.lifetime import weak_method
from drake_leap.systems.spring_object import along_axis
from drake_leap.systems.object_models import (
    ObjectModel, hold_discretization, hunt_crossley_force, linear_force, state_space,
)


class ObjectContact(LeafSystem):
    """Applies the object's reaction to the fingertip through the plant's applied-spatial-force port.

    Ports:
        body_poses (input): the plant's body poses in the world.
        body_spatial_velocities (input): the plant's body spatial velocities in the world.
        spatial_force (output): list of ExternallyAppliedSpatialForce, on the fingertip body.
        contact_force (output): the pressing force applied over this plant step, N (cheat port).
        deformation (output): true deformation x, m (cheat port).
    """

    def __init__(self, *, model: ObjectModel, body_index, p_BTip, p_WContact, squeeze_axis_W, time_step,
                 retardation_cap=np.inf):
        super().__init__()
        self._model, self._h = model, float(time_step)
        self._space = state_space(model, retardation_cap)
        self._body = int(body_index)
        self._p_BTip = np.asarray(p_BTip, float)
        self._n_W = np.asarray(squeeze_axis_W, float)
        self._p, self._n = self._p_BTip.tolist(), self._n_W.tolist()
        self._n_dot_contact = float(self._n_W @ np.asarray(p_WContact, float))
        self._force = ExternallyAppliedSpatialForce()
        self._force.body_index = body_index
        self._force.p_BoBq_B = self._p_BTip
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._velocities = self.DeclareAbstractInputPort("body_spatial_velocities", AbstractValue.Make([SpatialVelocity()]))
        n = model.num_states
        if n:
            A, b = self._space[:2]
            self._step = hold_discretization(A, b, self._h)
            self._half = hold_discretization(A, b, 0.5 * self._h)
            self._memory = self.DeclareDiscreteState(n + 1)  # s at the last step, then x then
            self.DeclarePeriodicDiscreteUpdateEvent(self._h, 0.0, weak_method(self._update))
        self.DeclareAbstractOutputPort(
            "spatial_force", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]), weak_method(self._calc_spatial_force))
        self.DeclareVectorOutputPort("contact_force", 1, weak_method(self._calc_contact_force))
        self.DeclareVectorOutputPort("deformation", 1, weak_method(self._calc_deformation))

    def _kinematics(self, context):
        x, rate = along_axis(self._poses.Eval(context)[self._body], self._p, self._n,
                             self._velocities.Eval(context)[self._body])
        return x - self._n_dot_contact, rate

    def _state_now(self, context, x):
        memory = context.get_discrete_state(self._memory).value()
        s, x_prev = memory[:-1], memory[-1]
        Phi, G0, G1 = self._step
        return Phi @ s + G0 * x_prev + G1 * max(x, 0.0)

    def _contact_force(self, context):
        x, rate = self._kinematics(context)
        x_mid = x + 0.5 * self._h * rate
        if self._model.name == "hunt_crossley":
            return hunt_crossley_force(self._model, x_mid, rate)
        s_mid = np.zeros(0)
        if self._model.num_states:
            Phi, G0, G1 = self._half
            s_mid = Phi @ self._state_now(context, x) + G0 * max(x, 0.0) + G1 * max(x_mid, 0.0)
        return linear_force(self._space, s_mid, x_mid, rate)

    def _update(self, context, state):
        x, _ = self._kinematics(context)
        state.get_mutable_vector(self._memory).SetFromVector(np.append(self._state_now(context, x), max(x, 0.0)))

    def _calc_contact_force(self, context, output):
        output.SetAtIndex(0, self._contact_force(context))

    def _calc_deformation(self, context, output):
        output.SetAtIndex(0, self._kinematics(context)[0])

    def _calc_spatial_force(self, context, output):
        f = self._contact_force(context)
        self._force.F_Bq_W = SpatialForce(np.zeros(3), -f * self._n_W)
        output.set_value([self._force])
