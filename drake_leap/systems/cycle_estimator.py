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

What friction stuck at the joints may still have put each learnt tick's force off, at most (the
observer's ``pressing_force_bound`` b_i), bounds K̂'s bias: K̂ is linear in the forces, with
coefficients e₁ᵀA⁻¹[x_i, σ_i] (A the normal matrix), so |ΔK| ≤ |A⁻¹₁₁| Σ x_i b_i + |A⁻¹₁₂| Σ b_i.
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

import numpy as np

from drake_leap.systems.estimator import ContactEstimator, EstimatorSettings, lag_step
from drake_leap.systems.finger_model import FingerGeometry
from drake_leap.systems.lifetime import weak_method


def accumulate(normal, phi, direction, force):
    """Adds one sample to the normal equations of F = K x + f σ: ``normal`` is the 8-vector
    [Σx², Σxσ, Σσ², Σxy, Σσy, n, Σσ, Σy²]."""
    return normal + np.array([phi * phi, phi * direction, direction * direction, phi * force, direction * force, 1.0,
                              direction, force * force])


def fit_design(normal, min_samples=5):
    """How the normal equations are solved: None before anything can be learnt, else (both, det): whether
    [x, σ] is fitted (samples of both signs, a regular 2×2; on one branch σ would be an intercept, and
    [x] alone is), and the 2×2's determinant."""
    sxx, sxs, sss, _, _, n, ss, _ = normal
    if n < min_samples or sxx <= 0:
        return None
    det = sxx * sss - sxs * sxs
    return abs(ss) < n - 0.5 and det > 1e-12 * sxx * sss, det


def cycle_fit(normal, min_samples=5):
    """(K, its standard error), N/m, from the normal equations: [x, σ] once both directions have
    samples, else [x] alone; NaNs before anything was learnt. The error takes the residuals as
    independent (they are not quite: it is a lower bound)."""
    design = fit_design(normal, min_samples)
    if design is None:
        return float("nan"), float("nan")
    (both, det), (sxx, sxs, sss, sxy, ssy, n, _, syy) = design, normal
    if both:
        k, f = (sxy * sss - ssy * sxs) / det, (sxx * ssy - sxs * sxy) / det
        residual, dof, inverse_xx = syy - k * sxy - f * ssy, n - 2, sss / det
    else:
        k, residual, dof, inverse_xx = sxy / sxx, syy - sxy * sxy / sxx, n - 1, 1.0 / sxx
    return float(k), float(np.sqrt(max(residual, 0.0) / dof * inverse_xx))


def bias_bound(normal, sums, min_samples=5):
    """How far the forces' bounded errors can have moved ``cycle_fit``'s K, N/m, from the normal
    equations and ``sums`` = [Σ x b, Σ b] over the same samples (module docstring); NaN as the fit."""
    design = fit_design(normal, min_samples)
    if design is None:
        return float("nan")
    (both, det), (sxx, sxs, sss) = design, normal[:3]
    return float(sss / det * sums[0] + abs(sxs) / det * sums[1]) if both else float(sums[0] / sxx)


def hac_fit(samples, min_samples=5):
    """(β, covariance) of the least squares of F on [φ, σ] (on one branch [φ]) over the learnt samples,
    rows [φ (m), σ, F (N), learnt] as the estimator logs them, with coloured residuals: the long-run
    variance of its scores by Andrews and Monahan's prewhitened HAC (a VAR(1) of the scores taken out,
    Newey–West on what is left with Andrews' AR(1) bandwidth, the VAR put back: residuals as strongly
    correlated as stick-slip and the observer's lag make them need it). None before ``min_samples``.
    On white residuals the covariance is the ordinary one."""
    rows = np.asarray(samples, float)
    rows = rows[rows[:, 3] > 0.5] if rows.size else rows.reshape(0, 4)
    n = len(rows)
    if n < min_samples:
        return None
    both = abs(rows[:, 1].sum()) < n - 0.5
    X = rows[:, :2] if both else rows[:, :1]
    beta, *_ = np.linalg.lstsq(X, rows[:, 2], rcond=None)
    u = X * (rows[:, 2] - X @ beta)[:, None]
    A = prewhitening(u)
    v = u[1:] - u[:-1] @ A.T
    recolour = np.linalg.inv(np.eye(len(A)) - A)
    S = recolour @ newey_west(v) @ recolour.T * n / (n - 1)
    inverse = np.linalg.inv(X.T @ X)
    return beta, inverse @ S @ inverse * n / max(n - X.shape[1], 1)


def origin_sensitivity(samples, min_samples=5):
    """g, 1/m: how far the fit's K moves, relative, per metre the deformation's origin is off (a
    deformation read ε short adds K ε to every force: ΔK/K = ε [(XᵀX)⁻¹Xᵀ1]₀, X the fit's regressors
    over the learnt samples, rows as ``hac_fit``'s); NaN before ``min_samples``. A start pose read
    through encoders is off by up to half a count, differently at every start: at shallow depths
    that is most of the error (1/g is about the mean deformation learnt)."""
    rows = np.asarray(samples, float)
    rows = rows[rows[:, 3] > 0.5] if rows.size else rows.reshape(0, 4)
    if len(rows) < min_samples:
        return float("nan")
    X = rows[:, :2] if abs(rows[:, 1].sum()) < len(rows) - 0.5 else rows[:, :1]
    return float(np.linalg.lstsq(X, np.ones(len(rows)), rcond=None)[0][0])


def hac_standard_error(samples, min_samples=5):
    """K's standard error (N/m) from the learnt samples (``hac_fit``); NaN before ``min_samples``."""
    fit = hac_fit(samples, min_samples)
    return float("nan") if fit is None else float(np.sqrt(max(fit[1][0, 0], 0.0)))


def hac_friction(samples, min_samples=5):
    """(f, its standard error), N: the friction level the fit finds on top of the model's, the
    coefficient of σ (``hac_fit``); NaNs before both branches have samples."""
    fit = hac_fit(samples, min_samples)
    if fit is None or len(fit[0]) < 2:
        return float("nan"), float("nan")
    return float(fit[0][1]), float(np.sqrt(max(fit[1][1, 1], 0.0)))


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


def cycle_stiffness(normal, min_samples=5):
    """K from the normal equations, N/m (``cycle_fit``)."""
    return cycle_fit(normal, min_samples)[0]


class CycleEstimator(ContactEstimator):
    """Least squares of the observed force on [x, sgn ẋ] over the moving parts of the cycle.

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
                 stiffness_offset=0.0):
        super().__init__(contact_configuration=contact_configuration, geometry=geometry, settings=settings)
        self._min_speed, self._offset = float(min_speed), float(stiffness_offset)
        self._speed = self.DeclareVectorInputPort("desired_squeeze_speed", 1)
        self._bound = self.DeclareVectorInputPort("pressing_force_bound", 1)
        self._phase = self.DeclareVectorInputPort("press_phase", 1)
        self._normal = self.DeclareDiscreteState(8)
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
        output.SetAtIndex(0, cycle_fit(context.get_discrete_state(self._normal).value())[0] - self._offset)

    def _calc_standard_error(self, context, output):
        output.SetAtIndex(0, cycle_fit(context.get_discrete_state(self._normal).value())[1])

    def _calc_bias_bound(self, context, output):
        output.SetAtIndex(0, bias_bound(context.get_discrete_state(self._normal).value(),
                                        context.get_discrete_state(self._sums).value()))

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
