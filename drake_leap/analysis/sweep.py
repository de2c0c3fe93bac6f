"""Sweeps: many trials from one spec, run in parallel on Dask, one results row per trial.

A spec (YAML, or the same as a dict) names a base scenario and what varies; every trial is a
``Scenario`` (data: Drake diagrams do not pickle), built and simulated in a worker::

    base: {depth_mm: 5.0, hold_s: 1.0}                        # any Scenario fields
    grid: {object: [lemon, mango], forgetting: [0.5, 0.95]}   # Cartesian product (or a list of grids)
    sample: {trials: 100, seed: 1, uniform: {stiffness_n_per_mm: [0.01, 0.2]}}

Grid values are a list, or ``{linspace: [a, b, n]}``, ``{logspace: [a, b, n]}`` (a to b, geometric),
``{range: [a, b]}`` (integers a to b - 1). Sample distributions: ``uniform`` and ``log_uniform``
``[low, high]``, ``integers`` ``[low, high)``, ``choice`` ``[values]``; every grid point gets the same
``trials`` draws (seeded by ``seed``), so grid points are compared on the same samples. The fields are
``Scenario``'s, whatever they are: a field added to it can be swept with no change here.

Expansion is pure (``expand``, ``load_spec``); ``run_sweep`` runs the trials on a Dask ``LocalCluster``
of processes, on a running Dask scheduler (``scheduler="tcp://host:port"``), or in this process.
"""

import contextlib
import hashlib
import importlib
import logging
import os
import signal
import socket
import sys
import threading
from dataclasses import asdict

from pydrake.common.yaml import yaml_dump

from drake_leap.analysis.results import Results
from drake_leap.analysis.spec import field_names
from drake_leap.runlog import as_run_log
from drake_leap.scenario import Scenario
from drake_leap.trials import simulate

# Below this many trials, run in this process: a local cluster's start-up (~0.6 s, and ~1 s for each
# worker to import pydrake) costs more than it saves.
IN_PROCESS_BELOW = 12
RESULT_PREFIX = "result_"  # a summary key that is also a scenario field


def scenario_yaml(scenario: Scenario):
    """The trial's scenario as YAML, every field (None too): ``drake-leap simulate --scenario`` reads it."""
    return yaml_dump(asdict(scenario))


def scenario_key(scenario: Scenario):
    """A short hash of the scenario: a results file's rows are checked against their spec with it."""
    return _hash(scenario_yaml(scenario))


def _hash(text):
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def simulate_trial(scenario: Scenario, keep_log=False):
    """The worker's trial: ``trials.simulate`` (a pinch: ``pinch.grasp.simulate_pinch``, which keeps no
    log); returns (summary, RunLog or None)."""
    if scenario.grasp == "pinch":
        from drake_leap.pinch.grasp import simulate_pinch

        return simulate_pinch(scenario), None
    summary, logs, station = simulate(scenario)
    return summary, (as_run_log(logs, station.squeeze_axis, asdict(scenario)) if keep_log else None)


def one_line(error: Exception):
    """An exception as one line: its type and the first line of its message."""
    lines = str(error).strip().splitlines()
    return f"{type(error).__name__}: {lines[0]}" if lines else type(error).__name__


def execute(trial_fn, scenario, keep_log=False):
    """Runs one trial where it is called (a worker): (summary, log, error line or None, worker name).
    A trial that raises is an outcome, recorded with its one-line error."""
    worker = f"{socket.gethostname()}:{os.getpid()}"
    try:
        summary, log = trial_fn(scenario, keep_log)
        return summary, log, None, worker
    except Exception as e:
        return {}, None, one_line(e), worker


def result_row(trial, scenario, outcome, text=None):
    """One row: trial number and key, the scenario's fields, the summary's keys (a key that is also a
    field, as ``object``, gets the prefix ``result_``), the error,
    the worker and the scenario's YAML (``text``, if already made)."""
    summary, _, error, worker = outcome
    names, text = set(field_names()), text or scenario_yaml(scenario)
    measured = {(f"{RESULT_PREFIX}{k}" if k in names else k): v for k, v in summary.items()}
    given = asdict(scenario)
    if scenario.stiffness_n_per_mm is not None:  # a custom object: the stiffness overrides the object named
        given["object"] = None
    return {"trial": trial, "key": _hash(text), **given, **measured, "error": error,
            "worker": worker, "scenario": text}


def summary_view(row):
    """A row with the summary's keys unprefixed (over the fields they shadow), as ``simulate`` gives them."""
    names, out = set(field_names()), {}
    for key, value in row.items():  # the fields come first in a row, so the summary's values win
        bare = key[len(RESULT_PREFIX):]
        out[bare if key.startswith(RESULT_PREFIX) and bare in names else key] = value
    return out


@contextlib.contextmanager
def dask_client(workers=None, scheduler=None):
    """A Dask client: of a running scheduler (``tcp://host:port``), or of a ``LocalCluster`` of
    ``workers`` single-threaded processes on loopback (default one per core). Closed on exit."""
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=10)
        except (OSError, TimeoutError) as e:
            raise ValueError(f"no Dask scheduler at {scheduler} ({str(e).splitlines()[0]})") from None
        with client:
            yield client
        return
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    # One thread per process: a trial holds the GIL. The workers start with Ctrl-C ignored (inherited):
    # it is the client's to handle, by keeping what finished and closing the cluster.
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        cluster = LocalCluster(n_workers=workers or os.cpu_count(), threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    with cluster, Client(cluster) as client:
        yield client


def _in_process(todo, trial_fn, keep_log):
    for trial, scenario, _ in todo:
        yield trial, execute(trial_fn, scenario, keep_log)


def _import(module):
    importlib.import_module(module)


def _on_dask(client, todo, trial_fn, keep_log):
    """Yields each trial's outcome as it ends (a worker lost mid-trial: Dask runs it again elsewhere)."""
    from dask.distributed import as_completed

    # Each worker imports the trial's module (pydrake with it) before the clock starts; a partial's is its function's.
    client.run(_import, getattr(trial_fn, "func", trial_fn).__module__)
    futures = {client.submit(execute, trial_fn, scenario, keep_log, pure=False): trial for trial, scenario, _ in todo}
    try:
        for future in as_completed(futures):
            try:
                outcome = future.result()
            except Exception as e:  # KilledWorker: the trial took down every worker it was tried on
                outcome = ({}, None, one_line(e), None)
            future.release()
            yield futures[future], outcome
    finally:
        client.cancel(list(futures))


def _todo(trials, results):
    """The (trial number, scenario, its YAML) not yet in ``results``; a kept row of another spec is refused."""
    texts, done = [scenario_yaml(s) for s in trials], results.done()
    for trial, key in done.items():
        if trial >= len(trials) or _hash(texts[trial]) != key:
            raise ValueError(f"{results.path} holds trial {trial} of another sweep (its scenario differs from "
                             "this spec's): give another file")
    return [(i, s, text) for i, (s, text) in enumerate(zip(trials, texts)) if i not in done]


def _engine(todo, workers, scheduler, client):
    """Where to run: a context giving a Dask client, or None for this process."""
    if client is not None:
        return contextlib.nullcontext(client)
    small = workers == 0 or (workers is None and scheduler is None and len(todo) < IN_PROCESS_BELOW)
    return contextlib.nullcontext(None) if not todo or small else dask_client(workers, scheduler)


def run_sweep(trials, output=None, *, workers=None, scheduler=None, client=None, resume=False, overwrite=False,
              progress=False, trial_fn=simulate_trial, keep_logs=False):
    """Runs trials (Scenarios, e.g. from ``expand``), one results row each.

    Args:
        trials: list of Scenario; the trial number of each is its position.
        output: results file (``.parquet`` or ``.csv``), written as rows arrive; None: in memory only.
        workers: Dask ``LocalCluster`` worker processes (default one per core); 0 runs in this process.
            With neither ``workers`` nor ``scheduler`` nor ``client``, fewer than ``IN_PROCESS_BELOW``
            trials run in this process.
        scheduler: address of a running Dask scheduler (``tcp://host:port``) to run on instead.
        client: a Dask client to run on (kept open: several sweeps can share one cluster).
        resume: keep the rows already in ``output``; run only the trials missing from it.
        overwrite: replace ``output`` (and its journal) if they exist; without it or ``resume`` they are refused.
        progress: show a progress bar on stderr if it is a terminal (trials done, failed, rate, ETA).
        trial_fn: the trial run in the worker, ``fn(scenario, keep_log) -> (summary, log)``; importable (a
            partial of such a function too). Only the scenarios identify a results file's rows: resume
            with the same function and arguments.
        keep_logs: also return each trial's RunLog.

    Returns:
        the results table (pandas DataFrame, one row per trial, by trial number); with ``keep_logs``,
        (table, {trial number: RunLog}). Interrupted (Ctrl-C), the rows finished are written first.
    """
    results = Results(output, resume, overwrite)
    try:
        todo = _todo(trials, results)
    except ValueError:
        results.close()
        raise
    todo_text = {trial: text for trial, _, text in todo}
    logs, failed, bar = {}, sum(row.get("error") is not None for row in results.rows), None
    try:
        with _engine(todo, workers, scheduler, client) as dask:
            bar = _progress_bar(len(trials), len(trials) - len(todo), failed, progress)
            outcomes = _in_process(todo, trial_fn, keep_logs) if dask is None else _on_dask(dask, todo, trial_fn, keep_logs)
            for trial, outcome in outcomes:
                results.add(result_row(trial, trials[trial], outcome, todo_text[trial]))
                logs[trial] = outcome[1]
                failed += outcome[2] is not None
                bar.set_postfix_str(f"{failed} failed", refresh=False)
                bar.update()
    finally:
        if bar is not None:
            bar.close()
        table = results.close()
    return (table, logs) if keep_logs else table


def _progress_bar(total, done, failed, enabled):
    from tqdm import tqdm

    bar = tqdm(total=total, initial=done, unit="trial", file=sys.stderr, disable=None if enabled else True,
               dynamic_ncols=True, smoothing=0.1)  # disable=None: shown on a terminal only
    bar.set_postfix_str(f"{failed} failed", refresh=False)
    return bar
