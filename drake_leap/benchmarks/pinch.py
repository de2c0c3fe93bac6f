"""``drake-leap bench --pinch``: the pinch grasp's figures (docs/pinch.md). The six Table I objects,
and held-out grasps drawn from seeds (stiffness, diameter, μ and press depth: none of them tuned on),
each through ``pinch.grasp.simulate_pinch`` on the sweep engine (Dask). What the hand concluded is
judged against Drake's truth, which only this judging reads: whether the object stayed, and how far
its contacts slid."""

import numpy as np

from drake_leap.analysis.report import wilson_interval
from drake_leap.analysis.sweep import dask_client, run_sweep, summary_view
from drake_leap.benchmarks.parity import patient_sdk
from drake_leap.hardware import HardwareConfig
from drake_leap.pinch.estimate import NUMBERED
from drake_leap.scenario import Scenario
from drake_leap.systems.spring_object import OBJECTS

# The held-out grasps' ranges: soft to stiff fruit, a cherry tomato to an orange, slippery to grippy.
HELD_OUT = {"stiffness_n_per_mm": (0.02, 0.15), "diameter_mm": (30.0, 65.0), "friction_coefficient": (0.3, 1.1),
            "depth_mm": (3.0, 5.0)}
SLID_MM = 0.5  # Drake's contacts slid more than this after release: the object moved in the grasp (truth)
SLIPPERY = 0.1  # μ at which most of the Table I objects cannot be held


def held_out_grasp(seed):
    """One pinch drawn from ``seed``, uniformly in ``HELD_OUT``."""
    rng = np.random.default_rng(seed)
    return Scenario(grasp="pinch", object=None, **{key: float(rng.uniform(*span)) for key, span in HELD_OUT.items()})


def pinch_trials(seeds):
    """The Table I objects pinched as the command line does, the same at μ = ``SLIPPERY``, then one
    held-out grasp per seed."""
    return ([Scenario(grasp="pinch", object=name) for name in OBJECTS] +
            [Scenario(grasp="pinch", object=name, friction_coefficient=SLIPPERY) for name in OBJECTS] +
            [held_out_grasp(seed) for seed in seeds])


# The whole hand on the bus: the index's flexion pressing, every other motor held, the full LEAP hand's
# 550 mA caps (at the lite hand's 350 the index's PIP tops out in the grip: docs/hardware.md).
HAND16 = {"held_ids": [0, *range(4, 16)], "current_limit_ma": 550.0, "held_current_limit_ma": 550.0}


def emulated_pinch_trial(scenario, keep_log=False):
    """A sweep's trial (``run_sweep``'s ``trial_fn``): ``scenario``'s pinch through the real SDK on
    the lock-step emulated hand (all 16 motors, ``HAND16``); the client is told the object (for the
    error) but not its μ. The run's summary, Drake's truth of it beside (the emulator's)."""
    from drake_leap.emulator.hand import make_emulated_hand
    from drake_leap.pinch.on_hand import run_pinch_on_hand

    config = HardwareConfig(**HAND16)
    emulator, physics, _ = make_emulated_hand(scenario, config, lockstep=True)
    with emulator, patient_sdk():
        config.port = emulator.port_path
        summary = run_pinch_on_hand(scenario.with_changes(friction_coefficient=None), config, realtime=False)
    if physics.truth is None:
        raise RuntimeError("the emulated pinch ended before the placing hand let go: no truth to judge it by")
    return summary | physics.truth, None


def truth_of(row):
    """What happened, by Drake: ``fell``, ``slid`` (held, its contacts slid beyond ``SLID_MM``) or ``held``."""
    return "fell" if not row["truth_held"] else "slid" if row["truth_slid_mm"] > SLID_MM else "held"


def judged(rows):
    """The figures of a group of pinch results (``simulate_pinch``'s summaries)."""
    held = [r for r in rows if truth_of(r) == "held" and r["status"] in NUMBERED]
    errors = np.abs([r["error_percent"] for r in held])
    inside = [r["stiffness_interval_n_per_mm"][0] <= r["true_stiffness_n_per_mm"] <= r["stiffness_interval_n_per_mm"][1]
              for r in held]
    converged = [ok for r, ok in zip(held, inside) if r["status"] == "converged"]
    moved = [r for r in rows if truth_of(r) != "held"]
    told = sum(1 for r in moved if r["status"] in ("slipped", "stopped"))
    numbered_moving = sum(1 for r in moved if r["status"] in NUMBERED)
    false_alarms = sum(1 for r in rows if truth_of(r) == "held" and r["status"] in ("slipped", "stopped"))
    return {"trials": len(rows), "estimated": len(held),
            "worst_error_percent": float(errors.max()) if len(held) else None,
            "median_error_percent": float(np.median(errors)) if len(held) else None,
            "coverage": float(np.mean(inside)) if held else None, "coverage_wilson": wilson_interval(sum(inside), len(held)),
            "median_half_width_percent": float(np.median([r["half_width_percent"] for r in held])) if held else None,
            "converged": len(converged), "converged_truth_outside": converged.count(False),
            "moved_in_grasp": len(moved), "moved_told": told, "moved_given_an_estimate": numbered_moving,
            "held_but_said_moved": false_alarms,
            "truths": {t: sum(truth_of(r) == t for r in rows) for t in ("held", "slid", "fell")},
            "median_wall_time_s": float(np.median([r["wall_time_s"] for r in rows]))}


def swept(trials, client, progress, trial_fn=None):
    """The trials' summaries through the sweep engine (``client``'s cluster); a trial that failed is refused."""
    table = run_sweep(trials, client=client, progress=progress, **({} if trial_fn is None else {"trial_fn": trial_fn}))
    failed = table[table["error"].notna()]
    if len(failed):
        raise RuntimeError(f"{len(failed)} pinch trials failed, the first: {failed['error'].iloc[0]}")
    return [summary_view(row) for row in table.to_dict("records")]


def pinch_grid(seeds, progress=False, emulated=True):
    """``pinch_trials`` through the sweep engine, and (``emulated``) the same through the SDK on the
    emulated hand (``emulated_pinch_trial``); {"table_objects", "slippery", "held_out", "emulated",
    "emulated_slippery", "emulated_held_out": judged, "rows"}."""
    n = len(OBJECTS)
    with dask_client() as client:
        rows = swept(pinch_trials(seeds), client, progress)
        on_hand = swept(pinch_trials(seeds), client, progress, emulated_pinch_trial) if emulated else []
    return {"table_objects": judged(rows[:n]), "slippery": judged(rows[n:2 * n]), "held_out": judged(rows[2 * n:]),
            **({"emulated": judged(on_hand[:n]), "emulated_slippery": judged(on_hand[n:2 * n]),
                "emulated_held_out": judged(on_hand[2 * n:])} if emulated else {}),
            "seeds": len(seeds),
            "rows": [{k: r[k] for k in ("object", "true_stiffness_n_per_mm", "diameter_mm", "friction_coefficient", "depth_mm",
                                         "status", "error_percent", "half_width_percent", "truth_held", "truth_slid_mm")}
                     for r in rows]}


def pinch_text(result):
    """``pinch_grid``'s figures, a few lines."""
    def lines(name, g):
        low, high = g["coverage_wilson"]
        out = [f"{name}: {g['trials']} grasps; Drake's truth {g['truths']['held']} held, {g['truths']['slid']} slid in the grasp, "
               f"{g['truths']['fell']} fell; {g['median_wall_time_s']:.2f} s wall each (median)"]
        if g["estimated"]:
            out.append(f"  held, estimated: {g['estimated']}; worst / median |error| {g['worst_error_percent']:.2f} / "
                       f"{g['median_error_percent']:.2f} %; truth inside the 95 % interval {100 * g['coverage']:.1f} % "
                       f"(Wilson {100 * low:.1f}-{100 * high:.1f} %); median half-width {g['median_half_width_percent']:.2f} %; "
                       f"converged {g['converged']}, of which the truth outside {g['converged_truth_outside']}")
        out.append(f"  moved in the grasp (slid or fell): {g['moved_in_grasp']}, told slipped or stopped {g['moved_told']}, "
                   f"given an estimate {g['moved_given_an_estimate']}; held but said to have moved {g['held_but_said_moved']}")
        return out

    emulated = (lines("through the SDK on the emulated hand (16 motors, 100 Hz): Table I objects", result["emulated"]) +
                lines(f"  the same at μ {SLIPPERY:g}", result["emulated_slippery"]) +
                lines(f"  held-out grasps (seeds 1-{result['seeds']})", result["emulated_held_out"])) if "emulated" in result else []
    return "\n".join(lines("Table I objects", result["table_objects"]) +
                     lines(f"Table I objects at μ {SLIPPERY:g}", result["slippery"]) +
                     lines(f"held-out grasps (seeds 1-{result['seeds']})", result["held_out"]) + emulated)
