"""Recursive least squares with exponential forgetting: object stiffness from force and deformation.

The regression is y = K φ: y the observed pressing force (the observer's fingertip force, along the
squeeze axis), φ the deformation from forward kinematics of the measured joint angles, relative to the
contact configuration. The observer's force is a first-order lag of the true force, so φ is passed
through the same lag (and the same trapezoid over each tick); this removes the bias of ≈ ẋ/(K_O x)
that otherwise delays the estimate while x is small.

Updates are gated on φ ≥ ``min_deformation``: without contact the covariance would grow by 1/λ every
tick and overflow (wind-up); gated, it stays where it was and the estimator stays ready.

The uncertainty: with information I = Σ λ^(k−i) φᵢ² (so P = 1/I) the forgetting estimate's variance
under white residuals of variance σ² is σ² P² Σ λ^(2(k−i)) φᵢ². σ² is estimated from the a-priori
residuals (each divided by 1 + φᵀPφ/λ, its own variance factor) with the same forgetting, and the 95 %
interval uses Student's t with the memory's effective number of samples less one as degrees of
freedom (n = (Σw)²/Σw²: 3 at λ = 0.5). Two biases no residual shows are added to the half-width as
bounds (and as uniform errors, bound/√3, to the standard error): the deformation resolution δx (one
encoder count at the tip on a hand, 0 in the ideal simulation: the contact origin is known to ±δx,
which biases K̂ by up to K̂·δx/φ), and a rate-dependent force the spring model leaves out (the object's
viscosity, the observer's residual lag), up to K̂·τ_m·|φ̇|/φ with τ_m = ``model_time``: while pressing
it is of the order of the estimate's own drift; in a hold it vanishes. A third bound is force the
observer sees that is not the object's, up to F_u (``unmodelled_force``): on real motors, gearbox
friction stuck at zero velocity, which no model predicts; it biases K̂ by up to F_u/φ.

    @system
    name: StiffnessEstimator
    input_ports:
    - state
    - tip_force
    output_ports:
    - stiffness
    - covariance
    - deformation
    - stiffness_standard_error
    - stiffness_interval
"""

from dataclasses import dataclass, replace

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_leap.systems.finger_model import FingerGeometry, forward_kinematics, squeeze_axis
from drake_leap.systems.lifetime import weak_method
from drake_leap.systems.observer import measured_tick


def rls_update(theta, P, phi, y, forgetting):
    """One RLS step with exponential forgetting (paper eq. 15-19); returns (theta, P).

    θ and φ are vectors of the regressor's size, P the square covariance matrix.
    """
    theta, P, phi = np.atleast_1d(theta), np.atleast_2d(P), np.atleast_1d(phi)
    denominator = forgetting + phi @ P @ phi
    gain = P @ phi / denominator
    theta = theta + gain * (y - phi @ theta)
    if P.shape == (1, 1):  # the same P, as P/(λ + φPφ): (P − gφP)/λ divides a cancellation by λ (inf at λ ≪ 1)
        return theta, P / denominator
    P = (P - np.outer(gain, phi @ P)) / forgetting
    return theta, P


# Student's t, 97.5 % quantile, by degrees of freedom (interpolated in 1/ν between these).
_T975 = ((1, 12.706), (2, 4.303), (3, 3.182), (4, 2.776), (5, 2.571), (6, 2.447), (8, 2.306), (10, 2.228),
         (15, 2.131), (20, 2.086), (30, 2.042), (60, 2.000), (120, 1.980), (np.inf, 1.960))
_T_INV_NU = np.array([1.0 / nu for nu, _ in _T975])[::-1]
_T_VALUE = np.array([t for _, t in _T975])[::-1]


def t975(dof):
    """Student's t 97.5 % quantile for ``dof`` (≥ 1) degrees of freedom, to 3 digits."""
    return float(np.interp(1.0 / max(dof, 1.0), _T_INV_NU, _T_VALUE))


def statistics_update(stats, phi, residual, P_prior, forgetting):
    """Accumulators of the interval after one learning tick: stats = [Σλ²ʲφ², Σλʲẽ², Σλʲ, Σλ²ʲ] (j ticks
    ago), ẽ the a-priori residual normalised by its own variance factor (1 + φᵀP φ/λ)^½."""
    lam, lam2 = forgetting, forgetting * forgetting
    scaled2 = residual * residual / (1.0 + phi * phi * P_prior / lam)
    return np.array([lam2 * stats[0] + phi * phi, lam * stats[1] + scaled2, lam * stats[2] + 1.0, lam2 * stats[3] + 1.0])


def stiffness_interval(theta, P, phi, rate, stats, resolution=0.0, model_time=0.0, unmodelled_force=0.0):
    """(standard error, low, high) of K̂, N/m, 95 %: from the residual noise (forgetting least squares'
    variance σ² P² Σλ²ʲφ², t with n_eff − 1 dof), plus the bounds of the resolution and rate biases
    (φ̇ = ``rate``, m/s). Infinite until two samples have been learnt."""
    n_eff = stats[2] * stats[2] / stats[3] if stats[3] > 0 else 0.0
    if n_eff <= 1.0 + 1e-9 or phi <= 0.0:
        return np.inf, -np.inf, np.inf
    noise2 = stats[1] / stats[2] * n_eff / (n_eff - 1.0)
    statistical = np.sqrt(noise2 * P * P * stats[0])
    bias = (abs(theta) * (resolution + model_time * abs(rate)) + unmodelled_force) / phi
    half = t975(n_eff - 1.0) * statistical + bias
    return float(np.hypot(statistical, bias / np.sqrt(3.0))), theta - half, theta + half


def relative_half_width(theta, low, high):
    """Half-width of the interval over the estimate (inf if the estimate is not positive)."""
    return 0.5 * (high - low) / theta if theta > 0 and np.isfinite(high - low) else np.inf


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
    min_deformation, m, below which nothing is learnt; initial_covariance P₀, also P's upper bound;
    deformation_resolution δx, m, model_time τ_m, s, and unmodelled_force F_u, N, of the interval's
    bias bounds."""

    forgetting: float
    observer_gain: float
    period: float
    min_deformation: float = 5e-5
    initial_covariance: float = 1e12
    deformation_resolution: float = 0.0
    model_time: float = 0.01
    unmodelled_force: float = 0.0


def initial_estimate(settings: EstimatorSettings):
    """(θ, P, φ, stats, interval) before the first tick: no knowledge, the largest covariance, nothing
    lagged or learnt yet, an infinite interval."""
    return np.zeros(1), np.array([[settings.initial_covariance]]), np.zeros(1), np.zeros(4), (np.inf, -np.inf, np.inf)


def deformation(q, contact_configuration, geometry: FingerGeometry):
    """Deformation along the squeeze axis from forward kinematics of the joint angles q, m."""
    q0 = np.asarray(contact_configuration, float)
    return float(squeeze_axis(q0) @ (forward_kinematics(q, geometry) - forward_kinematics(q0, geometry)))


def estimator_step(theta, P, phi, stats, interval, x_prev, x, force, settings: EstimatorSettings):
    """One tick: learn from the force observed now (which the observer computed a tick ago) paired with
    the regressor φ (the lagged deformation) of that tick, then lag the deformation x measured now.
    ``interval`` is (standard error, low, high) of K̂, N/m, kept from the last tick that learnt.

    Returns:
        (θ, P, φ, stats, interval) after the tick.
    """
    phi_next = lag_step(phi, x, x_prev, settings.observer_gain, settings.period)
    if phi[0] >= settings.min_deformation and np.isfinite(force):
        residual, P_prior = force - float(phi[0] * theta[0]), float(P[0, 0])
        theta, P = rls_update(theta, P, phi, force, settings.forgetting)
        P = np.minimum(P, settings.initial_covariance)
        stats = statistics_update(stats, float(phi[0]), residual, P_prior, settings.forgetting)
        rate = float(phi_next[0] - phi[0]) / settings.period
        interval = stiffness_interval(float(theta[0]), float(P[0, 0]), float(phi[0]), rate, stats,
                                      settings.deformation_resolution, settings.model_time, settings.unmodelled_force)
    return theta, P, phi_next, stats, interval


class ContactEstimator(LeafSystem):
    """What every estimator of the object reads: the joints and the observer's force on the fingertip.

    Ports:
        state (input): [q, v], rad, rad/s (6); q gives the deformation.
        tip_force (input): observer's force of the object on the fingertip, finger plane of H, N (2);
            or, where ``FORCE_INPUT`` says so, pressing_force: the observer's along the squeeze axis, N (1).
        reading_interval (input, optional): the time since the last tick's reading, s (1), for the lag
            matched to the observer's (``MomentumObserver.tick``); unconnected, the period.
    """

    FORCE_INPUT = "tip_force"

    def __init__(self, *, contact_configuration, geometry: FingerGeometry, settings: EstimatorSettings):
        super().__init__()
        if self.FORCE_INPUT not in ("tip_force", "pressing_force"):
            raise ValueError(f"force input {self.FORCE_INPUT!r} is neither tip_force nor pressing_force")
        self._q0 = np.asarray(contact_configuration, float)
        self._geometry, self._n, self._settings = geometry, squeeze_axis(self._q0), settings
        self._tip0 = forward_kinematics(self._q0, geometry)  # ``deformation``'s, once
        self._state = self.DeclareVectorInputPort("state", 6)
        self._force = self.DeclareVectorInputPort(self.FORCE_INPUT, 2 if self.FORCE_INPUT == "tip_force" else 1)
        self._reading_interval = self.DeclareVectorInputPort("reading_interval", 1)

    def tick_settings(self, context):
        """The settings with this tick's measured interval as the period, where one is connected (as the
        observer takes it: ``observer.measured_tick``), else the settings themselves."""
        if not self._reading_interval.HasValue(context):
            return self._settings
        return replace(self._settings, period=measured_tick(self._reading_interval.Eval(context)[0], self._settings.observer_gain))

    def deformation_now(self, context):
        """The deformation at the tick, m (``deformation``)."""
        return float(self._n @ (forward_kinematics(self._state.Eval(context)[:3], self._geometry) - self._tip0))

    def pressing_force(self, context):
        """The observed force pressing along the squeeze axis, N."""
        force = self._force.Eval(context)
        return float(force[0]) if self.FORCE_INPUT == "pressing_force" else -float(self._n @ force)


class StiffnessEstimator(ContactEstimator):
    """Discrete RLS stiffness estimator at the control rate.

    Ports:
        state (input): [q, v], rad, rad/s (6); only q is used.
        tip_force (input): observer's force of the object on the fingertip, finger plane of H, N (2).
        stiffness (output): estimate K̂, N/m (1).
        covariance (output): RLS covariance of K̂, P[0, 0] (1).
        deformation (output): deformation x along the squeeze axis now, from the state input, m (1).
        stiffness_standard_error (output): standard error of K̂, N/m (1; inf before two samples).
        stiffness_interval (output): its 95 % interval [low, high], N/m (2).
    """

    def __init__(self, *, contact_configuration, geometry: FingerGeometry, settings: EstimatorSettings):
        check_forgetting(settings.forgetting)
        super().__init__(contact_configuration=contact_configuration, geometry=geometry, settings=settings)
        theta, P, phi, stats, interval = initial_estimate(settings)
        self._theta = self.DeclareDiscreteState(theta)
        self._P = self.DeclareDiscreteState(P.ravel())
        self._x = self.DeclareDiscreteState(1)  # deformation at the previous tick
        self._phi = self.DeclareDiscreteState(phi)  # regressor matched to the force now observed
        self._started = self.DeclareDiscreteState(1)  # 0 until the first tick has been remembered
        self.DeclareStateOutputPort("stiffness", self._theta)
        self.DeclareStateOutputPort("covariance", self._P)
        self._deformation = self.DeclareVectorOutputPort("deformation", 1, weak_method(self._calc_deformation),
                                                         prerequisites_of_calc={self._state.ticket()})
        self._stats = self.DeclareDiscreteState(stats)
        self._interval = self.DeclareDiscreteState(np.array(interval))  # standard error, low, high
        self.DeclareVectorOutputPort("stiffness_standard_error", 1, weak_method(self._calc_standard_error),
                                     prerequisites_of_calc={self.discrete_state_ticket(self._interval)})
        self.DeclareVectorOutputPort("stiffness_interval", 2, weak_method(self._calc_interval),
                                     prerequisites_of_calc={self.discrete_state_ticket(self._interval)})
        # Offset 0, in step with the observer; the first tick only remembers the deformation.
        self.DeclarePeriodicDiscreteUpdateEvent(settings.period, 0.0, self._update)

    def _calc_standard_error(self, context, output):
        output.SetAtIndex(0, context.get_discrete_state(self._interval).GetAtIndex(0))

    def _calc_interval(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._interval).value()[1:])

    def _calc_deformation(self, context, output):
        output.SetAtIndex(0, self.deformation_now(context))

    def _update(self, context, state):
        x = float(self._deformation.Eval(context)[0])  # cached: the log reads it at the same tick
        state.get_mutable_vector(self._x).SetAtIndex(0, x)
        state.get_mutable_vector(self._started).SetAtIndex(0, 1.0)
        if not context.get_discrete_state(self._started).GetAtIndex(0):
            return
        theta, P, phi, stats, interval = estimator_step(
            context.get_discrete_state(self._theta).value(), context.get_discrete_state(self._P).value().reshape(1, 1),
            context.get_discrete_state(self._phi).value(), context.get_discrete_state(self._stats).value(),
            context.get_discrete_state(self._interval).value(), context.get_discrete_state(self._x).GetAtIndex(0),
            x, self.pressing_force(context), self.tick_settings(context),
        )
        state.get_mutable_vector(self._theta).SetFromVector(np.ravel(theta))
        state.get_mutable_vector(self._P).SetFromVector(np.ravel(P))
        state.get_mutable_vector(self._phi).SetFromVector(phi)
        state.get_mutable_vector(self._stats).SetFromVector(stats)
        state.get_mutable_vector(self._interval).SetFromVector(np.asarray(interval))
