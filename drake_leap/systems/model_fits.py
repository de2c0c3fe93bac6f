"""Estimators of the object models' parameters (object_models) from force and deformation at the ticks.

What the estimation chain sees of the object is the observer's force: a first-order lag (gain K_O, the
observer's own) of the force averaged over each tick, and the deformation x from the joint angles at
each tick. So every model is compared with what it predicts *there*: its force averaged over each tick
(the rate terms exactly: the mean of ẋ over a tick is Δx/h, of xⁿẋ is Δxⁿ⁺¹/((n+1)h); the rest by the
trapezoid; the internal state propagated exactly for x linear over the tick), through the same lag.
Row j of the series pairs the force the observer showed at row j with the lag up to row j − 1, as the
linear estimator does (``estimator.estimator_step``).

- ``spring`` (K, with the object family's 5 ms retardation) and ``kelvin_voigt`` (K, c): recursive
  least squares on the lagged regressors [x] and [x, ẋ] (``rls_update``, no forgetting: the whole
  contact, so that c stays known through the hold where ẋ = 0).
- ``hunt_crossley`` (k, n, α), ``standard_linear_solid`` (K_r, K_i, τ), ``burgers`` (k_M, η_M, k_K,
  η_K): one stage of nonlinear least squares on all parameters at once (Levenberg–Marquardt in their
  logarithms, α as it is), from a start found by a coarse search of the nonlinear ones with the
  linear ones solved for. This is the single-stage identification of Haddadi & Hashtrudi-Zaad (T-RO 2012)
  in batch form: no two-stage split of the exponent from the gains, no linearisation of xⁿ.

Uncertainties: the covariance of least squares, σ² (JᵀJ)⁻¹ with σ² the residual variance (white
residuals assumed: an optimistic bound where the residual is a model error), 95 % intervals with
Student's t on N − p degrees of freedom.
"""

from dataclasses import dataclass, replace

import numpy as np

from drake_leap.systems.estimator import rls_update, t975
from drake_leap.systems.object_models import (
    PARAMETERS, SPRING_RETARDATION_TIME_S, ObjectModel, hold_discretization, state_space,
)

# Below this residual (N, rms) a better fit is no evidence: a millinewton, under what a hand resolves
# (a 1 mA current step is 3-7 mN at the fingertip) and above what the simulated hand's own small
# errors leave in a fit of the true model (its actuation a plant step late, the trapezoids: ~1e-5 N).
# It keeps the information criterion from choosing among fits that all reproduce the data.
NOISE_FLOOR_N = 1e-3
CRITERION = "BIC"
# How well the observed force's timing against the deformation is known, s: the interval allows for a
# shift of this much, a bias no residual shows (the rate parameters take it up). The observer models the
# motors' actuation delay (one plant step in simulation), but a hand's is known only as well as its
# bus timing (a few ms, varying tick to tick), and an unmodelled 2 ms shifts Kelvin–Voigt's c by
# about K·2 ms (8 % on c = K·20 ms); 3 ms leaves room for the bias's linearisation.
TIMING_UNCERTAINTY_S = 3e-3


@dataclass(frozen=True)
class Series:
    """x (m) at the ticks, the observer's pressing force (N) at the same rows, the tick h (s), the
    observer's gain K_O (1/s), the rows that count (a boolean mask: in contact, past the gate), and
    whether to fit the contact origin's offset too (on a hand, where the start pose is read through
    encoders: x is known up to a constant)."""

    x: np.ndarray
    force: np.ndarray
    period: float
    observer_gain: float
    rows: np.ndarray
    fit_offset: bool = False

    def shifted(self, offset):
        """The same series with the deformation moved by ``offset``, m (the contact origin corrected)."""
        return Series(self.x + offset, self.force, self.period, self.observer_gain, self.rows, False)


# Half the window of ``smooth_deformation``, ticks: 11 ticks (0.22 s at 50 Hz), far shorter than a press
# (4 s) or a relaxation (0.5 s), long enough to average a few encoder counts.
SMOOTHING_HALF_WINDOW = 5


def smooth_deformation(x, half=SMOOTHING_HALF_WINDOW, order=2):
    """x (m) read through encoders, smoothed: at each row the value at its centre of the least-squares
    polynomial of ``order`` over the 2·``half`` + 1 rows around it (Savitzky–Golay; the end rows
    from the first and last window's polynomial). Why: a count of the joints' encoders is tens of µm
    at the fingertip, so its steps over a tick are as large as the press's motion over it; the rate
    terms' regressor Δx/h is then mostly noise, and least squares shrinks the rate parameters towards
    zero (errors in the regressor: Kelvin–Voigt's c −53 % on the ideal hand read through encoders,
    +0.8 % smoothed)."""
    x = np.asarray(x, float)
    n, width = len(x), 2 * half + 1
    if n < width:
        return x
    t = np.arange(width) - half
    fit_matrix = np.linalg.pinv(np.vander(t, order + 1, increasing=True))  # window → coefficients
    out = np.convolve(x, fit_matrix[0][::-1], mode="valid")  # the polynomial's value at the centre
    ends = [np.vander(t[:half], order + 1, increasing=True) @ fit_matrix @ x[:width],
            np.vander(t[half + 1:], order + 1, increasing=True) @ fit_matrix @ x[-width:]]
    return np.concatenate([ends[0], out, ends[1]])


def tick_mean_force(model: ObjectModel, x, h, clamp=True):
    """The model's force averaged over each tick (row m: from row m − 1 to m; row 0: 0), N; at least 0
    (the object never pulls) unless not ``clamp`` (a part of a model, such as one Maxwell arm, may pull
    while the whole pushes)."""
    x = np.maximum(np.asarray(x, float), 0.0)
    dx = np.diff(x)
    if model.name == "hunt_crossley":
        k, n, alpha = (model[key] for key in PARAMETERS["hunt_crossley"])
        xn = x ** n
        mean = k * 0.5 * (xn[1:] + xn[:-1]) + 1.5 * k * alpha * np.diff(x ** (n + 1.0)) / ((n + 1.0) * h)
        return np.concatenate([[0.0], np.maximum(mean, 0.0)])
    A, b, c, d, e = state_space(model)
    elastic = d * x
    if model.num_states:
        Phi, G0, G1 = hold_discretization(A, b, h)
        s, internal = np.zeros(len(A)), np.zeros(len(x))
        for m in range(1, len(x)):
            s = Phi @ s + G0 * x[m - 1] + G1 * x[m]
            internal[m] = c @ s
        elastic = elastic + internal
    mean = 0.5 * (elastic[1:] + elastic[:-1]) + e * dx / h
    return np.concatenate([[0.0], np.maximum(mean, 0.0) if clamp else mean])


def observed(mean_force, h, gain):
    """The observer's view of a tick-mean force: the first-order lag, then a row later (see docstring)."""
    a = gain * h
    lag, out = 0.0, np.zeros(len(mean_force))
    for m in range(1, len(mean_force)):
        out[m] = lag
        lag = (1.0 - a) * lag + a * mean_force[m]
    return out


def predict(model: ObjectModel, series: Series):
    """The force the observer would show at each row if the object were ``model``, N."""
    return observed(tick_mean_force(model, series.x, series.period), series.period, series.observer_gain)


@dataclass(frozen=True)
class Fit:
    """A model fitted: its parameters; their statistical standard errors, timing biases (the change a
    force shifted by ``TIMING_UNCERTAINTY_S`` would make, signed) and 95 % intervals (the t-interval
    of the standard error widened by the bias), all keyed as the parameters; the residual's sum of
    squares and count, and the information criterion (lower is better)."""

    model: ObjectModel
    standard_errors: dict
    biases: dict
    intervals: dict
    sse: float
    samples: int
    criterion: float
    contact_offset: float = 0.0  # m, added to the measured deformation (when the series fits it)


def with_values(name, values):
    return ObjectModel(name, dict(zip(PARAMETERS[name], (float(v) for v in values))))


def jacobian(name, values, series: Series):
    """∂(predicted force on the rows)/∂(parameters), by central differences (relative steps)."""
    values = np.asarray(values, float)
    columns = []
    for i, v in enumerate(values):
        step = 1e-6 * max(abs(v), 1e-3)
        plus, minus = values.copy(), values.copy()
        plus[i], minus[i] = v + step, v - step
        columns.append((predict(with_values(name, plus), series) - predict(with_values(name, minus), series))[series.rows] / (2 * step))
    return np.column_stack(columns)


def finish(name, values, series: Series, offset=None):
    """The Fit of parameters ``values`` (and the contact ``offset``, m, if fitted): residual, covariance
    from the Jacobian (the offset's column in it, so that its uncertainty widens the others'), criterion."""
    model = with_values(name, values)
    fitted = series if offset is None else series.shifted(offset)
    residual = (series.force - predict(model, fitted))[series.rows]
    N, p = len(residual), len(values) + (offset is not None)
    sse = float(residual @ residual)
    sigma2 = sse / max(N - p, 1)
    J = jacobian(name, values, fitted)
    if offset is not None:
        step = 1e-7
        J = np.column_stack([J, (predict(model, series.shifted(offset + step)) - predict(model, series.shifted(offset - step)))[series.rows] / (2 * step)])
    pinv = np.linalg.pinv(J)[:len(values)]
    se = np.sqrt(np.maximum(sigma2 * np.sum(pinv * pinv, axis=1), 0.0))
    bias = pinv @ (TIMING_UNCERTAINTY_S * np.gradient(series.force, series.period)[series.rows])
    t = t975(max(N - p, 1))
    keys = PARAMETERS[name]
    criterion = N * np.log(sse / N + NOISE_FLOOR_N**2) + p * np.log(N)
    half = t * se + np.abs(bias)
    return Fit(model, dict(zip(keys, se.tolist())), dict(zip(keys, bias.tolist())),
               {k: [float(v - w), float(v + w)] for k, v, w in zip(keys, values, half)}, sse, N, float(criterion),
               0.0 if offset is None else float(offset))


def rls_fit(name, series: Series):
    """Spring or Kelvin–Voigt by RLS over the rows on the lagged regressors ([x(+τ₀ẋ)] or [x, ẋ])."""
    x, h = np.maximum(series.x, 0.0), series.period
    rate = np.concatenate([[0.0], np.diff(x) / h])
    mean_x = np.concatenate([[0.0], 0.5 * (x[1:] + x[:-1])])
    basis = [observed(mean_x, h, series.observer_gain), observed(rate, h, series.observer_gain)]
    if name == "spring":
        basis = [basis[0] + SPRING_RETARDATION_TIME_S * basis[1]]
    phi = np.column_stack(basis)
    theta, P = np.zeros(len(basis)), np.eye(len(basis)) * 1e12
    for row in np.flatnonzero(series.rows):
        theta, P = rls_update(theta, P, phi[row], series.force[row], 1.0)
    return finish(name, theta, series)


def fit(name, series: Series):
    """The least-squares fit of model ``name`` to the series (see the module docstring); with the
    series' ``fit_offset``, the contact origin's offset too, from the fit without it."""
    if series.fit_offset:
        return fit_with_offset(name, series)
    if name in ("spring", "kelvin_voigt"):
        return rls_fit(name, series)
    best, cost = None, np.inf
    for start in initial_guesses(name, series):
        values = model_least_squares(name, start, series, iterations=20 if name == "burgers" else 60)
        r = residual_of(name, to_coordinates(name, values), series)
        if r @ r < cost:
            best, cost = values, float(r @ r)
    return finish(name, best, series)


_LINEAR_COORDINATES = {"exponent", "damping_s_per_m"}  # fitted as they are; the rest in logarithms


def to_coordinates(name, values):
    """Fitting coordinates of parameter values: logarithms (the standard linear solid's K_i as its
    excess over K_r, so that K_r ≤ K_i always), the exponent and α as they are."""
    values = np.array(values, float)
    if name == "standard_linear_solid":
        values[1] = max(values[1] - values[0], 1e-12)
    return np.array([v if key in _LINEAR_COORDINATES else np.log(max(v, 1e-300)) for key, v in zip(PARAMETERS[name], values)])


def from_coordinates(name, z):
    # Logarithms clipped to 1e-9 .. 1e12: a viscosity that a fit sends to infinity (no flow seen) stays finite.
    values = np.array([v if key in _LINEAR_COORDINATES else np.exp(np.clip(v, -20.7, 27.6)) for key, v in zip(PARAMETERS[name], z)])
    if name == "standard_linear_solid":
        values[1] += values[0]
    return values


def fit_with_offset(name, series: Series):
    """Model ``name`` and the contact origin's offset δ (m: the object's force is the model's at x + δ)
    by least squares of both, from the fit without the offset. Why: on a hand the start pose read
    through the encoders puts the origin up to ~0.1 mm off, a constant force K·δ that the rate terms
    would otherwise take up (Kelvin–Voigt's c by −40 % on the emulated hand)."""
    plain = fit(name, replace(series, fit_offset=False))
    z0 = np.append(to_coordinates(name, list(plain.model.parameters.values())), 0.0)

    def residual(z):  # the offset in mm, so that its steps are of the size of the others'
        shifted = series.shifted(z[-1] * 1e-3)
        return (series.force - predict(with_values(name, from_coordinates(name, z[:-1])), shifted))[series.rows]

    z = levenberg_marquardt(residual, z0, iterations=60)
    return finish(name, from_coordinates(name, z[:-1]), series, offset=z[-1] * 1e-3)


def residual_of(name, z, series: Series):
    return (series.force - predict(with_values(name, from_coordinates(name, z)), series))[series.rows]


def levenberg_marquardt(residual, z, iterations=60):
    """Least squares: the z that minimises |residual(z)|², from ``z`` (central-difference Jacobian)."""
    z = np.asarray(z, float)
    r = residual(z)
    cost, mu = float(r @ r), 1e-3
    for _ in range(iterations):
        J = np.column_stack([(residual(z + dz) - residual(z - dz)) / 2e-6 for dz in 1e-6 * np.eye(len(z))])
        JTJ, g = J.T @ J, J.T @ r
        improved = False
        while mu < 1e12:
            step = np.linalg.solve(JTJ + mu * np.diag(np.diag(JTJ) + 1e-30), -g)
            trial = residual(z + step)
            if np.all(np.isfinite(trial)) and trial @ trial < cost:
                z, r, improved = z + step, trial, True
                relative, cost, mu = (cost - trial @ trial) / max(cost, 1e-300), float(trial @ trial), max(mu / 10, 1e-12)
                break
            mu *= 10
        if not improved or relative < 1e-14:
            break
    return z


def model_least_squares(name, start, series: Series, iterations=60):
    """The parameter values of model ``name`` that fit the series best, from ``start`` (values)."""
    z = levenberg_marquardt(lambda z: residual_of(name, z, series), to_coordinates(name, start), iterations)
    return from_coordinates(name, z)


def linear_solve(basis, series: Series):
    """Least squares of the force on the rows over lagged basis columns: (coefficients, sse)."""
    A = np.column_stack([observed(b, series.period, series.observer_gain) for b in basis])[series.rows]
    coefficients, *_ = np.linalg.lstsq(A, series.force[series.rows], rcond=None)
    r = series.force[series.rows] - A @ coefficients
    return coefficients, float(r @ r)


def initial_guesses(name, series: Series):
    """Starts for the nonlinear fit: a coarse search of the nonlinear parameters, the linear ones solved
    (Burgers: the three best of its search, which has more than one valley)."""
    x, h = np.maximum(series.x, 0.0), series.period
    best = (np.inf, None)
    if name == "hunt_crossley":
        for n in np.linspace(0.8, 2.4, 17):
            (k, k_alpha), sse = linear_solve([np.concatenate([[0.0], 0.5 * (x[1:] ** n + x[:-1] ** n)]),
                                              np.concatenate([[0.0], np.diff(x ** (n + 1)) / ((n + 1) * h)])], series)
            if k > 0 and sse < best[0]:
                best = (sse, (k, n, k_alpha / (1.5 * k)))
        return [best[1] or (fallback_start(series)[0], 1.0, 0.0)]
    if name in ("standard_linear_solid", "burgers"):
        for tau in np.logspace(-2, 1.5, 15):
            arm = tick_mean_force(ObjectModel("standard_linear_solid", {
                "relaxed_stiffness_n_per_m": 1e-12, "instantaneous_stiffness_n_per_m": 1.0 + 1e-12, "relaxation_time_s": tau}), x, h, clamp=False)
            (k_r, k1), sse = linear_solve([np.concatenate([[0.0], 0.5 * (x[1:] + x[:-1])]), arm], series)
            if k_r > 0 and k1 > 0 and sse < best[0]:
                best = (sse, (k_r, k_r + k1, tau))
        start = best[1] or fallback_start(series)
        return [start] if name == "standard_linear_solid" else burgers_starts(start, series)
    raise ValueError(f"unknown object model '{name}'")


def fallback_start(series: Series):
    """A standard linear solid start (K_r, K_i, τ) from the secant F/x: (K, 2K, 0.5 s)."""
    rows = series.rows
    k = float(np.sum(series.force[rows] * series.x[rows]) / max(np.sum(series.x[rows] ** 2), 1e-30))
    k = k if k > 0 else 1.0
    return k, 2.0 * k, 0.5


def maxwell_arm(tau, series: Series):
    """The tick-mean force of a unit Maxwell arm (stiffness 1 N/m, relaxation time ``tau``) on the series."""
    unit = ObjectModel("standard_linear_solid", {"relaxed_stiffness_n_per_m": 1e-12,
                                                 "instantaneous_stiffness_n_per_m": 1.0 + 1e-12, "relaxation_time_s": tau})
    return tick_mean_force(unit, np.maximum(series.x, 0.0), series.period, clamp=False)


def burgers_from_maxwell_pair(A1, tau1, A2, tau2):
    """Burgers (k_M, η_M, k_K, η_K) of the same relaxation modulus as two Maxwell arms in parallel
    (A₁ e^(−t/τ₁) + A₂ e^(−t/τ₂)): matching E(s) = k_M s (s + k_K/η_K)/(s² + p₁ s + p₀) term by term."""
    a1, a2 = 1.0 / tau1, 1.0 / tau2
    kM = A1 + A2
    r = (A1 * a2 + A2 * a1) / kM          # k_K/η_K
    etaM = kM * r / (a1 * a2)
    etaK = kM / (a1 + a2 - r - kM / etaM)
    return kM, etaM, r * etaK, etaK


def maxwell_pair_residual(log_taus, series: Series):
    """Residual of the best two Maxwell arms of relaxation times e^log_taus (amplitudes solved), and them."""
    arms = [maxwell_arm(np.exp(v), series) for v in np.clip(log_taus, -9.0, 9.0)]
    A = np.column_stack([observed(b, series.period, series.observer_gain) for b in arms])[series.rows]
    amplitudes, *_ = np.linalg.lstsq(A, series.force[series.rows], rcond=None)
    return series.force[series.rows] - A @ amplitudes, amplitudes


def burgers_starts(sls, series: Series, count=2):
    """Burgers starts: the best pairs of Maxwell arms of a coarse search of their two relaxation times,
    each refined by least squares over the two times alone (the amplitudes solved: variable projection,
    well conditioned where Burgers' own coordinates are not), turned into Burgers parameters; the
    standard linear solid's series form (Burgers without flow) if no pair gives positive ones."""
    taus = np.logspace(-2, 3, 16)
    arms = [maxwell_arm(tau, series) for tau in taus]
    pairs = []
    for i in range(len(taus)):
        for j in range(i + 1, len(taus)):
            (A1, A2), sse = linear_solve([arms[i], arms[j]], series)
            if A1 > 0 and A2 > 0:
                pairs.append((sse, (taus[i], taus[j])))
    found = []
    for _, pair in sorted(pairs)[:count]:
        log_taus = levenberg_marquardt(lambda z: maxwell_pair_residual(z, series)[0], np.log(pair), iterations=40)
        (A1, A2), tau1, tau2 = maxwell_pair_residual(log_taus, series)[1], *np.exp(np.clip(log_taus, -9.0, 9.0))
        start = burgers_from_maxwell_pair(A1, tau1, A2, tau2)
        if A1 > 0 and A2 > 0 and all(np.isfinite(start)) and min(start) > 0:
            found.append(start)
    if not found:
        k_r, k_i, tau = sls
        k_K = k_i * k_r / (k_i - k_r)
        return [(k_i, 1e3 * k_r, k_K, tau * (k_i + k_K))]
    return found
