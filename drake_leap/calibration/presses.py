"""The calibration's presses, after its sweeps (``calibration``): a press and release in free space,
which gives the stiffness the hand shows with nothing to press, and one on an object of known
stiffness, which fixes the absolute force scale that gravity cannot see (``calibration.file``).
Each runs the trials' press exactly, holds included (shorter holds here than in the trials moved the
realistic grid's median from 0.56 to 0.75-0.79 %), through the calibration so far, on the simulated
hand or the bus."""

import os
import tempfile
from dataclasses import replace

import numpy as np

from drake_leap.calibration.file import Calibration, free_space_press_of, save_calibration
from drake_leap.calibration.interval import Z95, origin_fitted, origin_share, uniform_half_width
from drake_leap.consistency import friction_under_load
from drake_leap.summary import cycle_half_width
from drake_leap.systems.cycle_estimator import hac_fit
from drake_leap.systems.trajectory import cycle_end_times
from drake_leap.trials import run_on_hand, simulate

REFERENCE_FRICTION_KEYS = ("reference_friction_n", "reference_friction_half_width_n", "reference_peak_force_n")
SCALED_BY_REFERENCE = ("gain_drive", "gain_drive_sd", "gain_backdrive", "gain_backdrive_sd", "coulomb_nm", "coulomb_sd",
                       "viscous_nm_s_per_rad", "viscous_sd", "mass_scale", "mass_scale_sd")  # every true torque, the masses


def with_reference(calibration: Calibration, known_n_per_mm, estimated_n_per_mm, uncertainty=None,
                   free_space_subtracted=False) -> Calibration:
    """The calibration with its absolute scale fixed by a press on an object of known stiffness: every
    true torque (gains, friction levels), the masses and the free-space stiffness scaled by
    known/estimated; ``uncertainty``, the press's relative half-width, is the scale's;
    ``free_space_subtracted``: whether the press's estimate had the free-space stiffness subtracted."""
    if not (np.isfinite(estimated_n_per_mm) and estimated_n_per_mm > 0):
        raise ValueError(f"the reference press gave no usable estimate ({estimated_n_per_mm})")
    f = known_n_per_mm / estimated_n_per_mm * calibration.reference_scale
    g = f / calibration.reference_scale
    scaled = {key: [g * x for x in getattr(calibration, key)] for key in SCALED_BY_REFERENCE}
    if calibration.free_space_stiffness_n_per_m is not None:  # a force per deformation, of the true torques too
        scaled |= {"free_space_stiffness_n_per_m": g * calibration.free_space_stiffness_n_per_m,
                   "free_space_half_width": g * calibration.free_space_half_width}
        scaled |= {key: [g * x for x in getattr(calibration, key)] for key in ("free_space_by_cycle", "free_space_half_width_by_cycle")}
    if calibration.free_space_friction_n is not None:  # a force, of the true torques too
        scaled |= {"free_space_friction_n": g * calibration.free_space_friction_n,
                   "free_space_friction_half_width_n": g * calibration.free_space_friction_half_width_n}
    if calibration.reference_friction_n is not None:  # the reference press's own, forces too
        scaled |= {key: g * getattr(calibration, key) for key in REFERENCE_FRICTION_KEYS}
    out = replace(calibration, **scaled, reference_scale=f, reference_stiffness_n_per_mm=float(known_n_per_mm),
                  reference_uncertainty=None if uncertainty is None else float(uncertainty),
                  free_space_in_reference=bool(free_space_subtracted))
    out.validate()
    return out


def _press(press, config, calibration, free_space=False):
    """A press and release through ``calibration``, simulated (``free_space``: with nothing to press)
    or on the hand on the bus: (summary, logs, station)."""
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "calibration.yaml")
        save_calibration(calibration, path)
        press = replace(press, calibration=path, method="project")
        # The whole press, never ended early, whatever the trials are to do.
        press = replace(press, protocol=press.press_protocol, cycles=press.press_cycles, stop_at_precision=False)
        if config is None:
            return simulate(press, free_space=free_space)
        return run_on_hand(press, config, realtime=None)  # unpaced on the lock-step emulator only


def with_free_space_press(scenario, config, calibration):
    """The calibration with the stiffness the hand shows with nothing to press (``calibration.file``):
    the cycle estimate of the trials' press and release in free space (the thumb out of the way),
    through the calibration so far; and its hand time (of the press as run: the scenario's protocol
    with the calibration, press and release unless one is given)."""
    press = replace(scenario, object=None, stiffness_n_per_mm=None, diameter_mm=None)
    _, logs, station = _press(press, config, calibration, free_space=True)
    # The cycle fit as it is: with nothing to press it may be 0 or below, which a summary of an
    # object's estimate would not give as a number.
    k, half = float(logs["cycle_stiffness"][-1, 0]), cycle_half_width(logs, station.scenario)
    if not (np.isfinite(k) and np.isfinite(half)):
        raise ValueError(f"the free-space press gave no estimate ({k:g} ± {half:g} N/m): did the finger move?")
    # The friction level its fit finds beyond the model's, what a check compares (none without a release).
    friction, friction_half, _ = friction_under_load(logs["cycle_sample"], origin_fitted(station.scenario))
    known = station.scenario  # the press as the hand knows it: its start pose as read
    by_cycle = cumulative_fits(logs, known)
    return replace(calibration, free_space_stiffness_n_per_m=float(k), free_space_half_width=float(half),
                   free_space_by_cycle=[a for a, _, _ in by_cycle], free_space_half_width_by_cycle=[h for _, h, _ in by_cycle],
                   free_space_friction_n=friction, free_space_friction_half_width_n=friction_half,
                   free_space_press=free_space_press_of(known),
                   free_space_pose_rad=[float(q) for q in known.contact_configuration_rad],
                   origin_fitted=origin_fitted(known)), known.end_time


def reference_press(scenario, config, calibration, known, reference_object, truth=None):
    """The estimate of the reference object (the trials' press) with the free-space calibration, N/mm, how far it may be off
    relative to itself (``cycle_half_width``: not the scale it fixes, nor the free-space stiffness,
    which the estimates' intervals take with it: ``calibration.interval.free_space_half_width``), whether that
    stiffness was subtracted from it (the press from the free-space press's pose), and its hand time.
    ``truth``: simulation only, the simulated reference's stiffness when it is not the ``known`` one
    declared (a study of an imperfect reference)."""
    if config is None:
        press = replace(scenario, object=reference_object, stiffness_n_per_mm=None if reference_object else truth or known,
                        diameter_mm=None)
    else:
        press = replace(scenario, object=None, stiffness_n_per_mm=None)
    _, logs, station = _press(press, config, calibration)
    k = 1e-3 * float(logs["cycle_stiffness"][-1, 0])
    half = 1e-3 * cycle_half_width(logs, station.scenario)
    subtracted = calibration.free_space_applies(station.scenario)
    # The press's own origin, read through encoders, enters as in a trial's interval (uniform, at 95 %).
    origin = uniform_half_width(origin_share(logs["cycle_sample"], station.scenario))
    return (k, (float(np.hypot(half / k, origin)) if np.isfinite(half) and k > 0 else None), subtracted,
            station.scenario.end_time,
            reference_by_cycle(cumulative_fits(logs, station.scenario), calibration if subtracted else None),
            friction_under_load(logs["cycle_sample"], origin_fitted(station.scenario)))


def cumulative_fits(logs, scenario):
    """The cycle fit of a press's samples up to the end of each of its cycles (``cycle_end_times``):
    [(K, its 95 % half-width, N/m; the origin's share of K, ``origin_share``)]; NaNs where a cycle gave
    no fit of both branches."""
    ends = cycle_end_times(scenario.press_protocol, scenario.duration_s, scenario.hold_s, scenario.press_cycles)
    windows = [logs["cycle_sample"][logs["time"] <= end + 1e-9] for end in ends]
    fits = [hac_fit(samples, origin=origin_fitted(scenario)) for samples in windows]
    return [(float(f.coefficients[0]), float(Z95 * np.sqrt(max(f.covariance[0, 0], 0.0))), origin_share(samples, scenario))
            if f is not None and f.both else (float("nan"), float("nan"), float("nan"))
            for f, samples in zip(fits, windows)]


def reference_by_cycle(fits, free_space=None):
    """The reference press's estimate from its cycles so far over its whole one, and their relative
    half-widths (``Calibration.reference_by_cycle``), from ``cumulative_fits``, each less the
    free-space stiffness of as many cycles where it was subtracted (``free_space``: the calibration
    that measured it), the origin's share with them (uniform, at 95 %). A cycle with no positive
    estimate gets a ratio of 0 and an uncertainty of 1: ``Calibration.at_cycle`` then has none."""
    offsets = free_space.free_space_by_cycle if free_space is not None else [0.0] * len(fits)
    estimates = [k - a for (k, _, _), a in zip(fits, offsets)]
    whole = estimates[-1] if estimates else float("nan")
    usable = [np.isfinite(k) and k > 0 and np.isfinite(whole) and whole > 0 for k in estimates]
    return ([float(k / whole) if ok else 0.0 for k, ok in zip(estimates, usable)],
            [float(np.hypot(h / k, uniform_half_width(o))) if ok else 1.0 for k, (_, h, o), ok in zip(estimates, fits, usable)])
