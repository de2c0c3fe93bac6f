"""Every input gets a one-line answer: each rough edge a new (or careless) user hits, as a table of
command lines run in-process through ``cli.main``, and the guarantee that no command prints a
traceback or more than a line or two for any input of a corpus of bad ones."""

import json
import subprocess
from dataclasses import fields

import numpy as np
import pytest

from conftest import CLI
from drake_leap import cli
from drake_leap.runlog import COLUMNS
from drake_leap.scenario import Scenario

FILES = {
    "unclosed.yaml": "object: [1,2\n",
    "empty.yaml": "",
    "comments.yaml": "# nothing but a comment\n",
    "list.yaml": "- 1\n- 2\n",
    "python_tag.yaml": '!!python/object/apply:os.system ["touch pwned"]\n',
    "custom_tag.yaml": "object: !custom mango\n",
    "rpy2.yaml": "hand_rpy_deg: [0, 0]\n",
    "rpy_nan.yaml": "hand_rpy_deg: [.nan, 0, 0]\n",
    "q_nan.yaml": "contact_configuration_rad: [.nan, 0.5, 0.4]\n",
    "step1us.yaml": "plant_time_step_s: 1e-6\n",
    "force.yaml": "max_force_n: 1e308\n",
    "deformation.yaml": "max_deformation_mm: 1e308\n",
    "fast.yaml": "rate_hz: fast\n",
    "bogus.yaml": "bogus: 1\n",
    "binary.yaml": b"\x89PNG\r\n\x1a\n\x00\x00",
}


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    """A folder of bad inputs: the YAML files above and logs broken in each way of the issue."""
    from drake_leap.analysis.experiments import record_log

    folder = tmp_path_factory.mktemp("corpus")
    for name, text in FILES.items():
        (folder / name).write_bytes(text if isinstance(text, bytes) else text.encode())
    good = record_log(Scenario(stiffness_n_per_mm=0.05, object=None, duration_s=0.5, hold_s=0.0), folder / "good.csv")
    lines = good.read_text().splitlines()
    scenario = json.loads(lines[1].removeprefix("# scenario: "))

    def log(name, scenario_line=None, column=None, value=None, row=20):
        out = list(lines)
        if scenario_line is not None:
            out[1] = "# scenario: " + scenario_line
        if column is not None:
            values = out[row].split(",")
            values[COLUMNS.index(column)] = value
            out[row] = ",".join(values)
        (folder / name).write_text("\n".join(out) + "\n")

    log("list_scenario.csv", "[1, 2]")
    log("string_scenario.csv", '"mango"')
    log("string_rate.csv", json.dumps({**scenario, "rate_hz": "fast"}))
    log("string_depth.csv", json.dumps({**scenario, "depth_mm": "5"}))
    log("object_5.csv", json.dumps({**scenario, "object": 5, "stiffness_n_per_mm": None}))
    log("nan_row.csv", column="q2_rad", value="nan")
    log("inf_row.csv", column="v1_rad_per_s", value="inf")
    log("huge_torque.csv", column="tau1_nm", value="1e300")
    (folder / "run.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4)
    (folder / "adir").mkdir()
    return folder


def run_main(args, capsys):
    status = cli.main(args)
    out = capsys.readouterr()
    return status, out.out, out.err


# (command line, a fragment of the one line it must print). Files are those of the corpus.
CASES = [
    # scenario YAML
    (["simulate", "--scenario", "unclosed.yaml"], "not valid YAML: expected ',' or ']'"),
    (["run", "--config", "unclosed.yaml"], "hardware config unclosed.yaml: not valid YAML: expected ',' or ']'"),
    (["run", "--config", "/dev/zero"], "hardware config /dev/zero: not a text file"),
    (["run", "--config", "python_tag.yaml"], "hardware config python_tag.yaml: YAML tags are not supported"),
    (["emulate", "--config", "list.yaml"], "hardware config list.yaml: its top level is a list, not a mapping"),

    (["simulate", "--scenario", "list.yaml"], "scenario file list.yaml: its top level is a list, not a mapping"),
    (["simulate", "--scenario", "python_tag.yaml"], "YAML tags are not supported (!!python/object/apply:os.system"),
    (["simulate", "--scenario", "custom_tag.yaml"], "YAML tags are not supported (!custom"),
    (["simulate", "--scenario", "/dev/zero"], "scenario file /dev/zero: not a text file"),
    (["simulate", "--scenario", "binary.yaml"], "not a text file"),
    (["simulate", "--scenario", "rpy2.yaml"], "hand_rpy_deg needs 3 finite numbers, got [0.0, 0.0]"),
    (["simulate", "--scenario", "rpy_nan.yaml"], "hand_rpy_deg needs 3 finite numbers"),
    (["simulate", "--scenario", "q_nan.yaml"], "contact_configuration_rad needs 3 finite numbers"),
    (["simulate", "--scenario", "fast.yaml"], "scenario file fast.yaml: rate_hz must be a number, got 'fast'"),
    (["simulate", "--scenario", "bogus.yaml"], "bogus"),
    (["simulate", "--scenario", "step1us.yaml"], "the plant step 1e-06 s is below the 1e-05 s floor"),
    (["simulate", "--scenario", "force.yaml"], "force limit 1e+308 N is beyond the 4.5 N"),
    (["simulate", "--scenario", "deformation.yaml"], "deformation limit 1e+308 mm is beyond the 30 mm"),
    (["run", "--scenario", "force.yaml", "--port", "/dev/pts/999"], "force limit 1e+308 N is beyond the 4.5 N"),
    # logs
    (["estimate", "list_scenario.csv"], "line 2: the scenario is an array, not a JSON object"),
    (["plot", "list_scenario.csv", "-o", "x.png"], "line 2: the scenario is an array, not a JSON object"),
    (["estimate", "string_scenario.csv"], "line 2: the scenario is a string, not a JSON object"),
    (["estimate", "string_rate.csv"], "line 2: its scenario: rate_hz must be a number, got 'fast'"),
    (["plot", "string_depth.csv", "-o", "x.png"], "line 2: its scenario: depth_mm must be a number, got '5'"),
    (["estimate", "object_5.csv"], "its scenario: object must be a name, got 5"),
    (["plot", "object_5.csv", "-o", "x.png"], "its scenario: object must be a name, got 5"),
    (["estimate", "nan_row.csv"], "line 21: q2_rad is nan (a log's values must be finite)"),
    (["plot", "nan_row.csv", "-o", "x.png"], "line 21: q2_rad is nan"),
    (["estimate", "inf_row.csv"], "line 21: v1_rad_per_s is inf"),
    (["estimate", "huge_torque.csv"], "line 21: tau1_nm 1e+300 is beyond what a finger records"),
    (["estimate", "run.png"], "log run.png: not a drake_leap run log"),
    (["estimate", "/dev/zero"], "log /dev/zero: not a drake_leap run log"),
    (["estimate", "adir"], "log adir: Is a directory"),
    (["estimate", "missing.csv"], "log missing.csv: No such file or directory"),
    # numbers
    (["simulate", "--rate", "1e9"], "the trial is 5e+09 control ticks (5 s at 1e+09 Hz), more than the 50,000"),
    (["simulate", "--rate", "1e6"], "the trial is 5e+06 control ticks"),
    (["run", "--rate", "1e6", "--port", "/dev/pts/999"], "the trial is 5e+06 control ticks"),
    (["simulate", "--duration", "1e6"], "the trial is 5e+07 control ticks (1e+06 s at 50 Hz), more than the 50,000"),
    (["simulate", "--hold", "1e6"], "control ticks"),
    (["simulate", "--object", "rigid", "--duration", "900"], "the trial is 3.6e+06 plant steps (901 s of 250 µs)"),
    (["run", "--duration", "1e6", "--port", "/dev/pts/999"], "control ticks (1e+06 s at 50 Hz), more than the 50,000"),
    (["run", "--hold", "1e6", "--port", "/dev/pts/999"], "control ticks"),
    (["simulate", "--stiffness", "1e4"], "stiffness 10000 N/mm is beyond the 100 N/mm this simulator calls rigid"),
    (["simulate", "--stiffness", "1e308"], "beyond the 100 N/mm this simulator calls rigid (--object rigid)"),
    (["emulate", "--stiffness", "1e6"], "beyond the 100 N/mm this simulator calls rigid"),
    (["simulate", "--stiffness", "1e-308"], "stiffness 1e-308 N/mm is below 0.001 N/mm"),
    (["simulate", "--observer-gain", "1e-308"], "observer gain 1e-308 1/s is too slow for a 4 s press"),
    (["simulate", "--observer-gain", "99.99"], "observer gain must be in (0, 50] 1/s"),
    (["simulate", "--duration", "1e-300"], "duration 1e-300 s is shorter than one control period"),
    (["simulate", "--depth", "1e-9"], "depth 1e-09 mm is below 0.5 mm"),
    (["simulate", "--stiffness", "0.05", "--diameter", "0"], "diameter must be positive, got 0 mm"),
    (["simulate", "--stiffness", "0.05", "--diameter", "1e9"], "beyond the 150 mm the hand can hold"),
    (["simulate", "--kp", "nan"], "controller gains must be positive"),
    (["simulate", "--hand", "realistic", "--cycles", "0"], "cycles must be a whole number >= 1, got 0"),
    (["simulate", "--cycles", "1.5"], "argument --cycles: invalid int value: '1.5'"),
    (["simulate", "--hand", "realistic", "--cycles", "100000"], "control ticks"),
    # options
    (["plot", "good.csv", "-o", "adir"], "-o adir: is a folder"),
    (["plot", "good.csv", "-o", "nofolder.d/x"], "there is no folder nofolder.d"),
    (["plot", "good.csv", "-o", "picture"], "-o picture: give a file name ending in .png"),
    (["plot", "good.csv", "-o", ""], "-o: the file name is empty"),
    (["bench", "--repeats", "0"], "argument --repeats: must be from 1 to 1000, got 0"),
    (["bench", "--repeats", "two"], "argument --repeats: must be a whole number"),
    (["bench", "--emulator-parity", "--objects", "apple"], "unknown object 'apple': one of lemon"),
    (["bench", "--emulator-parity", "--seeds", "0"], "--seeds must be at least 1, got 0"),
    (["bench", "--sweeps", "31"], "--sweeps is for bench --realistic (the calibrations' sweeps)"),
    (["bench", "--check"], "--check is for bench --realistic"),
    (["bench", "--reference-error", "5"], "--reference-error is for bench --realistic"),
    (["bench", "--realistic", "--reference-error", "50"], "--reference-error 50: a percentage from -30 to 30"),
    (["bench", "--realistic", "--reference-tolerance", "nan"], "--reference-tolerance nan: a percentage from 0 to 30"),
    (["bench", "--hand-rpy-deg", "0", "0", "0"], "--hand-rpy-deg is for bench --realistic"),
    (["bench", "--realistic", "--hand-rpy-deg", "0", "0", "0"], "hand_rpy_deg [0.0, 0.0, 0.0]: gravity loads the finger's joints at 0 %"),
    (["bench", "--realistic", "--hand-rpy-deg", "1e9", "0", "0"], "hand_rpy_deg: each angle must be within ±360 degrees"),
    (["bench", "--busy", "2"], "--busy is for bench --realtime-pairs"),
    (["bench", "--usb-latency-ms", "4"], "--usb-latency-ms is for bench --realtime-pairs"),
    (["bench", "--hand", "realistic"], "--hand is for bench --realtime-pairs"),
    (["bench", "--realtime-pairs", "1", "--busy", "99"], "--busy 99: give 0 to 16 busy loops (--idle is --busy 0)"),
    (["bench", "--realtime-pairs", "1", "--idle", "--busy", "2"], "--busy 2: give 0 to 16 busy loops (--idle is --busy 0)"),
    (["bench", "--realtime-pairs", "1", "--usb-jitter-ms", "-3"], "--usb-jitter-ms -3: a delay in milliseconds from 0 to 100"),
    (["bench", "--realistic", "--sweeps", "2"], "sweeps of 2 s: the calibration's sweeps (--sweeps) must be 8 to 600 s"),
    (["calibrate", "--hand", "realistic", "-o", "c.yaml", "--sweeps", "nan"], "sweeps of nan s: the calibration's sweeps"),
    (["calibrate", "--hand", "realistic", "-o", "c.yaml", "--sweeps", "1e9"], "sweeps of 1e+09 s"),
    (["bench", "--sweeps-rate", "100"], "--sweeps-rate is for bench --realistic (the calibrations' sweeps)"),
    (["calibrate", "--hand", "realistic", "-o", "c.yaml", "--sweeps-rate", "2000"],
     "sweeps at 2000 Hz: the calibration's sweeps (--sweeps-rate) must run at 10 to 500 Hz"),
    (["calibrate", "--hand", "realistic", "-o", "c.yaml", "--sweeps-rate", "nan"], "sweeps at nan Hz"),
    (["simulate", "--dep", "3"], "unrecognized arguments: --dep 3"),
    (["run", "--port", ""], "--port: the port name is empty"),
    (["simulate", "--html", "nofolder.d/replay.html"], "--html nofolder.d/replay.html: there is no folder"),
    (["simulate", "--log", "nofolder.d/run.csv"], "--log nofolder.d/run.csv: there is no folder"),
    (["emulate", "--depth", "3"], "unrecognized arguments: --depth 3"),
    (["emulate", "--fault", "boom@1"], "argument --fault: fault 'boom@1': unknown kind 'boom'"),
    (["emulate", "--fault", "overload:99@1"], "--fault overload:99: no motor 99 on the bus"),
    (["emulate", "--hand", "realistic", "--seed", "3", "--then-reference", "0.05"], "only with --free-space"),
    (["emulate", "--free-space", "--then-reference", "nan"], "--then-reference nan: a positive stiffness in N/mm"),
    (["emulate", "--free-space", "--then-reference", "-1"], "--then-reference -1: a positive stiffness in N/mm"),
    (["emulate", "--usb-latency-ms", "-1"], "--usb-latency-ms -1: a delay in milliseconds from 0 to 100"),
    (["emulate", "--usb-jitter-ms", "nan"], "--usb-jitter-ms nan: a delay in milliseconds from 0 to 100"),
    (["emulate", "--usb-latency-ms", "1e9"], "--usb-latency-ms 1e+09: a delay in milliseconds from 0 to 100"),
]


@pytest.mark.parametrize("args, message", CASES, ids=[" ".join(a) for a, _ in CASES])
def test_bad_input_gets_one_line_naming_it(corpus, monkeypatch, capsys, args, message):
    monkeypatch.chdir(corpus)
    status, out, err = run_main(args, capsys)
    assert status != 0 and out == ""
    assert len(err.splitlines()) == 1, err
    assert message in err and "Traceback" not in err
    assert not (corpus / "pwned").exists() and not (corpus / "x.png").exists()


def corpus_commands():
    """Every command on bad inputs: each bad scenario file, each bad log, odd option values."""
    scenarios = [name for name in FILES] + ["/dev/zero", "missing.yaml", "adir", "good.csv"]
    logs = ["list_scenario.csv", "string_scenario.csv", "string_rate.csv", "string_depth.csv", "object_5.csv",
            "nan_row.csv", "inf_row.csv", "huge_torque.csv", "run.png", "/dev/zero", "adir", "unclosed.yaml", ""]
    for name in scenarios:
        if name in ("empty.yaml", "comments.yaml"):
            continue  # all defaults: a legitimate file (tested apart)
        for command in (["simulate"], ["table"], ["emulate"], ["run", "--port", "/dev/pts/999"]):
            yield [*command, "--scenario", name]
        yield ["run", "--config", name]  # none is a hardware config either (unknown keys at least)
        yield ["emulate", "--config", name]
    for name in logs:
        yield ["estimate", name]
        yield ["plot", name, "-o", "out.png"]
        yield ["estimate", "good.csv", "--forgetting", name]
    for value in ("nan", "inf", "-inf", "-1", "0", "1e308", "-1e308", "1e-308", "x", ""):
        for option in ("--depth", "--duration", "--hold", "--rate", "--forgetting", "--observer-gain", "--kp", "--kd",
                       "--stiffness", "--diameter", "--precision"):
            yield ["simulate", option, value]
        yield ["run", "--port", "/dev/pts/999", "--rate", value]
        yield ["emulate", "--rate", value]
        yield ["table", "--depth", value]
        yield ["estimate", "good.csv", "--observer-gain", value]
        yield ["bench", "--repeats", value]
    yield ["simulate", "--object", "banana"]
    yield ["simulate", "--object", ""]
    yield []
    yield ["--bogus"]


def test_no_command_prints_a_traceback_for_any_bad_input(corpus, monkeypatch, capsys):
    monkeypatch.chdir(corpus)
    lengths = []
    for args in corpus_commands():
        status, out, err = run_main(args, capsys)
        # Some odd values are legitimate (a hold of 1e-308 s, λ of 1e-308): those give an answer.
        assert status != 0 or len(out.splitlines()) >= 1, args
        assert "Traceback" not in err and "Traceback" not in out, args
        assert len(err.splitlines()) <= 2, (args, err)  # one line; an argparse usage error adds its usage
        assert "unexpected" not in err, (args, err)  # each is a specific message, not the net's
        lengths.append(len(err.splitlines()))
    assert len(lengths) > 280


def test_a_scenario_file_of_nothing_but_comments_keeps_the_defaults(corpus):
    from drake_leap.scenario import hardware_scenario, load_scenario

    assert load_scenario(corpus / "empty.yaml") == Scenario()
    assert load_scenario(corpus / "comments.yaml", hardware_scenario()) == hardware_scenario()


def test_the_catch_all_turns_a_bug_into_one_line(monkeypatch, capsys):
    def broken(args):
        raise KeyError("oops")

    import drake_leap.cli.simulate

    monkeypatch.setattr(drake_leap.cli.simulate, "cmd_table", broken)
    status, out, err = run_main(["table"], capsys)
    assert status == 1 and err == "drake-leap: error: unexpected KeyError: 'oops' (a bug; please report it)\n"


def test_bad_input_as_a_process_prints_no_traceback(tmp_path):
    """The same through the interpreter (what a user sees), for a few cases."""
    (tmp_path / "bad.yaml").write_text("object: [1,2\n")
    for args in (["simulate", "--scenario", "bad.yaml"], ["estimate", "/dev/zero"], ["simulate", "--rate", "1e9"],
                 ["simulate", "--duration", "1e6"]):
        out = subprocess.run([*CLI, *args], cwd=tmp_path, capture_output=True, text=True, timeout=60)
        assert out.returncode == 1 and len(out.stderr.splitlines()) == 1 and "Traceback" not in out.stderr, out.stderr


def test_a_closed_pipe_ends_quietly(tmp_path):
    """``drake-leap table | head -1``: no "Broken pipe" message, and SIGPIPE's exit status."""
    proc = subprocess.Popen([*CLI, "simulate", "--duration", "0.5", "--hold", "0"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before anything is written
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 141 and err == b""


def test_version(capsys):
    with pytest.raises(SystemExit):
        cli.make_parser().parse_args(["--version"])
    assert capsys.readouterr().out.startswith("drake-leap 0.1.0 (drake ")
    assert run_main(["--version"], capsys)[0] == 0


def test_help_shows_each_commands_own_defaults(capsys):
    def help_text(command):
        status, out, _ = run_main([command, "--help"], capsys)
        assert status == 0
        return " ".join(out.split())

    run = help_text("run")  # the hardware defaults: 8 mm, λ 0.95
    assert "commanded deformation, mm (default 8)" in run and "(0, 1] (default 0.95)" in run
    simulate = help_text("simulate")
    assert "commanded deformation, mm (default 5)" in simulate and "(0, 1] (default 0.5)" in simulate
    # each of the real-motor settings (scenario.REAL_MOTOR_SETTINGS) says its value there
    for option in ("time of the cubic press, s (default 4; 2", "hold after the press, s (default 1; 0.5", "(default 50; 100",
                   "(default 900; 3000", "(default 60; 150"):
        assert option + " on real motors)" in simulate, option
    emulate = help_text("emulate")  # the emulated hand is the hand: it presses nothing itself
    assert "--depth" not in emulate and "--forgetting" not in emulate and "--rate" in emulate


def test_legitimate_inputs_get_the_right_answer(tmp_path, monkeypatch, capsys):
    """The diameter given is the diameter used; a custom object is not logged as mango; its plot says so;
    a plant step longer than the control period is shortened to a stable one (a right answer, not a refusal)."""
    import matplotlib

    matplotlib.use("Agg")
    from drake_leap.analysis.plots import plot_run
    from drake_leap.runlog import read_log

    monkeypatch.chdir(tmp_path)
    status, out, _ = run_main(["simulate", "--stiffness", "0.05", "--diameter", "60", "--duration", "0.5",
                               "--hold", "0", "--log", "run.csv", "--json"], capsys)
    assert status == 0
    log = read_log("run.csv")
    assert log.scenario["diameter_mm"] == 60.0 and log.scenario["object"] is None
    assert plot_run(log)._suptitle.get_text() == "custom object (0.05 N/mm)"
    (tmp_path / "step10.yaml").write_text("plant_time_step_s: 10\n")  # shortened to divide the period
    status, out, _ = run_main(["simulate", "--scenario", "step10.yaml", "--json"], capsys)
    assert status == 0 and abs(json.loads(out)["error_percent"]) < 0.1


def test_the_estimate_is_not_drawn_before_its_first_update(corpus):
    from drake_leap.analysis.plots import estimate_n_per_mm
    from drake_leap.runlog import read_log

    estimate = estimate_n_per_mm(read_log(corpus / "good.csv"))
    assert np.isnan(estimate[0]) and np.isfinite(estimate[-1]) and np.all(estimate[np.isfinite(estimate)] > 0)


def test_scenario_fields_all_checked():
    """Each field of the wrong type is refused by name (from Python, as from a log)."""
    wrong = {"object": 5, "stiffness_n_per_mm": "0.1", "compensation": "yes", "contact_configuration_rad": "0.4",
             "hand_rpy_deg": [0, "0", 0], "max_deformation_mm": [3], "object_model": 5, "object_parameters": {"exponent": "x"},
             "estimate_model": 1.5}
    for f in fields(Scenario):
        value = wrong.get(f.name, "fast")
        with pytest.raises(ValueError, match=f"^{f.name} must be"):
            Scenario(**{f.name: value}).validate()
