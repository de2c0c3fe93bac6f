"""Sweeps: spec expansion and bad specs, runs on a local cluster and in process, failures recorded,
the results file kept through Ctrl-C and resumed, and an external Dask scheduler with two workers
(one killed mid-sweep)."""

import json
import os
import signal
import socket
import subprocess
import sys
import time

import pandas as pd
import pytest
from conftest import CLI

from drake_leap.analysis.results import Results, journal_path, read_results
from drake_leap.analysis.spec import expand, load_spec
from drake_leap.analysis.sweep import run_sweep, scenario_key
from drake_leap.scenario import Scenario, load_scenario

SHORT = {"duration_s": 0.5, "hold_s": 0.1}
VARYING = ("wall_time_s", "worker")  # what differs between two runs of the same trials


def cli(*args, cwd, **kwargs):
    return subprocess.run([*CLI, *args], cwd=cwd, capture_output=True, text=True, timeout=300, **kwargs)


def test_expand_grid_then_sample_draws():
    spec = {"base": {"depth_mm": 4}, "grid": {"object": ["lemon", "mango"], "forgetting": [0.5, 1]},
            "sample": {"trials": 3, "seed": 7, "uniform": {"kp": [400, 900]}, "choice": {"compensation": [True, False]}}}
    trials = expand(spec)
    assert len(trials) == 2 * 2 * 3
    assert all(t.depth_mm == 4.0 and isinstance(t.depth_mm, float) for t in trials)
    assert [t.object for t in trials[::3]] == ["lemon", "lemon", "mango", "mango"]
    assert [t.forgetting for t in trials[:6:3]] == [0.5, 1.0]
    draws = [(t.kp, t.compensation) for t in trials[:3]]
    assert all([(t.kp, t.compensation) for t in trials[i:i + 3]] == draws for i in range(0, 12, 3))  # same draws per point
    assert all(400 <= kp < 900 for kp, _ in draws) and len({kp for kp, _ in draws}) == 3
    assert expand(spec) == trials  # seeded: the same trials again
    assert [t.kp for t in expand({**spec, "sample": {**spec["sample"], "seed": 8}})[:3]] != [kp for kp, _ in draws]


def test_expand_value_forms_and_grid_lists():
    trials = expand({"grid": {"rate_hz": {"linspace": [50, 100, 3]}, "kd": {"logspace": [10, 1000, 3]}}})
    assert [t.rate_hz for t in trials[::3]] == [50.0, 75.0, 100.0]
    assert [t.kd for t in trials[:3]] == pytest.approx([10.0, 100.0, 1000.0])
    trials = expand({"grid": [{"object": ["lemon"], "forgetting": [0.5, 0.9]}, {"object": ["mango"], "kp": [400]}]})
    assert [(t.object, t.forgetting, t.kp) for t in trials] == [("lemon", 0.5, 900.0), ("lemon", 0.9, 900.0), ("mango", 0.5, 400.0)]
    assert expand({}) == [Scenario()]
    assert len({scenario_key(t) for t in expand({"grid": {"depth_mm": {"range": [1, 5]}}})}) == 4


@pytest.mark.parametrize("spec, message", [
    ({"grid": {"objekt": ["lemon"]}}, "grid.objekt: unknown scenario field 'objekt'"),
    ({"base": {"speed": 1}}, "base.speed: unknown scenario field 'speed'"),
    ({"grid": {"object": []}}, "grid.object: no values"),
    ({"grid": {}}, "grid: is empty"),
    ({"grid": []}, "grid: is empty"),
    ({"grid": {"depth_mm": ["deep"]}}, "grid.depth_mm[0]: could not convert string to float: 'deep'"),
    ({"grid": {"compensation": [1]}}, "grid.compensation[0]: Expected a <class 'bool'> value"),
    ({"grid": {"object": "lemon"}}, "grid.object: expected a list of values"),
    ({"gird": {"object": ["lemon"]}}, "gird: unknown key (expected base, grid, sample)"),
    ({"sample": {"trials": 5}}, "sample: no distribution"),
    ({"sample": {"trials": -1, "uniform": {"kp": [1, 2]}}}, "sample.trials: expected a positive integer"),
    ({"sample": {"trials": 2, "uniform": {"kp": [2, 1]}}}, "sample.uniform.kp: expected [low, high] with low < high"),
    ({"sample": {"trials": 2, "normal": {"kp": [2, 1]}}}, "sample: unknown key 'normal'"),
    ({"grid": {"kp": [1]}, "sample": {"trials": 2, "uniform": {"kp": [1, 2]}}}, "sample: 'kp' is also in the grid"),
])
def test_bad_spec_is_one_line(spec, message):
    with pytest.raises(ValueError) as e:
        expand(spec)
    assert str(e.value).startswith(f"sweep spec: {message}") and "\n" not in str(e.value)


def test_bad_spec_from_the_command_line_before_any_trial(tmp_path):
    (tmp_path / "spec.yaml").write_text("grid: {object: [lemon, mango], forgetting: [0.5, high]}\n")
    out = cli("sweep", "spec.yaml", "-o", "r.parquet", cwd=tmp_path)
    assert out.returncode == 1 and out.stdout == ""
    assert out.stderr == "drake-leap: error: sweep spec: grid.forgetting[1]: could not convert string to float: 'high'\n"
    assert list(tmp_path.iterdir()) == [tmp_path / "spec.yaml"]


def test_local_cluster_sweep_records_a_failing_trial_and_matches_in_process(tmp_path):
    trials = expand({"base": SHORT, "grid": {"object": ["lemon", "potato"], "forgetting": [0.9, 1.5]}})
    table = run_sweep(trials, tmp_path / "r.parquet", workers=2)
    assert list(table["trial"]) == [0, 1, 2, 3] and not journal_path(tmp_path / "r.parquet").exists()
    assert table.equals(read_results(tmp_path / "r.parquet"))
    failed = table[table["error"].notna()]
    assert list(failed["trial"]) == [1, 3]
    assert set(failed["error"]) == {"ValueError: forgetting factor must be in (0, 1], got 1.5"}
    good = table[table["error"].isna()]
    # A 0.5 s press: the trial ran and estimated (the accuracy figures are the table's, not this sanity bound).
    assert (good["estimated_stiffness_n_per_mm"] > 0).all() and good["error_percent"].abs().max() < 5.0
    assert good["status"].notna().all() and failed["status"].isna().all()  # the summary's keys, as they come
    assert list(good["result_object"]) == ["lemon", "potato"] and list(good["forgetting"]) == [0.9, 0.9]
    assert len(set(table["worker"])) == 2  # two processes, not this one
    here = run_sweep(trials, workers=0)
    assert set(here["worker"]) == {f"{socket.gethostname()}:{os.getpid()}"}
    pd.testing.assert_frame_equal(here.drop(columns=list(VARYING)), table.drop(columns=list(VARYING)))

    # A row's scenario, given to simulate, is the same trial (same estimate, to the bit).
    (tmp_path / "trial2.yaml").write_text(table.loc[2, "scenario"])
    assert load_scenario(tmp_path / "trial2.yaml") == trials[2]
    out = cli("simulate", "--scenario", "trial2.yaml", "--json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["estimated_stiffness_n_per_mm"] == table.loc[2, "estimated_stiffness_n_per_mm"]


def test_results_journal_survives_a_crash_and_resume_refuses_another_spec(tmp_path):
    path = tmp_path / "r.csv"
    trials = expand({"base": SHORT, "grid": {"depth_mm": [3.0, 4.0, 4.5]}})
    results = Results(path)
    results.add({"trial": 0, "key": scenario_key(trials[0]), "error": "ValueError: x"})
    del results  # the process dies: no close, the journal stays
    journal_path(path).write_text(journal_path(path).read_text() + '{"trial": 1, "ke')  # cut mid-row
    assert list(read_results(path)["trial"]) == [0]
    with pytest.raises(ValueError, match="exists: --resume to complete it"):
        Results(path)
    table = run_sweep(trials, path, workers=0, resume=True)
    assert list(table["trial"]) == [0, 1, 2] and table.loc[0, "error"] == "ValueError: x"  # kept, not rerun
    assert pd.read_csv(path)["trial"].tolist() == [0, 1, 2] and not journal_path(path).exists()
    with pytest.raises(ValueError, match="holds trial 0 of another sweep"):
        run_sweep(expand({"base": SHORT, "grid": {"depth_mm": [2.0]}}), path, workers=0, resume=True)


def _wait_for_rows(path, count, process, timeout=120):
    start = time.monotonic()
    while time.monotonic() - start < timeout and process.poll() is None:
        if journal_path(path).exists() and len(journal_path(path).read_text().splitlines()) >= count:
            return
        time.sleep(0.05)
    raise AssertionError(f"the sweep did not reach {count} rows (exit {process.poll()})")


def test_ctrl_c_keeps_what_finished_and_resume_runs_only_the_rest(tmp_path):
    (tmp_path / "spec.yaml").write_text("grid: {object: [lemon, mango, potato, tomato], forgetting: [0.5, 0.7, 0.9, 0.95]}\n")
    args = [*CLI, "sweep", "spec.yaml", "-o", "r.parquet", "--workers", "1"]
    sweep = subprocess.Popen(args, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             start_new_session=True)
    _wait_for_rows(tmp_path / "r.parquet", 3, sweep)
    os.killpg(sweep.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole process group, workers too
    _, err = sweep.communicate(timeout=60)
    assert sweep.returncode == 130 and "Traceback" not in err
    first = read_results(tmp_path / "r.parquet")
    assert 3 <= len(first) < 16 and not journal_path(tmp_path / "r.parquet").exists()
    assert err.splitlines()[-1] == f"drake-leap: interrupted: {len(first)} of 16 trials kept in r.parquet; --resume runs the rest"
    out = cli("sweep", "spec.yaml", "-o", "r.parquet", "--resume", "--workers", "1", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout == "16 of 16 trials in r.parquet, 0 failed\n"
    union = read_results(tmp_path / "r.parquet")
    assert list(union["trial"]) == list(range(16))
    kept = union.set_index("trial").loc[first["trial"]]
    assert list(kept["wall_time_s"]) == list(first["wall_time_s"])  # the same rows, not run again
    assert not set(union.set_index("trial").drop(first["trial"])["worker"]) & set(first["worker"])


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """``dask scheduler`` and two ``dask worker`` processes on loopback; killed whatever happens."""
    from dask.distributed import Client

    logs = tmp_path_factory.mktemp("dask")
    address = f"tcp://127.0.0.1:{_free_port()}"
    loopback = ["--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0"]  # (--no-dashboard still serves on 0.0.0.0)
    commands = [["scheduler", *loopback, "--port", address.rsplit(":", 1)[1]]]
    commands += [["worker", address, "--nthreads", "1", *loopback, "--name", f"w{i}"] for i in range(2)]
    processes = []
    try:
        for i, command in enumerate(commands):
            with open(logs / f"{i}.log", "w") as log:
                processes.append(subprocess.Popen([sys.executable, "-m", "dask", *command], stdout=log, stderr=log,
                                                  start_new_session=True))
            if i == 0:
                time.sleep(0.5)
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=60)
        yield address, processes[1:]
    finally:
        for process in processes:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=30)


def test_external_scheduler_gives_the_local_cluster_table(dask_cluster, tmp_path):
    address, _ = dask_cluster
    trials = expand({"base": SHORT, "grid": {"object": ["orange", "sponge_ball"]},
                     "sample": {"trials": 2, "seed": 3, "uniform": {"depth_mm": [3.0, 4.5]}}})
    remote = run_sweep(trials, tmp_path / "remote.parquet", scheduler=address)
    local = run_sweep(trials, tmp_path / "local.parquet", workers=2)
    assert remote["error"].isna().all() and len(remote) == 4
    pd.testing.assert_frame_equal(remote.drop(columns=list(VARYING)), local.drop(columns=list(VARYING)))


def test_a_worker_killed_mid_sweep_every_trial_once(dask_cluster, tmp_path):
    address, workers = dask_cluster
    (tmp_path / "spec.yaml").write_text("grid: {object: [lemon, mango, potato, tomato, orange], depth_mm: [4.0, 4.5, 5.0, 5.5]}\n")
    sweep = subprocess.Popen([*CLI, "sweep", "spec.yaml", "-o", "r.parquet", "--scheduler", address],
                             cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_rows(tmp_path / "r.parquet", 4, sweep)
    os.killpg(workers[1].pid, signal.SIGKILL)  # the worker and its nanny, lost without a word
    assert sweep.poll() is None
    out, err = sweep.communicate(timeout=180)
    assert sweep.returncode == 0, err
    assert out == "20 of 20 trials in r.parquet, 0 failed\n"
    table = read_results(tmp_path / "r.parquet")
    assert list(table["trial"]) == list(range(20)) and table["error"].isna().all()
    assert table["worker"].nunique() == 2  # both worked before one was lost



def test_one_place_for_defaults_a_realistic_sweep_is_what_simulate_gives(tmp_path):
    """A realistic hand takes the real-motor loop wherever its scenario comes from: a sweep spec gives
    the command line's figures to the last digit, and a custom stiffness is recorded as no Table I object."""
    from drake_leap.scenario import REAL_MOTOR_SETTINGS

    (tmp_path / "spec.yaml").write_text("base: {hand: realistic, seed: 4}\ngrid: {stiffness_n_per_mm: [0.02]}\n")
    (trial,) = load_spec(tmp_path / "spec.yaml")
    assert {key: getattr(trial, key) for key in REAL_MOTOR_SETTINGS} == REAL_MOTOR_SETTINGS
    row = run_sweep([trial], workers=0).iloc[0]
    out = subprocess.run([*CLI, "simulate", "--hand", "realistic", "--seed", "4", "--stiffness", "0.02", "--json"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    cli = json.loads(out.stdout)
    assert row["estimated_stiffness_n_per_mm"] == cli["estimated_stiffness_n_per_mm"] and row["rate_hz"] == cli["rate_hz"]
    assert pd.isna(row["object"]) and row["stiffness_n_per_mm"] == 0.02
    # from Python and from a scenario file alike; what the scenario sets stays set
    assert Scenario(hand="realistic").rate_hz == REAL_MOTOR_SETTINGS["rate_hz"] == Scenario(calibration="c.yaml").rate_hz
    (tmp_path / "s.yaml").write_text("hand: realistic\nkd: 80\n")
    given = load_scenario(tmp_path / "s.yaml")
    assert (given.rate_hz, given.kp, given.kd, given.duration_s) == (50.0, 900.0, 80.0, REAL_MOTOR_SETTINGS["duration_s"])
    assert Scenario(hand="realistic", method="paper").rate_hz == 50.0


def test_unbounded_sweeps_are_counted_and_refused_before_anything_is_made(tmp_path):
    from drake_leap.analysis.spec import MAX_TRIALS

    for spec, words in (({"grid": {"stiffness_n_per_mm": {"linspace": [0.01, 0.1, 10**9]}}}, "linspace gives 1,000,000,000 values"),
                        ({"grid": {"seed": {"range": [0, 10**12]}}}, "range gives"),
                        ({"sample": {"trials": 10**8, "uniform": {"kp": [400.0, 900.0]}}}, "100,000,000 trials"),
                        ({"grid": {"seed": {"range": [0, 1000]}, "kp": {"linspace": [400, 900, 1000]}}}, "gives 1,000,000 trials")):
        start = time.perf_counter()
        with pytest.raises(ValueError, match=words):
            expand(spec)
        assert time.perf_counter() - start < 5.0
    assert len(expand({"grid": {"seed": {"range": [0, MAX_TRIALS]}}})) == MAX_TRIALS


def test_a_second_sweep_on_the_same_output_is_refused_and_nothing_but_a_file_is_replaced(tmp_path):
    from drake_leap.analysis.results import Results

    first = Results(tmp_path / "r.parquet", overwrite=True)
    with pytest.raises(ValueError, match="another sweep is writing it"):
        Results(tmp_path / "r.parquet", overwrite=True)
    first.close()
    Results(tmp_path / "r.parquet", overwrite=True).close()  # free again
    (tmp_path / "target.parquet").write_text("")
    (tmp_path / "link.parquet").symlink_to(tmp_path / "target.parquet")
    for path in (tmp_path / "link.parquet", tmp_path, "/dev/null"):
        with pytest.raises(ValueError, match="is not a regular file"):
            Results(path, overwrite=True)
    assert (tmp_path / "link.parquet").is_symlink()
