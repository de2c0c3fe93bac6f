"""Online Hunt–Crossley estimation: k, n and α of F = k xⁿ (1 + (3/2) α ẋ) tick by tick.

For a fixed exponent n the law is linear in θ = (k, (3/2) k α) on the regressors xⁿ and xⁿ ẋ, so a bank
of recursive least-squares filters, one per exponent of a grid (``EXPONENTS``), each on its regressors
as the observer shows them (``model_fits``: the tick means, xⁿ by the trapezoid and xⁿẋ exactly as
Δxⁿ⁺¹/((n+1)h), through the observer's lag), fits every candidate exactly and at once. Each filter
accumulates its a-priori residuals; the exponent is the minimum of a parabola through the best grid
point and its neighbours, and k and α are interpolated there. One stage, all three parameters each
tick, no linearisation of xⁿ: a multiple-model form of the single-stage identification of Haddadi &
Hashtrudi-Zaad (T-RO 2012), whose one-stage idea it shares. Updates are gated on the deformation, as
the linear estimator's are. The batch fit (``model_fits.fit``) refines it at the end of a trial.

    @system
    name: HuntCrossleyEstimator
    input_ports:
    - state
    - tip_force
    output_ports:
    - hunt_crossley_parameters
"""

import numpy as np
from drake_leap.systems.estimator import ContactEstimator, EstimatorSettings
from drake_leap.systems.finger_model import FingerGeometry
from drake_leap.systems.lifetime import weak_method

EXPONENTS = np.round(np.arange(0.8, 2.41, 0.05), 2)
REFERENCE_DEPTH_M = 5e-3  # the regressors are in units of this depth's power: O(1), so one covariance serves all
_PER_FILTER = 9  # lagged regressors (2), θ (2), P (4), accumulated squared residual (1)


def bank_initial(covariance=1e10):
    """The bank before the first tick: per exponent, nothing lagged or learnt, a large covariance
    (θ is in N and N·s/m: the force at the reference depth, and its rate part)."""
    one = np.concatenate([np.zeros(4), (covariance * np.eye(2)).ravel(), [0.0]])
    return np.tile(one, len(EXPONENTS))


def bank_step(bank, x_prev, x, force, phi_gate, settings: EstimatorSettings):
    """One tick of every filter at once: learn the force now observed against the lagged regressors
    (paired as the linear estimator pairs them, ``estimator.estimator_step``), gated on the lagged
    deformation ``phi_gate`` (m); then lag this tick's regressors. Returns the new bank."""
    h, a = settings.period, settings.observer_gain * settings.period
    x_prev, x = max(x_prev, 0.0) / REFERENCE_DEPTH_M, max(x, 0.0) / REFERENCE_DEPTH_M
    rows = bank.reshape(len(EXPONENTS), _PER_FILTER).copy()
    phi, theta, P = rows[:, :2], rows[:, 2:4], rows[:, 4:8].reshape(-1, 2, 2)
    if phi_gate >= settings.min_deformation and np.isfinite(force):
        residual = force - np.sum(phi * theta, axis=1)
        P_phi = np.einsum("nij,nj->ni", P, phi)
        denominator = 1.0 + np.sum(phi * P_phi, axis=1)  # λ = 1: the whole contact
        gain = P_phi / denominator[:, None]
        rows[:, 2:4] = theta + gain * residual[:, None]
        rows[:, 4:8] = (P - np.einsum("ni,nj->nij", gain, P_phi)).reshape(-1, 4)
        rows[:, 8] += residual * residual / denominator
    n = EXPONENTS
    # x in reference depths: xⁿ and Δxⁿ⁺¹/((n+1)h) times x_ref, so that θ₂ stays 3/2 k α x_refⁿ.
    sample = np.column_stack([0.5 * (x ** n + x_prev ** n), REFERENCE_DEPTH_M * (x ** (n + 1) - x_prev ** (n + 1)) / ((n + 1) * h)])
    rows[:, :2] = (1.0 - a) * phi + a * sample
    return rows.ravel()


def bank_estimate(bank):
    """(k N/mⁿ, n, α s/m) of the bank now: the exponent at the minimum of the parabola through the
    best filter's accumulated residual and its neighbours', the force at the reference depth and its
    rate part interpolated there by the parabola through the same three filters."""
    rows = bank.reshape(len(EXPONENTS), _PER_FILTER)
    costs = rows[:, 8]
    i = int(np.clip(np.argmin(costs), 1, len(EXPONENTS) - 2))
    c0, c1, c2 = costs[i - 1: i + 2]
    curvature = c0 - 2 * c1 + c2
    u = float(np.clip(0.5 * (c0 - c2) / curvature, -1.0, 1.0)) if curvature > 0 else 0.0
    # θ there by the parabola through the three filters' (Lagrange, u in grid steps from the best).
    weights = np.array([0.5 * u * (u - 1.0), 1.0 - u * u, 0.5 * u * (u + 1.0)])
    theta = weights @ rows[i - 1: i + 2, 2:4]
    step = u
    n = EXPONENTS[i] + step * (EXPONENTS[1] - EXPONENTS[0])
    if theta[0] <= 0:
        return 0.0, float(n), 0.0
    return float(theta[0] / REFERENCE_DEPTH_M ** n), float(n), float(theta[1] / (1.5 * theta[0]))


class HuntCrossleyEstimator(ContactEstimator):
    """The bank at the control rate.

    Ports:
        state (input): [q, v], rad, rad/s (6); only q is used.
        tip_force (input): observer's force of the object on the fingertip, finger plane of H, N (2).
        hunt_crossley_parameters (output): (k N/mⁿ, n, α s/m) now (3; zeros before contact).
    """

    def __init__(self, *, contact_configuration, geometry: FingerGeometry, settings: EstimatorSettings):
        super().__init__(contact_configuration=contact_configuration, geometry=geometry, settings=settings)
        self._bank = self.DeclareDiscreteState(bank_initial())
        self._memory = self.DeclareDiscreteState(3)  # deformation at the last tick, its lag, started
        self._estimate = self.DeclareDiscreteState(3)
        self.DeclareStateOutputPort("hunt_crossley_parameters", self._estimate)
        self.DeclarePeriodicDiscreteUpdateEvent(settings.period, 0.0, weak_method(self._update))

    def _update(self, context, state):
        x = self.deformation_now(context)
        x_prev, phi, started = context.get_discrete_state(self._memory).value()
        a = self._settings.observer_gain * self._settings.period
        state.get_mutable_vector(self._memory).SetFromVector([x, (1 - a) * phi + a * 0.5 * (x + x_prev), 1.0])
        if not started:
            return
        bank = bank_step(context.get_discrete_state(self._bank).value(), x_prev, x, self.pressing_force(context),
                         phi, self._settings)
        state.get_mutable_vector(self._bank).SetFromVector(bank)
        if phi >= self._settings.min_deformation:
            state.get_mutable_vector(self._estimate).SetFromVector(bank_estimate(bank))
