"""Generalized-momentum disturbance observer: external joint torque and fingertip force.

With p = M(q) v the finger obeys ṗ = τ + Cᵀ(q,v) v − g(q) + τ_ext. The residual
r = K_O [p − p(0) − ∫(τ + Cᵀv − g + r) dt] is a first-order low-pass of τ_ext (ṙ = K_O(τ_ext − r)).
Discretised at the control period h, with the model terms integrated by the trapezoid rule (τ, as
measured at a tick, is the torque held over the tick just ended):

    r_k = (1 − K_O h) r_{k−1} + K_O [p_k − p_{k−1} − h τ_k − h (β_k + β_{k−1})/2],   β = Cᵀv − g.

The fingertip force is F = pinv(Jᵀ) r. The seed paper's eq. (12) writes C q̇ and eq. (14) J⁻¹; these
are the correct forms.

    @system
    name: MomentumObserver
    input_ports:
    - state
    - torque_measured
    output_ports:
    - external_torque
    - tip_force
"""

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_leap.systems.finger_model import FingerDynamics
from drake_leap.systems.torque_model import TorqueModel, joint_torque


def observer_step(r, momentum, momentum_prev, torque, beta, beta_prev, gain, period):
    """One update of the momentum residual r (external joint torque estimate), N·m."""
    a = gain * period
    return (1.0 - a) * r + gain * (momentum - momentum_prev - period * (torque + 0.5 * (beta + beta_prev)))


def tip_force(external_torque, jacobian):
    """Fingertip force in the finger plane from joint torques, N: F = pinv(Jᵀ) τ = (J Jᵀ)⁻¹ J τ."""
    return np.linalg.solve(jacobian @ jacobian.T, jacobian @ external_torque)


def check_observer_gain(gain, period):
    """Refuses K_O outside (0, 1/h]: the residual's lag 1 − K_O·h must not be negative. (The filter
    alone is stable up to K_O·h < 2, but beyond 1 it alternates sign every tick, and with the
    compensation fed back the finger oscillates: at 50 Hz, 80 and 99.99 1/s end at the 2 N force
    limit; 60 still converges.)"""
    if not (gain > 0 and gain * period <= 1.0 + 1e-12):
        raise ValueError(f"observer gain must be in (0, {1.0 / period:g}] 1/s at this rate (at most the rate), got {gain:g}")


class MomentumObserver(LeafSystem):
    """Discrete momentum observer at the control rate, reading only the finger block's contract ports.

    Ports:
        state (input): [q, v], rad, rad/s (6).
        torque_measured (input): motor torques applied (as measured), N·m (3); with a
            ``torque_model`` (a calibration) turned into the torque on the joints
            (``torque_model.joint_torque``).
        external_torque (output): τ̂_ext, N·m (3).
        tip_force (output): force of the environment on the fingertip, in the finger plane (x, y of the
            hand frame), N (2).
    """

    def __init__(self, plant, *, gain, period, torque_model: TorqueModel = None):
        super().__init__()
        check_observer_gain(gain, period)
        self._torque_model = None if torque_model is None or torque_model.is_identity else torque_model
        self._dynamics = FingerDynamics(plant)
        self._gain, self._period = float(gain), float(period)
        self._state = self.DeclareVectorInputPort("state", 6)
        self._torque = self.DeclareVectorInputPort("torque_measured", 3)
        self._r = self.DeclareDiscreteState(3)
        self._force = self.DeclareDiscreteState(2)
        self._memory = self.DeclareDiscreteState(6)  # momentum and β at the previous tick
        self._started = self.DeclareDiscreteState(1)  # 0 until the first tick has been remembered
        self.DeclareStateOutputPort("external_torque", self._r)
        self.DeclareStateOutputPort("tip_force", self._force)
        # Offset 0 like every other periodic event of the diagram (hold, loggers), so that all fire at
        # bit-identical times and see the same context; the first tick only remembers p and β.
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context, state):
        x = self._state.Eval(context)
        p, beta, J = self._dynamics.terms(x[:3], x[3:])
        state.get_mutable_vector(self._memory).SetFromVector(np.concatenate([p, beta]))
        state.get_mutable_vector(self._started).SetAtIndex(0, 1.0)
        if not context.get_discrete_state(self._started).GetAtIndex(0):
            return
        memory = context.get_discrete_state(self._memory).value()
        torque = self._torque.Eval(context)
        if self._torque_model is not None:
            torque = joint_torque(torque, x[3:], self._torque_model)
        r = observer_step(
            context.get_discrete_state(self._r).value(), p, memory[:3], torque,
            beta, memory[3:], self._gain, self._period,
        )
        state.get_mutable_vector(self._r).SetFromVector(r)
        state.get_mutable_vector(self._force).SetFromVector(tip_force(r, J))
