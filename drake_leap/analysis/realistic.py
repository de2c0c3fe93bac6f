"""The realistic-hand figures (``drake-leap bench --realistic``): for each seeded hand, a free-space
calibration and one with a reference press, then each Table I object estimated three ways, beside
the ideal hand's trial for the wall-time ratio.

Two sweeps through the engine (``analysis.sweep``), on one Dask cluster when they are large enough:
the calibrations (each YAML written by the parent), then every trial. Lock-step simulation,
deterministic.
"""

import contextlib
import functools
import os
import tempfile
from dataclasses import replace

import numpy as np

from drake_leap.analysis.report import fmt
from drake_leap.analysis.results import records
from drake_leap.analysis.sweep import IN_PROCESS_BELOW, dask_client, run_sweep, summary_view
from drake_leap.scenario import REAL_MOTOR_SETTINGS, Scenario, real_motor_scenario
from drake_leap.systems.spring_object import OBJECTS
from drake_leap.trials import RunStopped, simulate

REFERENCE_N_PER_MM = 0.05  # the reference press's object: a custom 0.05 N/mm spring, none of the six
CALIBRATIONS = (("free_space", None), ("reference", REFERENCE_N_PER_MM))
WITHIN_PERCENT = (1.0, 3.0, 5.0)  # the shares of trials reported within these |errors|
# How far each object's pose is from the calibration's, per joint (within POSE_TOLERANCE_RAD, so the
# free-space stiffness still applies; many encoder counts, so the read pose's error is another).
POSE_SPREAD_RAD = 0.02
METHODS = ("calibrated", "free_space", "paper")
# The paper's method as published: its own loop too (50 Hz and its gains), not the real-motor one.
PAPER = {"method": "paper", **{key: getattr(Scenario(), key) for key in REAL_MOTOR_SETTINGS}}


def calibration_trial(scenario: Scenario, keep_log=False, sweeps=None, reference_error_percent=0.0,
                      reference_tolerance_percent=0.0):
    """The engine's trial for a calibration: ``scenario``'s hand calibrated in free space (``sweeps``:
    ``calibration.SweepSettings``, default its own), then with a reference press on
    ``stiffness_n_per_mm`` if given, declared so but ``reference_error_percent`` stiffer, and known to
    ``reference_tolerance_percent``; (summary: the calibration's YAML text and its hand time, or why it
    was refused, no log)."""
    from drake_leap.calibration.routine import calibrate
    from drake_leap.calibration.sweeps import SweepSettings
    from drake_leap.calibration.file import save_calibration

    try:
        calibration, _, hand_time = calibrate(replace(scenario, stiffness_n_per_mm=None),
                                              reference_stiffness_n_per_mm=scenario.stiffness_n_per_mm,
                                              settings=sweeps or SweepSettings(),
                                              reference_error_percent=reference_error_percent if scenario.stiffness_n_per_mm else 0.0,
                                              reference_tolerance_percent=reference_tolerance_percent)
    except ValueError as e:  # refused (the fit does not describe this hand): counted, not fatal to the grid
        return {"calibration_yaml": None, "hand_time_s": None, "refused": str(e)}, None
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "calibration.yaml")
        save_calibration(calibration, path)
        with open(path) as f:
            text = f.read()
    return {"calibration_yaml": text, "hand_time_s": hand_time}, None


def stopped_or_not(scenario: Scenario, keep_log=False):
    """The engine's trial: (``simulate``'s summary, no log); for a run stopped at a safety limit, the
    summary of what it recorded (its ``stop_reason`` says why): a stopped trial counts with the
    estimate it had."""
    try:
        return simulate(scenario)[0], None
    except RunStopped as e:
        return e.summary, None


def check_trial(scenario: Scenario, keep_log=False):
    """The engine's trial for the in-session check (``calibration.check``): the press of nothing again
    on ``scenario``'s hand as it is now, through its calibration; (summary: its status and why, no log)."""
    from drake_leap.calibration.check import check_calibration
    from drake_leap.calibration.file import load_calibration

    report = check_calibration(scenario, load_calibration(scenario.calibration))
    return {"check_status": report["status"], "check_reason": report["reason"]}, None


def summary_rows(table):
    """The table's summaries in trial order; a failed trial raises its error (the figures need all)."""
    rows = [summary_view(row) for row in records(table)]
    for row in rows:
        if row["error"] is not None:
            raise ValueError(f"trial {row['trial']} (seed {row['seed']}, {row['object'] or 'reference'}): {row['error']}")
    return rows


def trial_pose(base: Scenario, seed, index):
    """Where the finger meets object ``index`` of hand ``seed``: the calibration's pose, each joint
    moved by up to ``POSE_SPREAD_RAD`` (seeded). On a hand every object is met at a pose of its own, so
    its start pose, read through the encoders, is off by another fraction of a count than the
    reference's was; pressed all from one pose, the reference press would absorb that error."""
    rng = np.random.default_rng([seed, index])
    return [float(q) for q in np.asarray(base.contact_configuration_rad) + rng.uniform(-POSE_SPREAD_RAD, POSE_SPREAD_RAD, 3)]


def _grid(base, seeds, objects, paths, hand_effects=None):
    """The trials: per seed and object the three methods (on the hand as ``hand_effects`` changed it
    since its calibration, at the object's own pose, ``trial_pose``), then the ideal hand; with their keys."""
    trials, keys = [], []
    for seed in seeds:
        hand = replace(base, hand="realistic", seed=seed, hand_effects=dict(hand_effects or {}))
        for index, name in enumerate(objects):
            obj = dict(object=name, stiffness_n_per_mm=None, diameter_mm=None)
            options = {"calibrated": {"calibration": paths[seed, "reference"]},
                       "free_space": {"calibration": paths[seed, "free_space"]}, "paper": PAPER}
            met = replace(hand, contact_configuration_rad=trial_pose(base, seed, index))
            trials += [replace(met, **obj, **options[key]) for key in METHODS] + [replace(base, **obj)]
            keys += [(seed, name, key) for key in METHODS] + [(seed, name, "ideal")]
    return trials, keys


def realistic_grid(seeds=range(1, 21), objects=tuple(OBJECTS), base: Scenario = None, progress=False, workers=None,
                   sweeps=None, hand_effects=None, check=False, reference_error_percent=0.0, reference_tolerance_percent=0.0):
    """The realistic-hand figures: for each seed, a free-space calibration and one with a reference
    press (a 0.05 N/mm object), then each object with (a) both, (b) free space only, (c) the paper's
    method, and the ideal hand's trial. ``progress``: the engine's progress bar (a terminal's stderr);
    ``workers`` as ``sweep.run_sweep``'s; ``sweeps``: the calibrations' ``SweepSettings`` (default its own);
    ``hand_effects``: how each hand changed between its calibration and its trials (``hands.HAND_EFFECTS``);
    ``check``: the in-session check on each hand as its trials find it, before them (``check_trial``);
    ``reference_error_percent``, ``reference_tolerance_percent``: an imperfect reference (``calibration_trial``).

    Returns:
        dict: rows (one per seed and object, errors in %; none for a hand whose calibration was refused,
        ``refused_calibrations`` says why), per-method worst and median |error|, the
        calibrations' hand time and sweeps' time and rate (``sweeps_s``, ``sweeps_rate_hz``), and the wall time of realistic trials
        over ideal ones.
    """
    from drake_leap.calibration.sweeps import SweepSettings

    base, seeds, sweeps = base or real_motor_scenario(hand="ideal"), list(seeds), (sweeps or SweepSettings()).check()
    hands = [replace(base, hand="realistic", seed=seed, object=None, stiffness_n_per_mm=k) for seed in seeds
             for _, k in CALIBRATIONS]
    large = workers != 0 and (workers is not None or len(seeds) * len(objects) * 4 >= IN_PROCESS_BELOW)
    with (dask_client(workers) if large else contextlib.nullcontext()) as client, tempfile.TemporaryDirectory() as folder:
        engine = {"client": client, "workers": None if large else 0, "progress": progress}
        trial_fn = functools.partial(calibration_trial, sweeps=sweeps, reference_error_percent=reference_error_percent,
                                     reference_tolerance_percent=reference_tolerance_percent)
        calibrations, paths, refused = summary_rows(run_sweep(hands, trial_fn=trial_fn, **engine)), {}, {}
        for n, row in enumerate(calibrations):
            seed, (key, _) = seeds[n // 2], CALIBRATIONS[n % 2]
            if row.get("calibration_yaml") is None:
                refused.setdefault(seed, f"{key}: {row['refused']}")
                continue
            paths[seed, key] = os.path.join(folder, f"{key}_{seed}.yaml")
            with open(paths[seed, key], "w") as f:
                f.write(row["calibration_yaml"])
        seeds = [seed for seed in seeds if seed not in refused]  # a hand whose calibration was refused has no trials
        if not seeds:
            raise ValueError(f"every hand's calibration was refused, e.g. seed {next(iter(refused))}'s: {next(iter(refused.values()))}")
        trials, keys = _grid(base, seeds, objects, paths, hand_effects)
        results = dict(zip(keys, summary_rows(run_sweep(trials, trial_fn=stopped_or_not, **engine))))
        checks = None
        if check:
            hands = [replace(base, hand="realistic", seed=seed, object=None, calibration=paths[seed, "reference"],
                             hand_effects=dict(hand_effects or {})) for seed in seeds]
            checks = dict(zip(seeds, summary_rows(run_sweep(hands, trial_fn=check_trial, **engine))))
    figures = _figures(results, seeds, objects, base, [r["hand_time_s"] for r in calibrations if r["hand_time_s"] is not None], checks)
    return figures | {"refused_calibrations": refused, "reference_error_percent": reference_error_percent,
                      "reference_tolerance_percent": reference_tolerance_percent, "sweeps_s": sweeps.duration, "sweeps_rate_hz": sweeps.rate_hz, "hand_effects": dict(hand_effects or {}),
                      "hand_rpy_deg": base.hand_rpy_deg}


def _figures(results, seeds, objects, base, hand_times, checks=None):
    """The rows and summary of ``realistic_grid`` from its trials' summaries {(seed, object, method): summary}
    (and the checks' {seed: summary}, if run)."""
    rows, walls = [], {"realistic": [], "ideal": []}
    for seed in seeds:
        for name in objects:
            row = {"seed": seed, "object": name, "true_stiffness_n_per_mm": results[seed, name, "paper"]["true_stiffness_n_per_mm"]}
            if checks is not None:
                row["check_status"] = checks[seed]["check_status"]
            for key in METHODS:
                result = results[seed, name, key]
                row[key] = result["error_percent"]
                row[key + "_estimate"] = result["estimated_stiffness_n_per_mm"]
                row[key + "_interval"] = result["stiffness_interval_n_per_mm"]
                row[key + "_status"] = result["status"]
                row[key + "_deepest_mm"], row[key + "_press_end"] = result["deepest_deformation_mm"], result["press_end"]
                if result["stop_reason"] is not None:
                    row[key + "_stopped"] = result["stop_reason"]
            rows.append(row)
            end_time = replace(base, object=name).end_time
            walls["realistic"].append(results[seed, name, "calibrated"]["wall_time_s"] / replace(
                base, hand="realistic", seed=seed, object=name).end_time)
            walls["ideal"].append(results[seed, name, "ideal"]["wall_time_s"] / end_time)
    summary = {}
    for key in METHODS:
        # A trial with no estimate (its status says why) counts as outside every share; the worst and
        # the median are of the estimates given.
        errors = np.abs([r[key] for r in rows if r[key] is not None])
        given = np.concatenate([errors, np.full(len(rows) - len(errors), np.inf)])
        # The shares within 1, 3 and 5 %: with the median, the figures a draw of the noise moves least.
        summary[key] = {"worst_percent": float(np.max(errors)) if len(errors) else None,
                        "median_percent": float(np.median(errors)) if len(errors) else None,
                        "within_percent": {f"{t:g}": float(100.0 * np.mean(given <= t)) for t in WITHIN_PERCENT},
                        "stopped": sum(key + "_stopped" in r for r in rows), "no_estimate": len(rows) - len(errors),
                        "ended_at_precision": sum(r[key + "_press_end"] == "precision" for r in rows),
                        "median_deepest_mm": float(np.median([r[key + "_deepest_mm"] for r in rows]))}
    wall_real, wall_ideal = float(np.median(walls["realistic"])), float(np.median(walls["ideal"]))
    checked = None if checks is None else checked_figures(rows, checks, base.precision_percent)
    return {"rows": rows, "summary": summary, "coverage": coverage_figures(rows, base.precision_percent), "checked": checked,
            "stop_at_precision": base.stop_at_precision, "precision_percent": base.precision_percent, "depth_mm": base.depth_mm,
            "calibration_hand_time_s": float(np.max(hand_times)),
            "realistic_real_time_factor": 1.0 / wall_real, "ideal_real_time_factor": 1.0 / wall_ideal,
            "realistic_over_ideal_wall": wall_real / wall_ideal, "seeds": seeds, "objects": list(objects)}


def checked_figures(rows, checks, precision_percent=2.0):
    """What the in-session check did: how many hands it flagged, and the calibrated trials of the hands
    it passed (worst and median |error|, coverage and the converged shares, as ``coverage_figures``)."""
    from drake_leap.analysis.report import coverage, interval_figures

    flagged = sorted(seed for seed, c in checks.items() if c["check_status"] != "consistent")
    passed = [r for r in rows if r["seed"] not in flagged]
    errors = np.abs([r["calibrated"] for r in passed if r["calibrated"] is not None])
    table = method_table(passed, "calibrated", precision_percent)
    return {"hands": len(checks), "flagged": len(flagged), "flagged_seeds": flagged, "trials_passed": len(passed),
            "worst_percent": float(np.max(errors)) if len(errors) else None,
            "median_percent": float(np.median(errors)) if len(errors) else None,
            "coverage": coverage(table) if passed else None, **(interval_figures(table) if passed else {})}


def method_table(rows, method, precision_percent=2.0):
    """The grid's rows of one method as a results table (the columns ``analysis.report`` reads)."""
    import pandas as pd

    return pd.DataFrame({"object": [r["object"] for r in rows], "seed": [r["seed"] for r in rows],
                         "true_stiffness_n_per_mm": [r["true_stiffness_n_per_mm"] for r in rows],
                         "estimated_stiffness_n_per_mm": [r[method + "_estimate"] for r in rows],
                         "stiffness_interval_n_per_mm": [r[method + "_interval"] for r in rows],
                         "status": [r[method + "_status"] for r in rows], "error_percent": [r[method] for r in rows],
                         "precision_percent": [precision_percent] * len(rows)})


def coverage_figures(rows, precision_percent=2.0):
    """By method, over all objects and by object: coverage with its Wilson 95 % interval, median
    half-width, the share converged and the share converged but wrong (``report.interval_figures``)."""
    from drake_leap.analysis.report import coverage, interval_figures

    out = {}
    for method in METHODS:
        table = method_table(rows, method, precision_percent)
        groups = {"all": table, **{name: rows_ for name, rows_ in table.groupby("object", sort=False)}}
        out[method] = {name: {"trials": len(g), "coverage": coverage(g), **interval_figures(g)} for name, g in groups.items()}
    return out


def _pct(share):
    """A share as a percentage, or a dash where there is none."""
    return "—" if share is None else f"{100 * share:.1f} %"


def coverage_text(result, by_object=False):
    """``coverage_figures`` as lines: one per method (and, ``by_object``, per object under it)."""
    lines = ["  intervals: truth inside the 95 % interval (Wilson 95 %), median half-width, converged, converged but wrong"]
    for method in METHODS:
        for name, c in result["coverage"][method].items():
            if name != "all" and not by_object:
                continue
            label = method if name == "all" else f"  {name}"
            lines.append(f"    {label:<14} {_pct(c['coverage'])} [{_pct(c['coverage_wilson_low'])}, {_pct(c['coverage_wilson_high'])}]"
                         f" of {c['trials']}, half-width {'—' if c['median_half_width_percent'] is None else format(c['median_half_width_percent'], '.2f') + ' %'},"
                         f" converged {_pct(c['converged_share'])}, of which wrong {_pct(c['converged_wrong_share'])}")
    return lines


def realistic_grid_text(result, by_object=False):
    """The realistic-hand figures as text."""
    effects = ", ".join(f"{k}={v:g}" for k, v in result.get("hand_effects", {}).items())
    pose = result.get("hand_rpy_deg")
    lines = [f"realistic hand, {len(result['objects'])} objects x seeds {result['seeds'][0]}..{result['seeds'][-1]}: |error| %"
             + (f" (the hands changed since their calibration: {effects})" if effects else "")
             + (f" (palm roll-pitch-yaw {', '.join(f'{a:g}' for a in pose)} degrees)" if pose else "")
             + (f" (the reference {result['reference_error_percent']:+g} % off what it was declared, known to "
                f"±{result['reference_tolerance_percent']:g} %)" if result.get("reference_error_percent") or
                result.get("reference_tolerance_percent") else "")]
    names = {"calibrated": "calibrated (free space + reference press)", "free_space": "free-space calibration only",
             "paper": "the paper's method"}
    for key, name in names.items():
        s = result["summary"][key]
        within = " / ".join(f"{share:.0f}" for share in s["within_percent"].values())
        lines.append(f"  {name:<44} worst {fmt(s['worst_percent'], '7.2f')}   median {fmt(s['median_percent'], '6.2f')}"
                     f"   within {' / '.join(s['within_percent'])} %: {within} %   ({s['stopped']} stopped at a safety limit"
                     f", {s.get('no_estimate', 0)} with no estimate)")
    if result.get("stop_at_precision"):
        lines.append(f"  each press to end once within ±{result['precision_percent']:g} % (of {result['depth_mm']:g} mm): "
                     + "; ".join(f"{key.replace('_', ' ')} {result['summary'][key]['ended_at_precision']} ended early, median "
                                 f"deepest {result['summary'][key]['median_deepest_mm']:.2f} mm" for key in METHODS))
    refused = result.get("refused_calibrations") or {}
    if refused:
        lines.append(f"  calibration refused on {len(refused)} of {len(refused) + len(result['seeds'])} hands, their trials not run: "
                     + "; ".join(f"seed {seed} ({reason})" for seed, reason in refused.items()))
    lines += coverage_text(result, by_object)
    c = result.get("checked")
    if c is not None:
        lines.append(f"  the in-session check (drake-leap check) before the trials: {c['flagged']} of {c['hands']} hands "
                     f"check_calibration; the calibrated trials of the {c['hands'] - c['flagged']} it passed ({c['trials_passed']}): "
                     f"worst {fmt(c['worst_percent'], '.2f')}, median {fmt(c['median_percent'], '.2f')} %, truth inside "
                     f"{_pct(c['coverage'])} [{_pct(c.get('coverage_wilson_low'))}, {_pct(c.get('coverage_wilson_high'))}], "
                     f"converged {_pct(c.get('converged_share'))}, of which wrong {_pct(c.get('converged_wrong_share'))}")
    lines.append(f"  trial: {result['realistic_real_time_factor']:.1f}x real time (ideal {result['ideal_real_time_factor']:.1f}x, "
                 f"wall ratio {result['realistic_over_ideal_wall']:.2f}); calibration {result['calibration_hand_time_s']:.1f} s of hand time "
                 f"({result['sweeps_s']:g} s of sweeps at {result['sweeps_rate_hz']:g} Hz)")
    return "\n".join(lines)
