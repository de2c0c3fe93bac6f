"""Batches of simulated trials: the paper's Table II and one-setting-at-a-time parameter studies.

Every one runs through the sweep engine (``analysis.sweep``): a list of Scenarios, one results row
each. Table II's six trials run in this process (a local cluster's start-up would cost more than it
saves); the studies use a local Dask cluster once they have enough trials (``sweep.IN_PROCESS_BELOW``).
"""

from dataclasses import replace

from drake_leap.analysis.results import records
from drake_leap.analysis.sweep import expand, run_sweep, summary_view
from drake_leap.scenario import Scenario
from drake_leap.systems.spring_object import OBJECTS
from drake_leap.trials import simulate

BOOKKEEPING = ("trial", "key", "error", "worker", "scenario")


def _rows(table):
    """The table's rows as dicts of the scenario's fields and the summary's keys (as ``simulate`` gives
    them); a failed trial raises its error (these tables need every trial)."""
    rows = records(table)
    for row in rows:
        if row["error"] is not None:
            raise ValueError(f"{row['object']}: {row['error']}")
    return [{k: v for k, v in summary_view(row).items() if k not in BOOKKEEPING} for row in rows]


def _named_objects(base: Scenario):
    return replace(base or Scenario(), stiffness_n_per_mm=None, diameter_mm=None)


def run_table(base: Scenario = None, with_logs=False, workers=0):
    """All six Table I objects with ``base``'s settings: a list of summaries (the scenario's fields and
    ``simulate``'s keys), each with ``paper_estimate_n_per_mm`` (Table II, simulation column); with
    ``with_logs`` also {name: RunLog}. ``workers`` as in ``sweep.run_sweep`` (default in this process)."""
    trials = expand({"grid": {"object": list(OBJECTS)}}, _named_objects(base))
    table, logs = run_sweep(trials, workers=workers, keep_logs=True)
    rows = _rows(table)
    for row in rows:
        row["paper_estimate_n_per_mm"] = OBJECTS[row["object"]].paper_estimate_n_per_mm
    if not with_logs:
        return rows
    return rows, {row["object"]: logs[trial] for trial, row in zip(table["trial"], rows)}


def studies(values, objects=("mango", "potato"), base: Scenario = None, workers=None, client=None):
    """One-setting-at-a-time studies, all in one sweep: for each {Scenario field: values}, one summary
    per (object, value) with the other settings ``base``'s.

    Returns:
        {field: list of summaries}, in the order given.
    """
    grids = [{"object": list(objects), name: list(vs)} for name, vs in values.items()]
    trials = expand({"grid": grids}, _named_objects(base))
    rows = _rows(run_sweep(trials, workers=workers, client=client))
    out, start = {}, 0
    for name, vs in values.items():
        out[name], start = rows[start:start + len(objects) * len(vs)], start + len(objects) * len(vs)
    return out


def sweep(parameter, values, objects=("mango", "potato"), base: Scenario = None, workers=None):
    """One summary per (object, value) with ``parameter`` (a Scenario field) set to each value."""
    return studies({parameter: values}, objects, base, workers)[parameter]


def record_log(scenario: Scenario, path):
    """Simulates ``scenario`` writing its run log to ``path``; returns the path."""
    simulate(scenario, log_path=path)
    return path


def fmt(value, spec):
    """``format(value, spec)``, or a dash for None (a value not measured)."""
    return "—" if value is None else format(value, spec)


def table_text(rows):
    """Table II's simulation column beside ours, as text (rows from ``run_table``)."""
    lines = [
        "Table II, simulation column: the paper's MATLAB simulation and this one",
        f"{'object':<12} {'true K':>8} {'paper K':>8} {'paper err':>9} {'our K':>9} {'our err':>9} {'settle':>8} {'settle':>7}",
        f"{'':<12} {'N/mm':>8} {'N/mm':>8} {'%':>9} {'N/mm':>9} {'%':>9} {'mm':>8} {'s':>7}",
    ]
    for r in rows:
        k, paper = r["true_stiffness_n_per_mm"], r["paper_estimate_n_per_mm"]
        lines.append(
            f"{r['object']:<12} {k:>8.3f} {paper:>8.3f} {100 * (paper - k) / k:>+9.2f} "
            f"{r['estimated_stiffness_n_per_mm']:>9.5f} {r['error_percent']:>+9.4f} "
            f"{fmt(r['settle_deformation_mm'], '>8.3f')} {fmt(r['settle_time_s'], '>7.2f')}")
    return "\n".join(lines)


STIFFNESS_RANGE_N_PER_MM = (0.002, 0.005, 0.023, 0.119, 0.3, 0.5, 1.0, 2.0, 5.0)


def range_scenarios(base: Scenario = None, stiffnesses=STIFFNESS_RANGE_N_PER_MM, rigid=True):
    """The soft-to-rigid study as data: one scenario per stiffness (N/mm), then the rigid object."""
    base = base or Scenario()
    scenarios = [replace(base, object=None, stiffness_n_per_mm=k) for k in stiffnesses]
    return scenarios + ([replace(base, object="rigid", stiffness_n_per_mm=None)] if rigid else [])


def honesty(rows):
    """Counts of a study's summaries against their truths: the truth inside the 95 % interval; the
    converged ones more than 3 half-widths off; the stiffer-than-measurable ones whose bound is false;
    the peak true force over the limit."""
    inside = off = false_bound = over = 0
    for r in rows:
        k, (low, high) = r["true_stiffness_n_per_mm"], r["stiffness_interval_n_per_mm"]
        inside += low <= k <= high
        half = 0.5 * (high - low)
        off += r["status"] == "converged" and abs(r["estimated_stiffness_n_per_mm"] - k) > 3 * half
        false_bound += r["status"] == "stiffer_than_measurable" and r["stiffness_lower_bound_n_per_mm"] > k
        over += r["peak_true_force_n"] is not None and r["peak_true_force_n"] > r["max_force_n"]
    return {"trials": len(rows), "inside_interval": inside, "converged_beyond_3_half_widths": off,
            "false_lower_bounds": false_bound, "over_force_limit": over}


def run_study(scenarios):
    """``simulate`` summaries of a list of scenarios (serially; a sweep runner can take the same list)."""
    return [simulate(s)[0] for s in scenarios]
