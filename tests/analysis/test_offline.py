"""Offline tools on run logs: the replay reproduces the online estimate; bad logs get clear errors."""

import json
import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import CLI

from drake_leap.analysis.offline import estimate, linear_fit
from drake_leap.runlog import COLUMNS, read_log
from drake_leap.scenario import Scenario
from drake_leap.trials import simulate



@pytest.fixture(scope="module")
def sim_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "run.csv"
    result, _, _ = simulate(Scenario(object="tomato"), log_path=path)
    return path, result


def test_replay_reproduces_the_online_estimate(sim_log):
    path, online = sim_log
    log = read_log(path)
    result, series = estimate(log)
    logged = log["stiffness_n_per_m"]
    pressed = logged != 0
    assert pressed.sum() > 200
    np.testing.assert_allclose(series["stiffness"][pressed], logged[pressed], rtol=1e-9)
    np.testing.assert_array_equal(series["stiffness"][~pressed], 0.0)
    np.testing.assert_allclose(series["tip_force"], np.column_stack([log["force_x_n"], log["force_y_n"]]), rtol=1e-9, atol=1e-15)
    assert result["estimated_stiffness_n_per_mm"] == pytest.approx(online["estimated_stiffness_n_per_mm"], rel=1e-9)
    assert result["max_relative_difference_from_logged"] < 1e-9
    # the fits: the true force is K·x + b·ẋ (b = K·5 ms): over a press at ẋ/x ≲ 0.2 /s on average the
    # viscous share tilts the line by about 0.1 %; the observed force is a lag of it
    assert result["true_force_fit_n_per_mm"] == pytest.approx(0.036, rel=2e-3)
    assert result["true_force_fit_n_per_mm"] < 0.036
    assert result["offline_fit_n_per_mm"] == pytest.approx(0.036, rel=2e-3)


def test_a_press_and_release_log_is_estimated_as_online_by_the_cycle_estimator(tmp_path, sim_log):
    # A calibrated realistic hand: the online estimate is the cycle estimator's, which the replay runs in
    # the online diagram itself (the recording as the finger block), not the RLS of the log's column.
    from drake_leap.calibration.routine import calibrate
    from drake_leap.calibration.sweeps import SweepSettings
    from drake_leap.calibration.file import save_calibration
    from drake_leap.scenario import real_motor_scenario

    hand = real_motor_scenario(seed=2, object=None, duration_s=1.0, hold_s=0.2, cycles=1)
    calibration, _, _ = calibrate(hand, settings=SweepSettings(duration=8.0))
    save_calibration(calibration, tmp_path / "cal.yaml")
    scenario = hand.__class__(**{**hand.__dict__, "object": "potato", "calibration": str(tmp_path / "cal.yaml")})
    online, _, _ = simulate(scenario, log_path=tmp_path / "run.csv")
    assert online["estimator"] == "cycle"
    result, _ = estimate(read_log(tmp_path / "run.csv"))
    assert result["estimator"] == "cycle"
    for key in ("estimated_stiffness_n_per_mm", "stiffness_interval_n_per_mm", "error_percent"):
        assert result[key] == pytest.approx(online[key], rel=1e-12, abs=1e-15), key
    assert (result["status"], result["settle_time_s"]) == (online["status"], online["settle_time_s"])
    assert result["logged_estimate_n_per_mm"] != pytest.approx(online["estimated_stiffness_n_per_mm"], rel=1e-3)
    # what plot draws: the cycle estimate per row, whose last is the run's; none for a press's log
    from drake_leap.analysis.offline import cycle_estimate_n_per_mm
    from drake_leap.analysis.plots import plot_run

    series = cycle_estimate_n_per_mm(read_log(tmp_path / "run.csv"))
    assert series[-1] == pytest.approx(online["estimated_stiffness_n_per_mm"], rel=1e-12) and np.isnan(series[0])
    assert cycle_estimate_n_per_mm(read_log(sim_log[0])) is None
    labels = [line.get_label() for line in plot_run(read_log(tmp_path / "run.csv"), cycle_n_per_mm=series).axes[2].lines]
    assert labels[:2] == ["cycle estimate (press and release: the run's)", "RLS estimate"]
    # a simulated hand's log takes only that hand's calibration, as online
    with pytest.raises(ValueError, match=r"calibration is of another hand \(simulated realistic hand, seed 2\), "
                                         "not simulated ideal hand"):
        estimate(read_log(sim_log[0]), calibration=str(tmp_path / "cal.yaml"))


def test_replay_with_other_settings(sim_log):
    path, _ = sim_log
    result, _ = estimate(read_log(path), forgetting=0.95, observer_gain=40.0)
    assert result["forgetting"] == 0.95 and result["observer_gain"] == 40.0
    assert abs(result["error_percent"]) < 0.1
    assert result["max_relative_difference_from_logged"] > 1e-6  # it really re-estimated
    with pytest.raises(ValueError, match="forgetting factor"):
        estimate(read_log(path), forgetting=2.0)


def test_linear_fit():
    x = np.linspace(0, 5e-3, 50)
    assert linear_fit(x, 30.0 * x + 0.01, 1e-4) == (pytest.approx(0.03), pytest.approx(0.01))
    assert linear_fit(x, x, 1.0) == (None, None)


def test_log_readable_by_numpy_and_pandas(sim_log):
    path, _ = sim_log
    data = np.loadtxt(path, delimiter=",", skiprows=3)
    assert data.shape[1] == len(COLUMNS)
    pandas = pytest.importorskip("pandas")
    frame = pandas.read_csv(path, comment="#")
    assert list(frame.columns) == COLUMNS and len(frame) == len(data)


def lines_of(path):
    return Path(path).read_text().splitlines()


def test_a_last_line_cut_by_a_kill_is_left_out(sim_log, tmp_path):
    # SIGKILL mid-write leaves a line without its newline at the end: the rows before it read back;
    # the same line with its newline is a malformed row, named (below)
    path, _ = sim_log
    cut = tmp_path / "cut.csv"
    cut.write_text("\n".join(lines_of(path)[:50]) + "\n" + lines_of(path)[50][:20])
    assert len(read_log(cut)["time_s"]) == 47


@pytest.mark.parametrize("mangle, message", [
    (lambda lines: ["time,x", "1,2"], "not a drake_leap run log"),
    (lambda lines: lines[:1], "truncated in its header"),
    (lambda lines: lines[:1] + ["# scenario: {oops"] + lines[2:], "line 2: unreadable scenario"),
    (lambda lines: lines[:2] + ["a,b,c"] + lines[3:], "line 3: columns"),
    (lambda lines: lines[:3], "no samples"),
    (lambda lines: lines[:50] + [lines[50][:20]], "line 51: 2 of 24 values (truncated?)"),
    (lambda lines: lines[:10] + [lines[10].replace(",", ",x", 1)] + lines[11:], "line 11: a value is not a number"),
    (lambda lines: lines[:10] + [lines[9]] + lines[10:], "times do not increase"),
])
def test_malformed_logs_are_named(sim_log, tmp_path, mangle, message):
    path, _ = sim_log
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(mangle(lines_of(path))) + "\n")
    with pytest.raises(ValueError, match=re.escape(message)):
        read_log(bad)
    out = subprocess.run([*CLI, "estimate", str(bad)], capture_output=True, text=True)
    assert out.returncode == 1 and len(out.stderr.splitlines()) == 1 and "Traceback" not in out.stderr


def test_estimate_and_plot_commands(sim_log, tmp_path):
    path, online = sim_log
    out = subprocess.run([*CLI, "estimate", str(path), "--json"], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["estimated_stiffness_n_per_mm"] == pytest.approx(online["estimated_stiffness_n_per_mm"], rel=1e-9)
    assert {"offline_fit_n_per_mm", "true_stiffness_n_per_mm", "settle_deformation_mm"} <= result.keys()
    out = subprocess.run([*CLI, "plot", str(path), "-o", "run.png"], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    png = (tmp_path / "run.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_ctrl_c_keeps_the_log(tmp_path):
    """A long run interrupted by SIGINT exits 130 and leaves a valid log of what it recorded."""
    proc = subprocess.Popen([*CLI, "simulate", "--object", "mango", "--duration", "900", "--log", "run.csv"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (tmp_path / "run.csv").exists():  # the log starts with the run
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.1)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip() == "drake-leap: interrupted" and "Traceback" not in err
    log = read_log(tmp_path / "run.csv")
    assert 0 < log["time_s"][-1] < 1000 and len(log["time_s"]) > 10


def test_sweep_figures_name_their_quantities_with_units():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drake_leap.analysis.experiments import sweep
    from drake_leap.analysis.plots import plot_convergence, plot_sweep

    base = Scenario(duration_s=0.5, hold_s=0.1)
    rows, logs = sweep("observer_gain", [10.0, 25.0], ("mango",), base, with_logs=True)
    fig = plot_sweep(rows, "observer_gain")
    assert [ax.get_xlabel() for ax in fig.axes] == ["observer gain K_O (1/s)"] * 2
    assert fig._suptitle.get_text() == "sensitivity to the observer gain K_O (1/s)"
    assert fig.axes[1].get_ylabel() == "deformation when settled within 2 % (mm)"
    assert len(plot_sweep(rows, "observer_gain", settle=False).axes) == 1
    fig = plot_convergence(logs["mango"], "observer_gain")
    ax = fig.axes[0]
    assert ax.get_title() == "mango (0.034 N/mm): convergence against the observer gain K_O (1/s)"
    assert ax.get_legend().get_title().get_text() == "observer gain K_O (1/s)" and len(ax.get_lines()) == 2
    errors = ax.get_lines()[0].get_ydata()
    drawn = errors[np.isfinite(errors)]
    assert np.isnan(errors[0]) and drawn.size > 10  # no estimate drawn before the first update
    assert drawn[-1] < drawn[0] and drawn[-1] < 2.0  # then it converges (a 0.5 s press: within 2 %)
    plt.close("all")
