"""Batches of simulated trials: the paper's Table II and one-setting-at-a-time parameter studies.

Every one runs through the sweep engine (``analysis.sweep``): a list of Scenarios, one results row
each. Table II's six trials run in this process (a local cluster's start-up would cost more than it
saves); the studies use a local Dask cluster once they have enough trials (``sweep.IN_PROCESS_BELOW``).
"""

from dataclasses import replace

from drake_leap.analysis.results import records
from drake_leap.analysis.report import fmt
from drake_leap.analysis.spec import expand
from drake_leap.analysis.sweep import run_sweep, summary_view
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
            raise ValueError(f"trial {row['trial']} ({row['object'] or 'custom'}): {row['error']}")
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


def studies(values, objects=("mango", "potato"), base: Scenario = None, with_logs=False, workers=None, client=None):
    """One-setting-at-a-time studies, all in one sweep: for each {Scenario field: values}, one summary
    per (object, value) with the other settings ``base``'s.

    Returns:
        {field: list of summaries}, in the order given; with ``with_logs`` also
        {field: {object: {value: RunLog}}}.
    """
    grids = [{"object": list(objects), name: list(vs)} for name, vs in values.items()]
    trials = expand({"grid": grids}, _named_objects(base))
    if with_logs:
        table, logs = run_sweep(trials, workers=workers, client=client, keep_logs=True)
    else:
        table, logs = run_sweep(trials, workers=workers, client=client), {}
    rows, out, runs, start = _rows(table), {}, {}, 0
    for name, vs in values.items():
        n = len(objects) * len(vs)
        out[name] = rows[start:start + n]
        for trial in range(start, start + n):
            runs.setdefault(name, {}).setdefault(rows[trial]["object"], {})[rows[trial][name]] = logs.get(trial)
        start += n
    return (out, runs) if with_logs else out


def sweep(parameter, values, objects=("mango", "potato"), base: Scenario = None, with_logs=False, workers=None):
    """One summary per (object, value) with ``parameter`` (a Scenario field) set to each value; with
    ``with_logs`` also {object: {value: RunLog}}."""
    result = studies({parameter: values}, objects, base, with_logs, workers)
    return (result[0][parameter], result[1][parameter]) if with_logs else result[parameter]


def record_log(scenario: Scenario, path):
    """Simulates ``scenario`` writing its run log to ``path``; returns the path."""
    simulate(scenario, log_path=path)
    return path


def table_text(rows):
    """Table II's simulation column beside ours, as text (rows from ``run_table``)."""
    lines = [
        "Table II, simulation column: the paper's MATLAB simulation and this one",
        f"{'object':<12} {'true K':>8} {'paper K':>8} {'paper err':>9} {'our K':>9} {'our err':>9} {'settle':>8} {'settle':>7}"
        "  status",
        f"{'':<12} {'N/mm':>8} {'N/mm':>8} {'%':>9} {'N/mm':>9} {'%':>9} {'mm':>8} {'s':>7}",
    ]
    for r in rows:
        k, paper = r["true_stiffness_n_per_mm"], r["paper_estimate_n_per_mm"]
        lines.append(
            f"{r['object']:<12} {k:>8.3f} {paper:>8.3f} {100 * (paper - k) / k:>+9.2f} "
            f"{fmt(r['estimated_stiffness_n_per_mm'], '>9.5f')} {fmt(r['error_percent'], '>+9.4f')} "
            f"{fmt(r['settle_deformation_mm'], '>8.3f')} {fmt(r['settle_time_s'], '>7.2f')}  {status_words(r)}")
    return "\n".join(lines)


def status_words(r):
    """The status of a row's estimate, with its 95 % interval unless it converged: a number in a table
    is never shown as sure when it is not."""
    if r["status"] == "converged":
        return "converged"
    return f"{r['status'].replace('_', ' ')}, {interval_words(*r['stiffness_interval_n_per_mm'], digits=4, label='95 %')}"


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


def run_study(scenarios, workers=None):
    """The summaries of a list of scenarios, through the sweep engine (``workers`` as ``sweep.run_sweep``'s)."""
    return _rows(run_sweep(list(scenarios), workers=workers))


def interval_words(low, high, digits=5, label="95 % interval"):
    """A 95 % interval as text, an open bound as ∞ (None in a summary)."""
    def bound(b, open_as):
        return open_as if b is None else f"{b:.{digits}f}"

    return f"{label} [{bound(low, '0')}, {bound(high, '∞')}]"


def _estimate_words(r):
    """The estimate as its status allows: a number with its interval only when converged."""
    k, interval = r["estimated_stiffness_n_per_mm"], interval_words(*r["stiffness_interval_n_per_mm"])
    status = r["status"]
    if status in ("no_contact", "does_not_fit"):
        return f"no estimate ({status.replace('_', ' ')})"
    if status == "converged":
        return f"K = {k:.5f} N/mm ({interval}, converged within {r['precision_percent']:g} %)"
    if status == "stiffer_than_measurable":
        return (f"stiffer than measurable: K ≥ {r['stiffness_lower_bound_n_per_mm']:.5f} N/mm "
                f"(the press force came first, at {r['known_at_deformation_mm']:.3f} mm)")
    if status == "check_calibration":
        return f"check calibration: K ≈ {k:.5f} N/mm, {interval}, which assumes the hand the calibration saw"
    if status == "stopped":
        last = "no estimate yet" if k is None else f"last estimate {k:.5f} N/mm, not converged"
        return f"STOPPED ({r['stop_reason']}); {last}"
    return f"not converged: K ≈ {k:.5f} N/mm, {interval}, wider than {r['precision_percent']:g} %"


def summary_line(r, wall=True):
    """A trial's result (``simulate``, ``run_on_hand`` or ``offline.estimate``) in one line: the
    estimate in the words of its status, against the truth where it is known."""
    from drake_leap.analysis.model_study import model_words

    parts = [_estimate_words(r)]
    model = model_words(r)
    if model is not None:
        parts.append(model)
    if r["press_end"] == "precision":
        parts.append(f"press ended at the precision, {r['deepest_deformation_mm']:.2f} mm deep at most")
    elif r["press_end"] != "depth":
        parts.append(f"press ended at the {r['press_end'].replace('_', ' ')}: {r['known_at_deformation_mm']:.2f} mm, "
                     f"{r['known_at_force_n']:.3f} N")
    if r["true_stiffness_n_per_mm"] is not None:
        numbered = r["status"] in ("converged", "not_converged") and r["error_percent"] is not None
        model = r.get("object_model")
        why = "" if model in (None, "spring") else f" (the {model.replace('_', ' ')} object's quasi-static stiffness at the depth reached)"
        parts.append(f"true {r['true_stiffness_n_per_mm']:g}{why}" + (f", error {r['error_percent']:+.3f} %" if numbered else ""))
        if numbered:  # settling means something only of an estimate given as a number
            parts.append(f"settled within 2 % {fmt(r['settle_time_s'], '.2f')} s after contact, at "
                         f"{fmt(r['settle_deformation_mm'], '.2f')} mm" if r["settle_time_s"] is not None
                         else "never settled within 2 %")
    parts.append(f"max deformation {r['deepest_deformation_mm']:.2f} mm")
    if r.get("free_space_subtracted") is False:
        parts.append("the calibration's press of nothing was another press: its stiffness not subtracted, its size in the interval")
    if r.get("note"):
        parts.append(r["note"])
    if wall:
        parts.append(f"{r['wall_time_s']:.2f} s wall")
    return f"{r['object'] or 'unknown object'}: " + "; ".join(parts)


def estimate_text(result):
    """``offline.estimate``'s result as three lines: the estimate (the summary's), then two diagnostics
    that are not the estimate: the offline fits and the online value the log recorded."""
    fit, true_fit = result["offline_fit_n_per_mm"], result["true_force_fit_n_per_mm"]
    # The log's stiffness column is the RLS's; on press and release the estimate above is the cycle's.
    logged = "the RLS's online estimate in the log" if result.get("estimator") == "cycle" else "online estimate in the log"
    return "\n".join([
        "the estimate: " + summary_line(result, wall=False),
        f"diagnostic, not the estimate: offline linear fit of observed force on deformation: {fmt(fit, '.5f')} N/mm "
        f"(intercept {fmt(result['offline_fit_intercept_n'], '+.4f')} N)"
        + ("" if true_fit is None else f"; of the true force: {true_fit:.5f} N/mm"),
        f"diagnostic, not the estimate: {logged}: {fmt(result['logged_estimate_n_per_mm'], '.5f')} N/mm "
        f"(largest relative difference from this replay {result['max_relative_difference_from_logged']:.1e}, "
        f"of its interval {result['max_interval_difference_from_logged']:.1e})",
    ])
