"""Self-calibration: the finger identifies its own torque reading and gearbox friction in free space.

The finger (no object, the thumb out of the way) sweeps each joint up and down at constant speed
through several poses, under the project's controller without compensation. Gravity on its own links
is the known load. The torque model (``systems.torque_model``) solved for the reading gives, on the
constant-speed parts, per joint i,

    τ_measured,i = w (Σ_l P_il γ_il(q) + sgn(v) c_i + b_i v) + o_i,    w = 1 driving, κ_i back-driven,

with γ_il the torque that holds segment l against gravity (URDF masses), P_il = ρ_l / G_drive,i
(segment l's mass scale over the driving gain), c and b the friction in reading units and
κ_i = G_drive,i / G_back,i. That is exact for the motor model, and linear for a given κ: each joint's
fit is a least squares per κ on a grid, the best κ refined (``fit_joint``). Under gravity alone the
two gains are what can be seen: the torque constant and the drive and back-drive friction one by one
are not (with the load always on one side, "driving" is "moving up"). Then
log P_il = log ρ_l − log G_drive,i gives the gains and the ρ up to one common factor, which gravity
cannot see (torque constant and masses are confounded): free space alone takes the mean gains as nominal
on average; a press on an object of known stiffness fixes it. Nothing reads a simulated hand's true parameters.

After the sweeps the finger, still in free space, presses and releases nothing as it would press an
object: what the fit still gets wrong changes with the pose along the press and reads as a stiffness
of its own, which estimates of that press subtract (``calibration.file``). The reference press, if
any, comes last, through both.
"""

from dataclasses import replace

import numpy as np

from drake_leap.calibration.file import MAX_RESIDUAL_OVER_NOISE, Calibration, gravity_in_hand
from drake_leap.calibration.presses import REFERENCE_FRICTION_KEYS, reference_press, with_free_space_press, with_reference
from drake_leap.calibration.sweeps import SweepSettings, run_sweeps, sweeps_on_hand
from drake_leap.scenario import Scenario, as_calibrated
from drake_leap.systems.finger_model import JOINTS, make_finger_plant
from drake_leap.systems.torque_model import drives


# Below this share of back-driven samples a joint's back-driven gain is not seen (its friction exceeds
# the gravity on it, so its motor drives it both ways): κ is then the XL330's published figure, BAM's
# load-dependent friction of about 0.28 × |motor torque| driving and 0.14 back-driven (1 − 0.28)/(1 + 0.14),
# with a standard deviation spanning 0.5-0.8.
MIN_BACK_DRIVEN_SHARE = 0.1
PUBLISHED_GAIN_RATIO = (1 - 0.28) / (1 + 0.14)
PUBLISHED_GAIN_RATIO_SD = 0.08


def gravity_regressors(scenario: Scenario, q):
    """γ (N, 3 joints, 3 segments): the torque holding each segment alone against gravity, URDF masses."""
    plants = [make_finger_plant(scenario.hand_pose(), mass_scales=[1.0 if l == k else 1e-9 for l in range(3)])
              for k in range(3)]
    contexts = [p.CreateDefaultContext() for p in plants]
    out = np.zeros((len(q), 3, 3))
    for k, (plant, context) in enumerate(zip(plants, contexts)):
        for n, qn in enumerate(q):
            plant.SetPositions(context, qn)
            out[n, :, k] = -plant.CalcGravityGeneralizedForces(context)
    return out


MIN_GRAVITY_SHARE = 0.05  # of the palm-down pose's gravity torques: below, gravity identifies nothing


def check_gravity_loads(scenario: Scenario):
    """Refuses a pose in which gravity (the calibration's known load) barely loads the flexion joints:
    the finger plane horizontal, gravity along the joint axes. One line naming the pose."""
    q0 = np.asarray(scenario.contact_configuration_rad, float)
    poses = [q0 + d for d in (-0.3, 0.0, 0.3)]
    here = np.abs(gravity_regressors(scenario, poses)).sum()
    down = np.abs(gravity_regressors(replace(scenario, hand_rpy_deg=None), poses)).sum()
    if here < MIN_GRAVITY_SHARE * down:
        raise ValueError(f"hand_rpy_deg {list(scenario.hand_rpy_deg)}: gravity loads the finger's joints at "
                         f"{100 * here / down:.0f} % of what it does palm down, and the calibration identifies the "
                         "motors from that load: calibrate in a pose where gravity acts in the finger's plane")


def joint_regressors(y, g, v, drive, kappa):
    """The columns of ``fit_joint``'s model for one ratio κ of the gains: w·[γ, sgn v, v], 1, with
    w = 1 where the motor drives the joint (``drive``) and κ where it is back-driven."""
    w = np.where(drive, 1.0, kappa)[:, None]
    return np.column_stack([w * g, w[:, 0] * np.sign(v), w[:, 0] * v, np.ones_like(y)])


def fit_at_ratio(y, g, v, drive, kappa):
    """The least squares for one ratio κ of the gains: (coefficients, columns, residual)."""
    A = joint_regressors(y, g, v, drive, kappa)
    theta, *_ = np.linalg.lstsq(A, y, rcond=None)
    return theta, A, y - A @ theta


def best_ratio(y, g, v, drive, kappas):
    """The least squares per κ on the grid, the best κ refined by a parabola through the grid's three
    best: (κ, coefficients, columns, residual)."""
    cost = np.array([r @ r for r in (fit_at_ratio(y, g, v, drive, k)[2] for k in kappas)])
    j = int(np.clip(np.argmin(cost), 1, len(kappas) - 2))
    c0, c1, c2 = cost[j - 1:j + 2]
    curvature = c0 - 2 * c1 + c2
    kappa = kappas[j] + (0.5 * (kappas[1] - kappas[0]) * (c0 - c2) / curvature if curvature > 0 else 0.0)
    return (kappa, *fit_at_ratio(y, g, v, drive, kappa))


def back_driven_unseen(back_driven, samples):
    """Whether too few of a joint's samples were back-driven to identify its back-driven gain."""
    return back_driven < MIN_BACK_DRIVEN_SHARE * samples


def fit_joint(i, tau, v, gamma, mask, kappas=np.linspace(0.3, 1.5, 241)):
    """Least squares of joint i's reading on its regressors (module docstring), per ratio κ of the two
    gains. Whether the motor drives is the sign of its torque against the motion, and its torque is
    not the holding torque: moving down, a joint whose friction exceeds the gravity on it is driven
    down by its motor. So the samples are classified by the fitted model's motor torque, refitted
    until the classification holds (from the holding torque's at first).

    Returns:
        dict: P (reading per URDF gravity torque of each segment ≥ i, driving), κ, Coulomb and viscous
        friction in reading units (driving), the offset, each with its standard deviation (from the
        Jacobian at the optimum, κ included); residual RMS, the reading's noise, sample count.
    """
    use = mask[:, i]
    y, vi, g = tau[use, i], v[use, i], gamma[use, i, i:]
    m = g.shape[1]
    drive = drives(g.sum(axis=1), vi)
    for _ in range(10):
        kappa, theta, A, r = best_ratio(y, g, vi, drive, kappas)
        driving_model = np.column_stack([g, np.sign(vi), vi]) @ theta[:m + 2]  # the motor torque, driving units
        if np.array_equal(drives(driving_model, vi), drive):
            break
        drive = drives(driving_model, vi)
    back_driven = int(np.count_nonzero(~drive))
    unseen = back_driven_unseen(back_driven, len(y))
    if unseen:  # never back-driven: κ not seen, the published one
        kappa = PUBLISHED_GAIN_RATIO
        theta, A, r = fit_at_ratio(y, g, vi, drive, kappa)
    J = np.column_stack([A, np.where(drive, 0.0, driving_model)])  # ∂ reading / ∂κ on the back-driven samples
    dof = max(len(y) - J.shape[1], 1)
    sd = np.sqrt(np.maximum(np.diag((r @ r / dof) * np.linalg.pinv(J.T @ J)), 0.0))
    if unseen:
        sd[m + 3] = PUBLISHED_GAIN_RATIO_SD
    # The reading's own noise: tick-to-tick differences on the steady parts (the load changes slowly).
    steps = np.diff(tau[:, i])[use[1:] & use[:-1]]
    noise = float(np.std(steps) / np.sqrt(2)) if steps.size > 2 else float("nan")
    return {"P": theta[:m], "P_sd": sd[:m], "kappa": float(kappa), "kappa_sd": sd[m + 3], "coulomb": theta[m],
            "coulomb_sd": sd[m], "viscous": theta[m + 1], "viscous_sd": sd[m + 1], "offset": theta[m + 2],
            "offset_sd": sd[m + 2], "residual": float(np.sqrt(np.mean(r**2))), "noise": noise, "samples": int(use.sum()),
            "back_driven": back_driven}


def split_scales(fits):
    """1/G_drive,i and ρ_l from P_il = ρ_l / G_drive,i, weighted by the P's uncertainties, with the
    mean gain (G_drive + G_back)/2 = G_drive (1 + 1/κ)/2 nominal on average (Σ log = 0: the torque
    constants nominal on average, friction even); returns (s, s_sd, ρ, ρ_sd) with s_i = 1/G_drive,i."""
    rows, rhs, weights = [], [], []
    for i, fit in enumerate(fits):
        for k, (p, sd) in enumerate(zip(fit["P"], fit["P_sd"])):
            if p <= 0:
                raise ValueError(f"joint {JOINTS[i]}: gravity on segment {i + k + 1} fitted as {p:.3g} (not positive)")
            row = np.zeros(6)
            row[i], row[3 + i + k] = 1.0, 1.0
            rows.append(row), rhs.append(np.log(p)), weights.append(p / max(sd, 1e-9 * p))
    mean_gain = sum(np.log(0.5 * (1.0 + 1.0 / f["kappa"])) for f in fits)
    rows.append(np.array([1.0, 1.0, 1.0, 0, 0, 0])), rhs.append(mean_gain), weights.append(1e6)
    A, b, w = np.array(rows), np.array(rhs), np.array(weights)
    u, *_ = np.linalg.lstsq(A * w[:, None], b * w, rcond=None)
    cov = np.linalg.pinv((A * w[:, None]).T @ (A * w[:, None]))
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    s, rho = np.exp(u[:3]), np.exp(u[3:])
    return s, s * sd[:3], rho, rho * sd[3:]


def check_moved(data):
    """Refuses a joint that never broke away: on its steady samples it must move as commanded."""
    v, vd, mask = data["state"][:, 3:], data["desired_velocity"], data["mask"]
    for i, name in enumerate(JOINTS):
        use = mask[:, i]
        moving = np.mean(np.sign(v[use, i]) == np.sign(vd[use, i])) if use.any() else 0.0
        if moving < 0.8:
            raise ValueError(f"joint {name} never broke away (it moved as commanded in {100 * moving:.0f} % of the sweep)")


def fit_calibration(data, scenario: Scenario, hand_label) -> Calibration:
    """The calibration from recorded sweeps (``run_sweeps``); ValueError if it does not fit."""
    check_moved(data)
    gamma = gravity_regressors(scenario, data["state"][:, :3])
    fits = [fit_joint(i, data["torque"], data["desired_velocity"], gamma, data["mask"]) for i in range(3)]
    for name, fit in zip(JOINTS, fits):
        if not all(np.isfinite([fit["residual"], fit["noise"], *fit["P"]])):
            raise ValueError(f"joint {name}: the fit gave no number (too few moving samples?)")
    s, s_sd, rho, rho_sd = split_scales(fits)
    kappa = np.array([f["kappa"] for f in fits])
    kappa_rel = np.array([f["kappa_sd"] for f in fits]) / kappa
    calibration = Calibration(
        hand=hand_label, motor=scenario.motor, gain_drive=list(1.0 / s), gain_drive_sd=list(s_sd / s**2),
        gain_backdrive=list(1.0 / (s * kappa)), gain_backdrive_sd=list(np.hypot(s_sd / s, kappa_rel) / (s * kappa)),
        offset_nm=[f["offset"] for f in fits], offset_sd=[f["offset_sd"] for f in fits],
        coulomb_nm=[f["coulomb"] / si for f, si in zip(fits, s)], coulomb_sd=[f["coulomb_sd"] / si for f, si in zip(fits, s)],
        viscous_nm_s_per_rad=[f["viscous"] / si for f, si in zip(fits, s)], viscous_sd=[f["viscous_sd"] / si for f, si in zip(fits, s)],
        mass_scale=list(rho), mass_scale_sd=list(rho_sd), residual_rms_nm=[f["residual"] for f in fits],
        noise_nm=[f["noise"] for f in fits], samples=[f["samples"] for f in fits],
        back_driven_samples=[f["back_driven"] for f in fits], gravity_in_hand=gravity_in_hand(scenario),
    )
    calibration.validate()
    return calibration


def report(calibration: Calibration):
    """A short text report of a calibration."""
    lines = [f"calibration of {calibration.hand or 'a hand'} ({calibration.motor})"
             + ("" if calibration.reference_stiffness_n_per_mm is None else
                f", absolute scale from a {calibration.reference_stiffness_n_per_mm:g} N/mm reference press "
                f"(x{calibration.reference_scale:.4f}" + ("" if calibration.reference_uncertainty is None else
                                                          f", known to ±{100 * calibration.reference_uncertainty:.1f} %") + ")"),
             f"{'joint':<12} {'gain driving':>13} {'back-driven':>13} {'offset mN·m':>13} {'Coulomb mN·m':>14} "
             f"{'viscous':>8} {'mass':>7} {'resid/noise':>11}"]
    c = calibration
    for i, name in enumerate(JOINTS):
        lines.append(f"{name:<12} {c.gain_drive[i]:>6.4f}±{c.gain_drive_sd[i]:.4f} {c.gain_backdrive[i]:>6.4f}±{c.gain_backdrive_sd[i]:.4f} "
                     f"{1e3 * c.offset_nm[i]:>7.2f}±{1e3 * c.offset_sd[i]:.2f} "
                     f"{1e3 * c.coulomb_nm[i]:>8.2f}±{1e3 * c.coulomb_sd[i]:.2f} {c.viscous_nm_s_per_rad[i]:>8.4f} "
                     f"{c.mass_scale[i]:>7.4f} "
                     f"{c.residual_rms_nm[i] / max(c.noise_nm[i], 1e-12):>6.2f} (max {MAX_RESIDUAL_OVER_NOISE:g})"
                     + ("  *" if back_driven_unseen(c.back_driven_samples[i], c.samples[i]) else ""))
    if c.free_space_stiffness_n_per_m is not None:
        depth, duration, rate, cycles = (c.free_space_press[k] for k in (0, 1, 2, 6))
        lines.append(f"free space: the finger shows {c.free_space_stiffness_n_per_m:+.3f} N/m (95 % ± {c.free_space_half_width:.3f}) "
                     f"with nothing to press ({depth:g} mm in {duration:g} s at {rate:g} Hz, {cycles:g} "
                     f"cycle{'s' if cycles != 1 else ''}): subtracted from estimates of that press"
                     + ("" if c.reference_stiffness_n_per_mm is None else
                        ", the reference's " + ("included" if c.free_space_in_reference else "not (it started elsewhere)")))
    if any(map(back_driven_unseen, c.back_driven_samples, c.samples)):
        lines.append("* never back-driven in the sweeps (its friction exceeds the gravity on it): the back-driven "
                     "gain is the driving one over the XL330's published ratio, not identified")
    return "\n".join(lines)


def calibrate(scenario: Scenario, config=None, reference_stiffness_n_per_mm=None, reference_object=None,
              settings=SweepSettings(), before_reference=None, reference_tolerance_percent=0.0, reference_error_percent=0.0):
    """Runs the sweeps and fits them, then the press of nothing (``calibration.presses``); then, if a
    reference is given, presses it to fix the scale.

    Args:
        scenario: the settings (simulation: its hand; hardware: rate and gains).
        config: a ``hardware.HardwareConfig`` to calibrate the hand on its bus; None simulates.
        reference_stiffness_n_per_mm: the known stiffness of a reference object to press (simulation:
            a custom object of it unless ``reference_object`` names a Table I object).
        reference_object: simulation only: the Table I object pressed as the reference.
        before_reference: called once the finger is done in free space, before the reference press
            (on a hand: to have the object placed, torque off; the command line asks).
        settings: the sweeps (``SweepSettings``; ``calibrate --sweeps`` sets their time), checked first.
        reference_tolerance_percent: how well the reference's stiffness is known, % of it, a bound: it
            fixes every later estimate's scale, so it adds to the scale's uncertainty.
        reference_error_percent: simulation only: the simulated reference is this much stiffer than
            declared, % (a study of an imperfect reference; the calibration is told only the declared).

    Returns:
        (Calibration, sweep data, hand time in s).
    """
    if reference_object is not None and reference_stiffness_n_per_mm is None and config is None:
        reference_stiffness_n_per_mm = scenario.__class__(object=reference_object).target().stiffness_n_per_mm
    if reference_stiffness_n_per_mm is not None and not (np.isfinite(reference_stiffness_n_per_mm)
                                                         and reference_stiffness_n_per_mm > 0):
        raise ValueError(f"reference stiffness must be a positive number of N/mm, got {reference_stiffness_n_per_mm}")
    if not (np.isfinite(reference_tolerance_percent) and 0.0 <= reference_tolerance_percent <= 30.0):
        raise ValueError(f"reference tolerance must be 0 to 30 % of the reference's stiffness, got {reference_tolerance_percent}")
    if reference_error_percent and (config is not None or reference_object is not None):
        raise ValueError("a reference error is for a simulated custom reference only (a study)")
    settings.check()
    scenario = as_calibrated(scenario)
    check_gravity_loads(scenario)
    if config is None:
        data = run_sweeps(scenario, settings=settings)
        fitted, label = replace(scenario, contact_configuration_rad=data["start_pose"]), scenario.hand_label
    else:
        data, scenario = sweeps_on_hand(scenario, config, settings)
        fitted, label = scenario, f"the hand on {config.port}"
    calibration = fit_calibration(data, fitted, label)  # at the pose as read, as the hand knows it
    calibration, seconds = with_free_space_press(scenario, config, calibration)
    hand_time = settings.duration + seconds
    if reference_stiffness_n_per_mm is not None:
        if before_reference is not None:
            before_reference()
        truth = reference_stiffness_n_per_mm * (1.0 + 1e-2 * reference_error_percent)
        estimated, uncertainty, subtracted, seconds, (ratios, spreads), loaded = reference_press(
            scenario, config, calibration, reference_stiffness_n_per_mm, reference_object, truth)
        # A tolerance is a bound on the reference's stiffness, not a spread: it adds to the press's own
        # half-width, so a reference off by all of it still lies inside every later interval.
        tolerance = 1e-2 * reference_tolerance_percent
        uncertainty = None if uncertainty is None else float(uncertainty + tolerance)
        if loaded[0] is not None:  # its friction level under load, scaled with the rest below
            calibration = replace(calibration, **dict(zip(REFERENCE_FRICTION_KEYS, loaded)))
        calibration = replace(with_reference(calibration, reference_stiffness_n_per_mm, estimated, uncertainty, subtracted),
                              reference_by_cycle=ratios, reference_uncertainty_by_cycle=[u + tolerance for u in spreads])
        hand_time += seconds
    return calibration, data, hand_time


def predicted_torque(data, calibration: Calibration, scenario: Scenario):
    """What the calibration says the reading should have been on the sweeps, N·m (N, 3): the
    torque model (``systems.torque_model``) solved for the reading, at the commanded velocity."""
    gamma = gravity_regressors(scenario, data["state"][:, :3])
    hold = np.einsum("nil,l->ni", gamma, np.asarray(calibration.mass_scale))
    v = data["desired_velocity"]
    friction = np.sign(v) * np.asarray(calibration.coulomb_nm) + np.asarray(calibration.viscous_nm_s_per_rad) * v
    # Driving or back-driven by the motor's torque (holding torque plus friction), as the fit classifies.
    gain = np.where(drives(hold + friction, v), calibration.gain_drive, calibration.gain_backdrive)
    return (hold + friction) / gain + np.asarray(calibration.offset_nm)
