"""drake-leap: simulate the squeeze, reproduce the paper's Table II, benchmark.

    drake-leap simulate --object mango [--depth 5 --duration 4 --forgetting 0.5 --rate 50] [--json] [--log run.csv]
    drake-leap simulate --stiffness 0.05
    drake-leap table [--json]
    drake-leap sweep SPEC.yaml -o results.parquet [--workers N | --scheduler tcp://HOST:PORT]; report ...
    drake-leap bench [--json] [--sweep]

Shorten a run for tests with the scenario's own options (``--duration 0.5 --hold 0``), not a test mode.
"""

import argparse
import json
import os
import sys
from pathlib import Path

from drake_leap.cli_bench import add_bench_parser
from drake_leap.cli_logs import add_log_commands
from drake_leap.cli_models import add_model_options, add_models_parser, apply_model_options
from drake_leap.cli_motors import add_calibrate_parser, add_motor_options, emulated_hand_words, hardware_config

# The package (and pydrake) is imported inside main(), so that even a Ctrl-C during start-up ends in
# one line rather than a traceback.

MAX_REPEATS = 1000
IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".tif", ".tiff", ".webp", ".eps", ".ps", ".svgz", ".pgf")


class _Parser(argparse.ArgumentParser):
    """Bad arguments end in one line on stderr and exit status 2, not a usage dump; options are never
    abbreviated (``--dep 3`` is not ``--depth 3``)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _repeats(text):
    """argparse type: a whole number of repeats, 1 to MAX_REPEATS."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got '{text}'") from None
    if not 1 <= value <= MAX_REPEATS:
        raise argparse.ArgumentTypeError(f"must be from 1 to {MAX_REPEATS}, got {value}")
    return value


def _add_object_options(parser):
    from drake_leap.systems.spring_object import OBJECTS

    group = parser.add_mutually_exclusive_group()
    group.add_argument("--object", help=f"Table I object: {', '.join(OBJECTS)}")
    group.add_argument("--stiffness", type=float, help="a custom object's stiffness, N/mm")
    parser.add_argument("--diameter", type=float, help="a custom object's diameter, mm (default 50)")


def _add_scenario_options(parser, defaults, with_object=True):
    """The scenario's options, their help showing this command's defaults (and, simulated, those on
    real motors: ``scenario.REAL_MOTOR_SETTINGS``, the loop's rate and gains all or none)."""
    from drake_leap.scenario import REAL_MOTOR_SETTINGS

    if with_object:
        _add_object_options(parser)
    d = defaults
    parser.add_argument("--scenario", help="scenario YAML (keys of drake_leap.scenario.Scenario); options override it")
    parser.add_argument("--depth", type=float, help=f"commanded deformation, mm (default {d.depth_mm:g})")
    real = {} if d.object is None else {key: f"; {v:g} on real motors" for key, v in REAL_MOTOR_SETTINGS.items()}
    parser.add_argument("--duration", type=float, help=f"time of the cubic press, s (default {d.duration_s:g}{real.get('duration_s', '')})")
    parser.add_argument("--hold", type=float, help=f"hold after the press, s (default {d.hold_s:g}{real.get('hold_s', '')})")
    parser.add_argument("--forgetting", type=float, help=f"RLS forgetting factor in (0, 1] (default {d.forgetting:g})")
    parser.add_argument("--rate", type=float, help=f"control and estimation rate, Hz (default {d.rate_hz:g}{real.get('rate_hz', '')})")
    parser.add_argument("--observer-gain", type=float,
                        help=f"momentum observer gain K_O, 1/s, at most the rate (default half the rate: {d.observer_gain_per_s:g} at {d.rate_hz:g} Hz)")
    parser.add_argument("--kp", type=float, help=f"controller position gain, 1/s^2 (default {d.kp:g}{real.get('kp', '')})")
    parser.add_argument("--kd", type=float, help=f"controller velocity gain, 1/s (default {d.kd:g}{real.get('kd', '')})")
    parser.add_argument("--no-compensation", action="store_true", help="do not feed the observed torque back (eq. 9)")
    parser.add_argument("--precision", type=float,
                        help="end the press as soon as the 95 %% interval's half-width is within this, %% of the estimate")
    add_motor_options(parser)
    add_model_options(parser)


def _check_output(path, option, suffixes=None):
    """Refuses, before any work, an output file that could not be written: an empty name, a folder, a
    missing or read-only folder, or (with ``suffixes``) a name without one of them."""
    if path is None:
        return
    if not path.strip():
        raise ValueError(f"{option}: the file name is empty")
    target = Path(path)
    if target.is_dir():
        raise ValueError(f"{option} {path}: is a folder; give a file name")
    folder = target.parent
    if not folder.is_dir():
        raise ValueError(f"{option} {path}: there is no folder {folder}")
    if not os.access(folder, os.W_OK):
        raise ValueError(f"{option} {path}: the folder {folder} is not writable")
    if suffixes and target.suffix.lower() not in suffixes:
        raise ValueError(f"{option} {path}: give a file name ending in {', '.join(suffixes[:3])}, ... (the image format)")


def _scenario(args, object_name=None, hardware=False, emulated=False):
    """The trial the options give: ``hardware``, a command on a bus; ``emulated``, the emulated hand,
    which ticks at the hardware commands' rate (the real-motor loop is the simulation's own)."""
    from drake_leap.scenario import REAL_MOTOR_LOOP, REAL_MOTOR_PRESS, Scenario, hardware_scenario, load_scenario

    defaults = hardware_scenario() if hardware else Scenario()
    scenario = load_scenario(args.scenario, defaults) if getattr(args, "scenario", None) is not None else defaults
    option = {name: getattr(args, name, None) for name in (
        "depth", "duration", "hold", "forgetting", "rate", "observer_gain", "kp", "kd", "stiffness", "object", "diameter")}
    options = {
        "depth_mm": option["depth"], "duration_s": option["duration"], "hold_s": option["hold"],
        "forgetting": option["forgetting"], "rate_hz": option["rate"], "observer_gain": option["observer_gain"],
        "kp": option["kp"], "kd": option["kd"], "diameter_mm": option["diameter"],
        **{key: getattr(args, key, None) for key in ("hand", "seed", "motor", "protocol", "cycles", "method", "calibration")},
    }
    if object_name is not None:
        options["object"], scenario.stiffness_n_per_mm, scenario.diameter_mm = object_name, None, None
    elif option["stiffness"] is not None:
        # A custom object is no Table I object: the log's scenario must not name one.
        options["stiffness_n_per_mm"], scenario.object = option["stiffness"], None
    elif option["object"] is not None:
        options["object"], scenario.stiffness_n_per_mm = option["object"], None
    for key, value in options.items():
        if value is not None:
            setattr(scenario, key, value)
    if not (hardware or emulated) and getattr(args, "scenario", None) is None and scenario.on_real_motors:
        loop = REAL_MOTOR_LOOP if all(options[key] is None for key in REAL_MOTOR_LOOP) else {}  # all or none
        for key, value in {**loop, **REAL_MOTOR_PRESS}.items():
            if options[key] is None:
                setattr(scenario, key, value)
    if getattr(args, "no_compensation", False):
        scenario.compensation = False
    if getattr(args, "precision", None) is not None:
        scenario.precision_percent, scenario.stop_at_precision = args.precision, True
    apply_model_options(scenario, args)
    scenario.validate(require_object=not hardware)
    return scenario


def _report(result, as_json, wall=True):
    """Prints a trial's result: one JSON object, or one line."""
    from drake_leap.analysis.experiments import summary_line

    print(json.dumps(result) if as_json else summary_line(result, wall), flush=True)


def cmd_simulate(args):
    from drake_leap.trials import simulate

    scenario = _scenario(args)
    meshcat = None
    if args.meshcat or args.html:
        from drake_leap.visualization import start_meshcat

        meshcat = start_meshcat()
        if args.meshcat:
            print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr, flush=True)
    result, _, _ = simulate(scenario, log_path=args.log, meshcat=meshcat, html_path=args.html, realtime=args.meshcat)
    status = _report(result, args.json)
    if args.html:
        print(f"replay saved to {args.html}", file=sys.stderr)
    if args.meshcat and sys.stdin.isatty():
        input(f"the replay stays at {meshcat.web_url()}; press Enter to quit ")
    return status


def cmd_emulate(args):
    from drake_leap.emulator.hand import make_emulated_hand

    faults = args.fault or []
    scenario = _scenario(args, emulated=True)
    config = hardware_config(args)
    scenario.motor = config.motor
    if args.then_reference is not None and not (args.free_space and args.then_reference > 0):  # NaN is refused too
        raise ValueError(f"--then-reference {args.then_reference:g}: a positive stiffness in N/mm, and only with --free-space")
    emulator, physics, schedule = make_emulated_hand(scenario, config, args.lockstep, faults, free_space=args.free_space,
                                                     then_reference_n_per_mm=args.then_reference)
    with emulator:
        print(emulator.port_path, flush=True)
        timing = (f"lock-step, {scenario.rate_hz:g} Hz until a client sets its own" if args.lockstep
                  else f"real time, physics every {emulator.period * 1e3:g} ms")
        print(f"emulating {emulated_hand_words(scenario, config, physics.target, args.free_space, args.then_reference is not None)}, "
              f"{timing}" + "".join(f"; fault {f}" for f in faults) + "; Ctrl-C to stop", file=sys.stderr, flush=True)
        while emulator.failure() is None and not schedule.vanish_requested.wait(0.1):
            pass
        if not schedule.vanish_requested.is_set():
            raise RuntimeError(f"the emulator stopped: {emulator.failure()}")
        emulator.vanish()
        print("the port vanished (the fault injected): the emulator ends", file=sys.stderr, flush=True)


def _fault(text):
    """argparse type: an emulator fault, ``KIND[:ARG]@SECONDS`` (``emulator.fault_schedule``)."""
    from drake_leap.emulator.fault_schedule import parse_fault

    try:
        return parse_fault(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def cmd_run(args):
    from drake_leap.trials import run_on_hand

    config = hardware_config(args)
    scenario = _scenario(args, hardware=True)
    result, _, _ = run_on_hand(scenario, config, log_path=args.log, realtime=not args.no_realtime)
    return _report(result, args.json)


def cmd_table(args):
    from drake_leap.analysis.experiments import run_table, table_text

    rows = run_table(_scenario(args, object_name="mango"))
    if args.json:
        print(json.dumps(rows))
        return
    print(table_text(rows))


def _version():
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"drake-leap {version('drake_leap')} (drake {version('drake')}, Python {sys.version.split()[0]})"
    except PackageNotFoundError:
        return "drake-leap (not installed)"


def _add_overwrite(parser):
    parser.add_argument("--overwrite", action="store_true", help="replace output files that exist")


def check_outputs(args):
    """Refuses, before any work, an output that could not be written (``_check_output``), to replace an
    existing one without ``--overwrite``, or to write an output over an input or over another output
    (``s.yaml`` as both scenario and log)."""
    inputs = {key: getattr(args, key) for key in getattr(args, "inputs", ()) if getattr(args, key, None)}
    outputs = {key: getattr(args, key) for key in getattr(args, "outputs", ()) if getattr(args, key, None) is not None}
    seen = {os.path.realpath(path): f"--{key}" for key, path in inputs.items()}
    for key, path in outputs.items():
        option = "-o" if key in ("output", "calibration_output") else f"--{key}"  # calibrate's -o has its own name
        real = os.path.realpath(path)
        if path and real in seen:
            raise ValueError(f"{option} {path} is also {seen[real]}: refusing to write over it")
        seen[real] = option
        _check_output(path, option, IMAGE_SUFFIXES if key == "output" else None)
        if os.path.exists(path) and not args.overwrite:
            raise ValueError(f"{option} {path} exists: give --overwrite to replace it")


def _make_parser():
    from drake_leap.cli_sweep import add_sweep_commands
    from drake_leap.scenario import Scenario, hardware_scenario

    parser = _Parser(prog="drake-leap", description="Sensorless stiffness perception on a LEAP finger (Drake).")
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("simulate", help="one simulated squeeze and estimate")
    _add_scenario_options(p, Scenario())
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--log", help="write the time series to this CSV file")
    p.add_argument("--meshcat", action="store_true", help="show the run live in Meshcat (localhost), in real time")
    p.add_argument("--html", help="save a self-contained Meshcat replay of the run to this HTML file")
    _add_overwrite(p)
    p.set_defaults(func=cmd_simulate, outputs=("log", "html"), inputs=("scenario",))
    p = sub.add_parser("emulate", help="an emulated hand (XL330 chain on a pseudo-terminal) holding an object")
    _add_object_options(p)
    p.add_argument("--scenario", help="scenario YAML: the object, contact pose, hand orientation, plant step")
    p.add_argument("--rate", type=float, help=f"the emulated hand's tick rate, Hz, until a client sets its own between runs (default {Scenario().rate_hz:g})")
    p.add_argument("--config", help="hardware YAML (keys of drake_leap.hardware.HardwareConfig): IDs, signs, limits")
    p.add_argument("--lockstep", action="store_true", help="advance one control tick per goal-current write (deterministic)")
    add_motor_options(p, hand_only=True)
    p.add_argument("--free-space", action="store_true", help="the hand holds nothing, the thumb out of the way (to calibrate)")
    p.add_argument("--then-reference", type=float, metavar="K", help="with --free-space: after the first two runs (the sweeps, the free-space press), "
                   "hold a reference object of K N/mm (for calibrate --port --reference-stiffness K)")
    p.add_argument("--fault", type=_fault, action="append", metavar="KIND[:ARG]@SECONDS",
                   help="inject a fault that many seconds into a run (repeatable): drop:N, corrupt:N (the next N "
                        "replies lost or with a bad CRC), silent:ID, overload:ID (a motor), vanish (the port)")
    p.set_defaults(func=cmd_emulate, inputs=("scenario", "config"))
    p = sub.add_parser("run", help="the squeeze and estimate on a LEAP hand through Dynamixel motors")
    _add_scenario_options(p, hardware_scenario())
    p.add_argument("--config", help="hardware YAML (keys of drake_leap.hardware.HardwareConfig)")
    p.add_argument("--port", help="serial port of the Dynamixel bus (overrides the config's)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--log", help="write the time series to this CSV file")
    p.add_argument("--no-realtime", action="store_true", help="do not pace at wall-clock speed (lock-step emulator only)")
    _add_overwrite(p)
    p.set_defaults(func=cmd_run, outputs=("log",), inputs=("scenario", "config", "calibration"))
    add_calibrate_parser(sub, _add_scenario_options, _add_overwrite)
    p = sub.add_parser("table", help="all six objects of the paper, beside its Table II simulation column")
    _add_scenario_options(p, Scenario(), with_object=False)
    p.add_argument("--json", action="store_true", help="print a JSON list")
    p.set_defaults(func=cmd_table, inputs=("scenario",))
    add_models_parser(sub, lambda p, **kw: _add_scenario_options(p, Scenario(), **kw), lambda args: _scenario(args, object_name="mango"))
    add_log_commands(sub, add_model_options, _add_overwrite)
    add_sweep_commands(sub, _add_overwrite)
    add_bench_parser(sub, _repeats, MAX_REPEATS)
    return parser


def _fail(status, message):
    sys.stderr.write(f"drake-leap: {message}\n")
    return status


def main(argv=None):
    """The command; returns its exit status. Every failure is one line on stderr, never a traceback."""
    from drake_leap.signals import Terminated, stop_on_signals

    args = None
    try:
        with stop_on_signals():  # SIGTERM and SIGHUP end a run as Ctrl-C does: torque off, log kept
            args = _make_parser().parse_args(argv)
            check_outputs(args)
            status = args.func(args) or 0
            sys.stdout.flush()
            return status
    except SystemExit as e:  # argparse: --help, --version, bad arguments (already said in one line)
        return e.code if isinstance(e.code, int) else 1
    except BrokenPipeError:
        # The reader went away (``| head``): say nothing more and exit as a tool killed by SIGPIPE.
        _silence_stdout()
        return 141
    except (ValueError, RuntimeError, OSError) as e:
        # ValueError: the checks of the input. RuntimeError: Drake's own failures, and a run that
        # stopped early (trials.RunStopped), whose summary of what it recorded comes first.
        # OSError: files and ports.
        summary = getattr(e, "summary", None)
        if summary is not None and args is not None:
            from drake_leap.analysis.experiments import summary_line

            print(json.dumps(summary) if getattr(args, "json", False) else summary_line(summary), flush=True)
        return _fail(1, f"{'stopped' if summary is not None else 'error'}: {_first_line(e)}")
    except Terminated as e:
        return _fail(e.exit_status, "interrupted" if e.signum == 2 else f"terminated by {e}")
    except KeyboardInterrupt:
        return _fail(130, "interrupted")
    except Exception as e:  # the net under every specific message: still one line, never a traceback
        return _fail(1, f"error: unexpected {type(e).__name__}: {_first_line(e)} (a bug; please report it)")


def _first_line(error):
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def _silence_stdout():
    """Points stdout at /dev/null, so that Python's flush at exit does not fail on the closed pipe."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


if __name__ == "__main__":
    sys.exit(main())
