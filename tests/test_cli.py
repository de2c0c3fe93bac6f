"""The ``drake-leap`` command: output, log, and one-line errors, run from another directory."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import CLI, PACKAGE_ROOT
from drake_leap.runlog import COLUMNS

KEYS = {"object", "true_stiffness_n_per_mm", "estimated_stiffness_n_per_mm", "error_percent",
        "deepest_deformation_mm", "settle_time_s", "settle_deformation_mm", "wall_time_s"}


def run(*args, cwd):
    return subprocess.run([*CLI, *args], cwd=cwd, capture_output=True, text=True, timeout=300)


@pytest.mark.skipif((PACKAGE_ROOT / "pyproject.toml").exists(), reason="running from the source tree, not installed")
def test_console_script_is_installed():
    script = Path(sys.executable).parent / "drake-leap"
    out = subprocess.run([str(script), "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "simulate" in out.stdout


def test_simulate_json_and_log(tmp_path):
    out = run("simulate", "--object", "tomato", "--json", "--log", "run.csv", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert KEYS <= result.keys()
    assert result["object"] == "tomato" and result["true_stiffness_n_per_mm"] == 0.036
    assert abs(result["error_percent"]) < 0.1
    lines = (tmp_path / "run.csv").read_text().splitlines()
    assert lines[0] == "# drake_leap run log v3" and lines[1].startswith("# scenario: ")
    assert json.loads(lines[1].split("scenario: ", 1)[1])["object"] == "tomato"
    assert lines[2].split(",") == COLUMNS
    data = np.loadtxt(tmp_path / "run.csv", delimiter=",", skiprows=3)
    assert data.shape == (251, len(COLUMNS))
    column = {name: data[:, i] for i, name in enumerate(COLUMNS)}
    assert np.all(np.diff(column["time_s"]) > 0)
    assert column["stiffness_n_per_m"][-1] * 1e-3 == pytest.approx(result["estimated_stiffness_n_per_mm"], rel=1e-9)
    assert column["deformation_m"].max() * 1e3 == pytest.approx(result["deepest_deformation_mm"], rel=1e-9)
    assert np.all(np.isfinite(column["true_force_n"]))


def test_simulate_human_summary_with_custom_stiffness(tmp_path):
    out = run("simulate", "--stiffness", "0.05", "--depth", "3", "--duration", "2", "--hold", "0.5",
              "--forgetting", "0.8", "--rate", "100", "--no-compensation", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("custom: K = 0.050") and len(out.stdout.splitlines()) == 1


def test_table_json(tmp_path):
    out = run("table", "--json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout)
    assert [r["object"] for r in rows] == ["lemon", "mango", "orange", "potato", "tomato", "sponge_ball"]
    for r in rows:
        assert KEYS | {"paper_estimate_n_per_mm"} <= r.keys()
        assert abs(r["error_percent"]) < 0.1
    assert rows[1]["paper_estimate_n_per_mm"] == 0.035


def test_table_human(tmp_path):
    out = run("table", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert sum(line.split()[0] in ("lemon", "mango", "orange", "potato", "tomato", "sponge_ball")
               for line in out.stdout.splitlines() if line.strip()) == 6


def test_bench_json(tmp_path):
    out = run("bench", "--json", "--repeats", "1", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["trial_real_time_factor"] > 0 and result["table_wall_time_s"] > 0
    assert set(result["control_tick_cost_us"]) == {"controller", "observer", "estimator", "total"}
    assert result["hardware_loop"]["loop_rate_hz"] > 0 and result["hardware_loop"]["ticks"] > 100
    real = result["realistic_trial"]
    assert real["trials"] == 1 and real["realistic_over_ideal_wall"] == pytest.approx(
        real["ideal_real_time_factor"] / real["realistic_real_time_factor"])


@pytest.mark.parametrize("args, message", [
    (["simulate", "--object", "banana"], "unknown object 'banana'"),
    (["simulate", "--stiffness", "-0.1"], "stiffness must be a positive number"),
    (["simulate", "--stiffness", "0"], "stiffness must be a positive number"),
    (["simulate", "--stiffness", "soft"], "invalid float value: 'soft'"),
    (["simulate", "--stiffness", "nan"], "stiffness must be a positive number"),
    (["simulate", "--forgetting", "0"], "forgetting factor must be in (0, 1]"),
    (["simulate", "--forgetting", "1.01"], "forgetting factor must be in (0, 1]"),
    (["simulate", "--depth", "0"], "depth must be positive"),
    (["simulate", "--depth", "35"], "beyond the finger's reach"),
    (["simulate", "--rate", "-50"], "rate must be positive"),
    (["simulate", "--duration", "0"], "duration must be positive"),
    (["simulate", "--precision", "0"], "precision must be a percentage in (0, 100)"),
    (["simulate", "--precision", "-2"], "precision must be a percentage in (0, 100)"),
    (["simulate", "--precision", "nan"], "precision must be a percentage in (0, 100)"),
    (["simulate", "--scenario", "missing.yaml"], "missing.yaml"),
    (["simulate", "--object", "mango", "--stiffness", "0.1"], "not allowed with argument"),
    (["fly"], "invalid choice: 'fly'"),
])
def test_bad_input_gets_one_line_and_nonzero_exit(tmp_path, args, message):
    out = run(*args, cwd=tmp_path)
    assert out.returncode != 0
    assert out.stdout == ""
    assert len(out.stderr.splitlines()) == 1 and message in out.stderr and "Traceback" not in out.stderr


def test_scenario_yaml_with_lists(tmp_path):
    (tmp_path / "s.yaml").write_text("object: potato\nhand_rpy_deg: [0, 0, 0]\ncontact_configuration_rad: [0.4, 0.5, 0.4]\n")
    out = run("simulate", "--scenario", "s.yaml", "--json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["object"] == "potato"
    (tmp_path / "bad.yaml").write_text("object: potato\nbogus: 1\n")
    out = run("simulate", "--scenario", "bad.yaml", cwd=tmp_path)
    assert out.returncode == 1 and "bogus" in out.stderr and len(out.stderr.splitlines()) == 1


@pytest.mark.parametrize("args, message", [
    (["simulate", "--log", "old.csv"], "--log old.csv exists: give --overwrite to replace it"),
    (["simulate", "--scenario", "s.yaml", "--log", "s.yaml"], "--log s.yaml is also --scenario: refusing to write over it"),
    (["simulate", "--scenario", "s.yaml", "--log", "s.yaml", "--overwrite"], "--log s.yaml is also --scenario"),
    (["simulate", "--log", "new.csv", "--html", "new.csv"], "--html new.csv is also --log"),
    (["plot", "old.csv", "-o", "old.csv", "--overwrite"], "-o old.csv is also --log"),
    (["plot", "old.csv", "-o", "picture.png"], "-o picture.png exists: give --overwrite"),
])
def test_no_output_replaces_a_file_silently(tmp_path, args, message):
    for name, text in (("old.csv", "a log\n"), ("s.yaml", "depth_mm: 4.0\n"), ("picture.png", "png\n")):
        (tmp_path / name).write_text(text)
    out = run(*args, cwd=tmp_path)
    assert out.returncode == 1 and out.stderr.startswith(f"drake-leap: error: {message}"), out.stderr
    assert (tmp_path / "old.csv").read_text() == "a log\n" and (tmp_path / "s.yaml").read_text() == "depth_mm: 4.0\n"
    assert not (tmp_path / "new.csv").exists()


def test_overwrite_replaces_a_log(tmp_path):
    (tmp_path / "old.csv").write_text("a log\n")
    out = run("simulate", "--duration", "0.5", "--hold", "0", "--log", "old.csv", "--overwrite", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "old.csv").read_text().startswith("# drake_leap run log v3")


def test_real_motors_get_the_real_motor_loop_unless_told_otherwise():
    """On a realistic or calibrated hand the loop runs at REAL_MOTOR_SETTINGS; any of rate and gains
    given, a scenario file, the paper's method and the ideal hand keep the scenario's."""
    from drake_leap.cli.options import scenario_from_args as _scenario
    from drake_leap.cli import make_parser as _make_parser
    from drake_leap.scenario import REAL_MOTOR_SETTINGS, Scenario

    def scenario(*argv):
        return _scenario(_make_parser().parse_args(["simulate", *argv]))

    real = scenario("--hand", "realistic", "--seed", "2")
    assert {key: getattr(real, key) for key in REAL_MOTOR_SETTINGS} == REAL_MOTOR_SETTINGS
    assert scenario("--hand", "realistic", "--rate", "50").rate_hz == 50.0
    assert scenario("--hand", "realistic", "--kd", "80").rate_hz == Scenario().rate_hz  # the loop: all, or none
    assert scenario("--hand", "realistic", "--kd", "80").duration_s == REAL_MOTOR_SETTINGS["duration_s"]
    assert scenario("--hand", "realistic", "--duration", "3").rate_hz == REAL_MOTOR_SETTINGS["rate_hz"]
    assert scenario("--hand", "realistic", "--method", "paper").rate_hz == Scenario().rate_hz
    assert scenario().rate_hz == Scenario().rate_hz
    # the press and release runs two cycles unless told otherwise; the holds are the real-motor press's
    assert (real.press_protocol, real.press_cycles, real.hold_s, real.end_time) == ("press_release", 2, 0.5, 7.0)
    one = scenario("--hand", "realistic", "--cycles", "1", "--hold", "1")
    assert (one.press_cycles, one.end_time) == (1, 5.0)
