"""Batches of simulated trials: the paper's Table II, and sweeps of one scenario parameter."""

from dataclasses import asdict, replace

from drake_leap.runlog import as_run_log
from drake_leap.scenario import Scenario, simulate
from drake_leap.spring_object import OBJECTS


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


def sweep(parameter, values, objects=("mango", "potato"), base: Scenario = None):
    """One summary per (object, value) with ``parameter`` (a Scenario field) set to each value."""
    base = base or Scenario()
    rows = []
    for name in objects:
        for value in values:
            result, _, _ = simulate(replace(base, object=name, stiffness_n_per_mm=None, **{parameter: value}))
            result[parameter] = value
            rows.append(result)
    return rows
