"""Recursive least squares with exponential forgetting: object stiffness from force and deformation.

The regression is y = K φ: y the observed pressing force (the observer's fingertip force, along the
squeeze axis), φ the deformation from forward kinematics of the measured joint angles, relative to the
contact configuration. The observer's force is a first-order lag of the true force, so φ is passed
through the same lag (and the same trapezoid over each tick); this removes the bias of ≈ ẋ/(K_O x)
that otherwise delays the estimate while x is small.

Updates are gated on φ ≥ ``min_deformation``: without contact the covariance would grow by 1/λ every
tick and overflow (wind-up); gated, it stays where it was and the estimator stays ready.

    @system
    name: StiffnessEstimator
    input_ports:
    - state
    - tip_force
    output_ports:
    - stiffness
    - covariance
    - deformation
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_leap.systems.finger_model import FingerGeometry, forward_kinematics, squeeze_axis
from drake_leap.systems.lifetime import weak_method


def rls_update(theta, P, phi, y, forgetting):
    """One RLS step with exponential forgetting (paper eq. 15-19); returns (theta, P).

    θ and φ are vectors of the regressor's size, P the square covariance matrix.
    """
    theta, P, phi = np.atleast_1d(theta), np.atleast_2d(P), np.atleast_1d(phi)
    gain = P @ phi / (forgetting + phi @ P @ phi)
    theta = theta + gain * (y - phi @ theta)
    P = (P - np.outer(gain, phi @ P)) / forgetting
    return theta, P


def lag_step(filtered, sample, sample_prev, gain, period):
    """The observer's own first-order lag, applied to a signal sampled at the ticks (trapezoid per tick)."""
    a = gain * period
    return (1.0 - a) * filtered + a * 0.5 * (sample + sample_prev)


def check_forgetting(forgetting):
    if not 0.0 < forgetting <= 1.0:
        raise ValueError(f"forgetting factor must be in (0, 1], got {forgetting:g}")


@dataclass(frozen=True)
class EstimatorSettings:
    """forgetting λ; observer_gain K_O, 1/s, and period h, s, of the lag matched to the observer;
    min_deformation, m, below which nothing is learnt; initial_covariance P₀, also P's upper bound."""

    forgetting: float
    observer_gain: float
    period: float
    min_deformation: float = 5e-5
    initial_covariance: float = 1e12


def initial_estimate(settings: EstimatorSettings):
    """(θ, P, φ) before the first tick: no knowledge, the largest covariance, nothing lagged yet."""
    return np.zeros(1), np.array([[settings.initial_covariance]]), np.zeros(1)


def deformation(q, contact_configuration, geometry: FingerGeometry):
    """Deformation along the squeeze axis from forward kinematics of the joint angles q, m."""
    q0 = np.asarray(contact_configuration, float)
    return float(squeeze_axis(q0) @ (forward_kinematics(q, geometry) - forward_kinematics(q0, geometry)))


def estimator_step(theta, P, phi, x_prev, x, force, settings: EstimatorSettings):
    """One tick: learn from the force observed now (which the observer computed a tick ago) paired with
    the regressor φ (the lagged deformation) of that tick, then lag the deformation x measured now.

    Returns:
        (θ, P, φ) after the tick.
    """
    if phi[0] >= settings.min_deformation and np.isfinite(force):
        theta, P = rls_update(theta, P, phi, force, settings.forgetting)
        P = np.minimum(P, settings.initial_covariance)
    return theta, P, lag_step(phi, x, x_prev, settings.observer_gain, settings.period)


class StiffnessEstimator(LeafSystem):
    """Discrete RLS stiffness estimator at the control rate.

    Ports:
        state (input): [q, v], rad, rad/s (6); only q is used.
        tip_force (input): observer's force of the object on the fingertip, finger plane of H, N (2).
        stiffness (output): estimate K̂, N/m (1).
        covariance (output): RLS covariance of K̂, P[0, 0] (1).
        deformation (output): deformation x along the squeeze axis now, from the state input, m (1).
    """

    def __init__(self, *, contact_configuration, geometry: FingerGeometry, settings: EstimatorSettings):
        super().__init__()
        check_forgetting(settings.forgetting)
        self._q0 = np.asarray(contact_configuration, float)
        self._geometry, self._n, self._settings = geometry, squeeze_axis(self._q0), settings
        self._state = self.DeclareVectorInputPort("state", 6)
        self._force = self.DeclareVectorInputPort("tip_force", 2)
        theta, P, phi = initial_estimate(settings)
        self._theta = self.DeclareDiscreteState(theta)
        self._P = self.DeclareDiscreteState(P.ravel())
        self._x = self.DeclareDiscreteState(1)  # deformation at the previous tick
        self._phi = self.DeclareDiscreteState(phi)  # regressor matched to the force now observed
        self._started = self.DeclareDiscreteState(1)  # 0 until the first tick has been remembered
        self.DeclareStateOutputPort("stiffness", self._theta)
        self.DeclareStateOutputPort("covariance", self._P)
        self.DeclareVectorOutputPort("deformation", 1, weak_method(self._calc_deformation),
                                     prerequisites_of_calc={self._state.ticket()})
        # Offset 0, in step with the observer; the first tick only remembers the deformation.
        self.DeclarePeriodicDiscreteUpdateEvent(settings.period, 0.0, self._update)

    def _calc_deformation(self, context, output):
        output.SetAtIndex(0, deformation(self._state.Eval(context)[:3], self._q0, self._geometry))

    def _update(self, context, state):
        x = deformation(self._state.Eval(context)[:3], self._q0, self._geometry)
        state.get_mutable_vector(self._x).SetAtIndex(0, x)
        state.get_mutable_vector(self._started).SetAtIndex(0, 1.0)
        if not context.get_discrete_state(self._started).GetAtIndex(0):
            return
        theta, P, phi = estimator_step(
            context.get_discrete_state(self._theta).value(), context.get_discrete_state(self._P).value().reshape(1, 1),
            context.get_discrete_state(self._phi).value(), context.get_discrete_state(self._x).GetAtIndex(0),
            x, -float(self._n @ self._force.Eval(context)), self._settings,
        )
        state.get_mutable_vector(self._theta).SetFromVector(np.ravel(theta))
        state.get_mutable_vector(self._P).SetFromVector(np.ravel(P))
        state.get_mutable_vector(self._phi).SetFromVector(phi)
