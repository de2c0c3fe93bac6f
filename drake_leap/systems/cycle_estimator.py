"""The press-and-release estimate: stiffness from both branches of the cycle, cancelling friction.

A gearbox's friction adds to the observed force with the sign of the motion: F_obs ≈ K x + f sgn(ẋ).
On a press only, f cannot be told from K; on a press and a release over the same deformations it can.
The estimator fits F_obs on [x, sgn ẋ] by least squares over the ticks of the cycle where the
protocol moves (|ṡ_d| above a fraction of its peak), so that friction is sliding, not set-valued:
in the holds and at the ends of each move the joints stick and the stuck friction is unknown, so
nothing is learnt there. Before the release has been seen it fits [x] alone. x is the deformation
passed through the observer's lag (as the RLS does), paired with the force observed a tick later.
The force is the observer's ``pressing_force``: each joint weighed by how well its torque is known,
so that a joint stuck while the others slide does not bring its band in.

Where the deformation's origin is not known (a start pose read through encoders, off by up to half a
count, differently at every start: ``fit_origin``) a deformation read ε short adds K ε to every
force, so the fit takes an intercept as well, F_obs ≈ K x + f sgn(ẋ) + c, and K no longer depends on
the origin; where it is known (the ideal hand) the intercept would only add variance.

What friction stuck at the joints may still have put each learnt tick's force off, at most (the
observer's ``pressing_force_bound`` b_i), bounds K̂'s bias: K̂ is linear in the forces, with
coefficients e₁ᵀA⁻¹[x_i, σ_i, 1] (A the normal matrix), so |ΔK| ≤ |A⁻¹₁₁| Σ x_i b_i + (|A⁻¹₁₂| + |A⁻¹₁₃|) Σ b_i.
With the intercept a sample's coefficient changes sign within a branch (it goes as x_i − x̄), so that
bound is several times what the worst errors do.
A calibration's free-space press gives ``stiffness_offset``: the stiffness the hand shows with nothing
to press (``calibration.file``), subtracted from K̂. What the bound leaves out: friction above the kinetic level on a joint sliding slowly (the Stribeck
region, below a few velocity steps), the calibration's errors (constant over a run: its standard
deviations weigh the joints but do not enter the bound), and J changing within the observer's lag.

    @system
    name: CycleEstimator
    input_ports:
    - state
    - pressing_force
    - desired_squeeze_speed
    - pressing_force_bound
    - press_phase (optional)
    output_ports:
    - stiffness
    - stiffness_standard_error
    - stiffness_bias_bound
    - learnt_sample

The standard error of the output takes the residuals as independent; they are not (stick-slip and
the observer's lag colour them), so a summary takes ``hac_standard_error`` of the samples learnt
(``learnt_sample``, logged), a prewhitened Newey–West long-run variance (docs/uncertainty.md).
"""

import math
from typing import NamedTuple

import numpy as np

from drake_leap.systems.estimator import ContactEstimator, EstimatorSettings, lag_step
from drake_leap.systems.finger_model import FingerGeometry
from drake_leap.systems.lifetime import weak_method

Z95 = 1.959964  # the normal's two-sided 95 % quantile


def accumulate(normal, phi, direction, force):
    """Adds one sample to the normal equations of F = K x + f σ + c: ``normal`` is the 10-vector
    [Σx², Σxσ, Σσ², Σxy, Σσy, n, Σσ, Σy², Σx, Σy]."""
    return normal + np.array([phi * phi, phi * direction, direction * direction, phi * force, direction * force, 1.0,
                              direction, force * force, phi, force])


def fit_design(normal, min_samples=5, origin=False):
    """How the normal equations are solved: None before anything can be learnt, else (columns, inverse):
    the regressors fitted, as indices into [x, σ, 1], and the inverse of their normal matrix (rows of
    floats). σ is fitted once samples of both signs make it regular (on one branch it would be an
    intercept); the ones with ``origin``, where the deformation's origin is not known and is fitted
    (module docstring)."""
    sxx, sxs, sss, _, _, n, ss, _, sx, _ = normal.tolist() if isinstance(normal, np.ndarray) else normal
    if n < min_samples or sxx <= 0:
        return None
    gram = ((sxx, sxs, sx), (sxs, sss, ss), (sx, ss, n))
    for columns in ((0, 1) if abs(ss) < n - 0.5 else None, (0,)):
        if columns is None:
            continue
        columns = columns + (2,) * origin
        inverse = symmetric_inverse([[gram[i][j] for j in columns] for i in columns])
        if inverse is not None:
            return columns, inverse
    return None


def symmetric_inverse(m):
    """The inverse of a symmetric 1×1, 2×2 or 3×3 matrix (rows of floats) by its adjugate, or None where
    it is singular to 1e-12 of its diagonal's product (closed form: this runs three times a tick)."""
    if len(m) == 1:
        return [[1.0 / m[0][0]]]
    if len(m) == 2:
        (a, b), (_, d) = m
        det = a * d - b * b
        return None if det <= 1e-12 * a * d else [[d / det, -b / det], [-b / det, a / det]]
    (a, b, c), (_, d, e), (_, _, f) = m
    cofactors = (d * f - e * e, c * e - b * f, b * e - c * d, a * f - c * c, b * c - a * e, a * d - b * b)
    det = a * cofactors[0] + b * cofactors[1] + c * cofactors[2]
    if det <= 1e-12 * a * d * f:
        return None
    A, B, C, D, E, F = (v / det for v in cofactors)
    return [[A, B, C], [B, D, E], [C, E, F]]


def cycle_fit(normal, min_samples=5, origin=False):
    """(K, its standard error), N/m, from the normal equations (``fit_design``'s regressors); NaNs before
    anything was learnt. The error takes the residuals as independent (they are not quite: it is a
    lower bound)."""
    normal = normal.tolist() if isinstance(normal, np.ndarray) else list(normal)
    design = fit_design(normal, min_samples, origin)
    if design is None:
        return float("nan"), float("nan")
    columns, inverse = design
    moments = [normal[(3, 4, 9)[i]] for i in columns]  # Σxy, Σσy, Σy
    beta = [sum(r * m for r, m in zip(row, moments)) for row in inverse]
    residual, dof = normal[7] - sum(b * m for b, m in zip(beta, moments)), normal[5] - len(columns)
    return beta[0], math.sqrt(max(residual, 0.0) / max(dof, 1.0) * max(inverse[0][0], 0.0))


def bias_bound(normal, sums, min_samples=5, origin=False):
    """How far the forces' bounded errors can have moved ``cycle_fit``'s K, N/m, from the normal
    equations and ``sums`` = [Σ x b, Σ b] over the same samples (module docstring); NaN as the fit."""
    design = fit_design(normal, min_samples, origin)
    if design is None:
        return float("nan")
    row = [abs(v) for v in design[1][0]]  # K's coefficients on x b and, |σ| = |1| = 1, on b
    return float(row[0] * sums[0] + sum(row[1:]) * sums[1])


class HacFit(NamedTuple):
    """A least-squares fit of the learnt samples: coefficients on [φ, σ, 1] as fitted (σ only with
    ``both`` branches, the 1 only where the origin is fitted), their covariance."""
    coefficients: np.ndarray
    covariance: np.ndarray
    both: bool


def learnt_rows(samples):
    """The rows of the samples that were learnt (rows [φ (m), σ, F (N), learnt], as logged)."""
    rows = np.asarray(samples, float)
    return rows[rows[:, 3] > 0.5] if rows.size else rows.reshape(0, 4)


def regressors(rows, origin=False):
    """(X, both): the fit's regressors over learnt rows, [φ, σ] once both branches have samples else
    [φ], with a column of ones where the origin is fitted (``origin``)."""
    both = abs(rows[:, 1].sum()) < len(rows) - 0.5
    columns = [rows[:, 0], rows[:, 1]] if both else [rows[:, 0]]
    return np.column_stack(columns + [np.ones(len(rows))] * origin), both


def hac_fit(samples, min_samples=5, origin=False):
    """The least squares of F on ``regressors`` over the learnt samples (``HacFit``), with coloured
    residuals: the long-run variance of its scores by Andrews and Monahan's prewhitened HAC (a VAR(1) of
    the scores taken out, Newey–West on what is left with Andrews' AR(1) bandwidth, the VAR put back:
    residuals as strongly correlated as stick-slip and the observer's lag make them need it). None
    before ``min_samples``. On white residuals the covariance is the ordinary one."""
    rows = learnt_rows(samples)
    n = len(rows)
    if n < min_samples:
        return None
    X, both = regressors(rows, origin)
    beta, *_ = np.linalg.lstsq(X, rows[:, 2], rcond=None)
    u = X * (rows[:, 2] - X @ beta)[:, None]
    A = prewhitening(u)
    v = u[1:] - u[:-1] @ A.T
    recolour = np.linalg.inv(np.eye(len(A)) - A)
    S = recolour @ newey_west(v) @ recolour.T * n / (n - 1)
    inverse = np.linalg.inv(X.T @ X)
    return HacFit(beta, inverse @ S @ inverse * n / max(n - X.shape[1], 1), both)


def origin_sensitivity(samples, min_samples=5, origin=False):
    """g, 1/m: how far the fit's K moves, relative, per metre the deformation's origin is off (a
    deformation read ε short adds K ε to every force: ΔK/K = ε [(XᵀX)⁻¹Xᵀ1]₀, X the fit's
    ``regressors`` over the learnt samples); NaN before ``min_samples``. A start pose read through
    encoders is off by up to half a count, differently at every start: at shallow depths that is most
    of the error (1/g is about the mean deformation learnt). Where the origin is fitted (``origin``)
    the ones are among X's columns and g is 0."""
    rows = learnt_rows(samples)
    if len(rows) < min_samples:
        return float("nan")
    X, _ = regressors(rows, origin)
    return float(np.linalg.lstsq(X, np.ones(len(rows)), rcond=None)[0][0])


def force_error_gain(samples, min_samples=5, origin=False):
    """How far the fit's K can move, N/m, per N that every learnt sample's force may be off (each
    within ±b, of any sign): Σ_i |[(XᵀX)⁻¹Xᵀ]₀ᵢ|, 1/m, X the fit's ``regressors``; NaN before
    ``min_samples``. The exact worst case, where the deepest deformation's inverse is a fit through the
    origin's mean."""
    rows = learnt_rows(samples)
    if len(rows) < min_samples:
        return float("nan")
    X, _ = regressors(rows, origin)
    return float(np.sum(np.abs(np.linalg.pinv(X)[0])))


def hac_standard_error(samples, min_samples=5, origin=False):
    """K's standard error (N/m) from the learnt samples (``hac_fit``); NaN before ``min_samples``."""
    fit = hac_fit(samples, min_samples, origin)
    return float("nan") if fit is None else float(np.sqrt(max(fit.covariance[0, 0], 0.0)))


def hac_friction(samples, min_samples=5, origin=False):
    """(f, its standard error), N: the friction level the fit finds on top of the model's, the
    coefficient of σ (``hac_fit``); NaNs before both branches have samples."""
    fit = hac_fit(samples, min_samples, origin)
    if fit is None or not fit.both:
        return float("nan"), float("nan")
    return float(fit.coefficients[1]), float(np.sqrt(max(fit.covariance[1, 1], 0.0)))


def prewhitening(u, most=0.97):
    """The VAR(1) coefficient matrix of the rows of ``u``, its eigenvalues kept within ``most`` (a
    near-unit root would blow the long-run variance up without bound)."""
    A = np.linalg.lstsq(u[:-1], u[1:], rcond=None)[0].T
    values, vectors = np.linalg.eig(A)
    if np.max(np.abs(values)) > most:
        values = values * np.minimum(1.0, most / np.maximum(np.abs(values), 1e-300))
        A = np.real(vectors @ np.diag(values) @ np.linalg.inv(vectors))
    return A


def newey_west(v):
    """Σ_l w_l Γ_l of the rows of ``v`` (Bartlett weights; Andrews' AR(1) plug-in bandwidth from the
    first column's lag-one autocorrelation)."""
    n, e = len(v), v[:, 0]
    rho = float(np.clip(np.dot(e[1:], e[:-1]) / max(np.dot(e, e), 1e-300), -0.97, 0.97))
    alpha = 4 * rho * rho / ((1 - rho) ** 2 * (1 + rho) ** 2)
    lags = min(int(np.ceil(1.1447 * (alpha * n) ** (1 / 3))), n - 1)
    S = v.T @ v
    for lag in range(1, lags + 1):
        G = v[lag:].T @ v[:-lag]
        S += (1 - lag / (lags + 1)) * (G + G.T)
    return S


def cycle_stiffness(normal, min_samples=5, origin=False):
    """K from the normal equations, N/m (``cycle_fit``)."""
    return cycle_fit(normal, min_samples, origin)[0]


class CycleEstimator(ContactEstimator):
    """Least squares of the observed force on [x, sgn ẋ] (and 1, ``fit_origin``) over the moving parts of the cycle.

    Ports:
        state (input): [q, v], rad, rad/s (6); q gives the deformation.
        pressing_force (input): observer's force pressing along the squeeze axis, N (1).
        desired_squeeze_speed (input): the protocol's speed along the squeeze axis, m/s (1).
        pressing_force_bound (input): how far stuck friction may have put that force off, N (1).
        press_phase (input, optional): the press governor's phase (1): once it has ended the press
            (held at the force limit, or at the precision) nothing more is learnt, since the plan's
            speed no longer says how the finger moves; unconnected, the plan is followed throughout.
        stiffness (output): K̂, N/m (1), less ``stiffness_offset``; NaN until samples have been learnt.
        stiffness_standard_error (output): its standard error from the fit's residuals, N/m (1).
        stiffness_bias_bound (output): how far those bounds may have moved K̂, N/m (1; ``bias_bound``).
        learnt_sample (output): this tick's sample [φ m, σ, F N, learnt 0 or 1] (4), for
            ``hac_standard_error``.
    """

    FORCE_INPUT = "pressing_force"

    def __init__(self, *, contact_configuration, geometry: FingerGeometry, settings: EstimatorSettings, min_speed,
                 stiffness_offset=0.0, fit_origin=False):
        super().__init__(contact_configuration=contact_configuration, geometry=geometry, settings=settings)
        self._min_speed, self._offset, self._origin = float(min_speed), float(stiffness_offset), bool(fit_origin)
        self._speed = self.DeclareVectorInputPort("desired_squeeze_speed", 1)
        self._bound = self.DeclareVectorInputPort("pressing_force_bound", 1)
        self._phase = self.DeclareVectorInputPort("press_phase", 1)
        self._normal = self.DeclareDiscreteState(10)
        self._sums = self.DeclareDiscreteState(2)  # Σ x b, Σ b
        self._memory = self.DeclareDiscreteState(4)  # x, φ, direction of the previous tick, started
        self._sample = self.DeclareDiscreteState(4)  # the tick's sample: φ, σ, F, learnt
        ticket = {self.discrete_state_ticket(self._normal)}
        self.DeclareVectorOutputPort("stiffness", 1, weak_method(self._calc_stiffness), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("stiffness_standard_error", 1, weak_method(self._calc_standard_error),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("stiffness_bias_bound", 1, weak_method(self._calc_bias_bound),
                                     prerequisites_of_calc=ticket | {self.discrete_state_ticket(self._sums)})
        self.DeclareStateOutputPort("learnt_sample", self._sample)
        self.DeclarePeriodicDiscreteUpdateEvent(settings.period, 0.0, self._update)

    def _calc_stiffness(self, context, output):
        output.SetAtIndex(0, cycle_fit(context.get_discrete_state(self._normal).value(), origin=self._origin)[0] - self._offset)

    def _calc_standard_error(self, context, output):
        output.SetAtIndex(0, cycle_fit(context.get_discrete_state(self._normal).value(), origin=self._origin)[1])

    def _calc_bias_bound(self, context, output):
        output.SetAtIndex(0, bias_bound(context.get_discrete_state(self._normal).value(),
                                        context.get_discrete_state(self._sums).value(), origin=self._origin))

    def _update(self, context, state):
        x = self.deformation_now(context)
        speed = float(self._speed.Eval(context)[0])
        x_prev, phi, direction, started = context.get_discrete_state(self._memory).value()
        normal = context.get_discrete_state(self._normal).value()
        sums = context.get_discrete_state(self._sums).value()
        force = self.pressing_force(context)
        pressing = not self._phase.HasValue(context) or self._phase.Eval(context)[0] == 0.0
        learnt = bool(started and pressing and direction != 0 and phi >= self._settings.min_deformation and np.isfinite(force))
        if learnt:
            normal = accumulate(normal, phi, direction, force)
            bound = float(self._bound.Eval(context)[0])
            sums = sums + np.array([phi * bound, bound])
        s = self.tick_settings(context)
        new_phi = lag_step(phi, x, x_prev, s.observer_gain, s.period) if started else 0.0
        new_direction = float(np.sign(speed)) if abs(speed) >= self._min_speed else 0.0
        state.get_mutable_vector(self._normal).SetFromVector(normal)
        state.get_mutable_vector(self._sums).SetFromVector(sums)
        state.get_mutable_vector(self._memory).SetFromVector([x, new_phi, new_direction, 1.0])
        state.get_mutable_vector(self._sample).SetFromVector([phi, direction, force if learnt else 0.0, float(learnt)])
