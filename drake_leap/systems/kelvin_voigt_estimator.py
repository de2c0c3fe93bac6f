"""Online Kelvin–Voigt estimation: K and c of F = K x + c ẋ tick by tick, by RLS on [x, ẋ].

The law is linear in (K, c), so one recursive least-squares filter (no forgetting: c must stay known
through the hold, where ẋ = 0) fits it on the regressors as the observer shows them (``model_fits``:
the tick means, x by the trapezoid and ẋ exactly as Δx/h, through the observer's lag), each paired
with the force observed a tick later, as the linear estimator pairs them. It is the tick-by-tick form
of ``model_fits.rls_fit``: on the same force it reaches the same (K, c). In the diagram it reads the
``tip_force`` port, whose Jacobian mixing the batch fit at the end of a trial avoids
(``observer.lagged_tip_force``), and the deformation as read (a hand's encoder counts unsmoothed).

    @system
    name: KelvinVoigtEstimator
    input_ports:
    - state
    - tip_force
    output_ports:
    - kelvin_voigt_parameters
"""

import numpy as np
from drake_leap.systems.estimator import ContactEstimator, EstimatorSettings, rls_update
from drake_leap.systems.finger_model import FingerGeometry
from drake_leap.systems.lifetime import weak_method

INITIAL_COVARIANCE = 1e12  # as the batch fit's: x is in m and ẋ in m/s, so (K, c) start unknown


def filter_initial():
    """The filter before the first tick: nothing lagged or learnt: [φ (2), θ (2), P (4)]."""
    return np.concatenate([np.zeros(4), (INITIAL_COVARIANCE * np.eye(2)).ravel()])


def filter_step(state, x_prev, x, force, settings: EstimatorSettings):
    """One tick: learn the force observed now against the lagged regressors if the deformation now is
    past the gate, then lag this tick's regressors (x m, force N). Returns the new state."""
    phi, theta, P = state[:2], state[2:4], state[4:].reshape(2, 2)
    if x >= settings.min_deformation and np.isfinite(force):
        theta, P = rls_update(theta, P, phi, force, 1.0)
    x_prev, x = max(x_prev, 0.0), max(x, 0.0)
    a = settings.observer_gain * settings.period
    phi = (1.0 - a) * phi + a * np.array([0.5 * (x + x_prev), (x - x_prev) / settings.period])
    return np.concatenate([phi, theta, P.ravel()])


class KelvinVoigtEstimator(ContactEstimator):
    """The filter at the control rate.

    Ports:
        state (input): [q, v], rad, rad/s (6); only q is used.
        tip_force (input): observer's force of the object on the fingertip, finger plane of H, N (2).
        kelvin_voigt_parameters (output): (K N/m, c N·s/m) now (2; zeros before anything is learnt).
    """

    def __init__(self, *, contact_configuration, geometry: FingerGeometry, settings: EstimatorSettings):
        super().__init__(contact_configuration=contact_configuration, geometry=geometry, settings=settings)
        self._filter = self.DeclareDiscreteState(filter_initial())
        self._memory = self.DeclareDiscreteState(2)  # deformation at the last tick, started
        self._estimate = self.DeclareDiscreteState(2)
        self.DeclareStateOutputPort("kelvin_voigt_parameters", self._estimate)
        self.DeclarePeriodicDiscreteUpdateEvent(settings.period, 0.0, weak_method(self._update))

    def _update(self, context, state):
        x = self.deformation_now(context)
        x_prev, started = context.get_discrete_state(self._memory).value()
        state.get_mutable_vector(self._memory).SetFromVector([x, 1.0])
        if not started:
            return
        force = self.pressing_force(context)
        new = filter_step(context.get_discrete_state(self._filter).value(), x_prev, x, force, self._settings)
        state.get_mutable_vector(self._filter).SetFromVector(new)
        if x >= self._settings.min_deformation:
            state.get_mutable_vector(self._estimate).SetFromVector(new[2:4])
