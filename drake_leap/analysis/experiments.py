"""Batches of simulated trials: the paper's Table II, and sweeps of one scenario parameter."""

from dataclasses import asdict, replace

from drake_leap.runlog import as_run_log
from drake_leap.scenario import Scenario
from drake_leap.trials import simulate
from drake_leap.systems.spring_object import OBJECTS


def run_table(base: Scenario = None, with_logs=False):
    """All six Table I objects with ``base``'s settings: a list of ``simulate`` summaries, each with
    ``paper_estimate_n_per_mm`` (Table II, simulation column); with ``with_logs`` also {name: RunLog}."""
    base = base or Scenario()
    rows, logs = [], {}
    for name, obj in OBJECTS.items():
        scenario = replace(base, object=name, stiffness_n_per_mm=None, diameter_mm=None)
        result, raw, station = simulate(scenario)
        result["paper_estimate_n_per_mm"] = obj.paper_estimate_n_per_mm
        rows.append(result)
        logs[name] = as_run_log(raw, station.squeeze_axis, asdict(scenario))
    return (rows, logs) if with_logs else rows


def sweep(parameter, values, objects=("mango", "potato"), base: Scenario = None, with_logs=False):
    """One summary per (object, value) with ``parameter`` (a Scenario field) set to each value; with
    ``with_logs`` also {object: {value: RunLog}}."""
    base = base or Scenario()
    rows, logs = [], {}
    for name in objects:
        for value in values:
            scenario = replace(base, object=name, stiffness_n_per_mm=None, **{parameter: value})
            result, raw, station = simulate(scenario)
            result[parameter] = value
            rows.append(result)
            logs.setdefault(name, {})[value] = as_run_log(raw, station.squeeze_axis, asdict(scenario))
    return (rows, logs) if with_logs else rows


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


def summary_line(r, wall=True):
    """A trial's result (``simulate``, ``run_on_hand`` or ``offline.estimate``) in one line: the
    estimate, against the truth where it is known."""
    if r["estimated_stiffness_n_per_mm"] is None:
        parts = ["no estimate (the deformation never reached the estimator's 0.05 mm)"]
    else:
        parts = [f"K = {r['estimated_stiffness_n_per_mm']:.5f} N/mm"]
        if r["true_stiffness_n_per_mm"] is not None:
            parts[0] += f" (true {r['true_stiffness_n_per_mm']:g}, error {r['error_percent']:+.3f} %)"
            parts.append(f"settled within 2 % {fmt(r['settle_time_s'], '.2f')} s after contact, at "
                         f"{fmt(r['settle_deformation_mm'], '.2f')} mm" if r["settle_time_s"] is not None
                         else "never settled within 2 %")
    parts.append(f"max deformation {r['max_deformation_mm']:.2f} mm")
    if wall:
        parts.append(f"{r['wall_time_s']:.2f} s wall")
    return f"{r['object'] or 'unknown object'}: " + "; ".join(parts)


def estimate_text(result):
    """``offline.estimate``'s result as three lines: the summary, the offline fits, the online estimate."""
    fit, true_fit = result["offline_fit_n_per_mm"], result["true_force_fit_n_per_mm"]
    return "\n".join([
        summary_line(result, wall=False),
        f"offline linear fit of observed force on deformation: {fmt(fit, '.5f')} N/mm "
        f"(intercept {fmt(result['offline_fit_intercept_n'], '+.4f')} N)"
        + ("" if true_fit is None else f"; of the true force: {true_fit:.5f} N/mm"),
        f"online estimate in the log: {result['logged_estimate_n_per_mm']:.5f} N/mm "
        f"(largest relative difference from this replay {result['max_relative_difference_from_logged']:.1e})",
    ])
