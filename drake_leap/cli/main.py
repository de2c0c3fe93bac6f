"""drake-leap: the command line. Each command is a module of this folder; ``options`` holds what they share.

    drake-leap simulate --object mango [--json] [--log run.csv]
    drake-leap table [--json]
    drake-leap calibrate --hand realistic --seed 3 --reference-stiffness 0.05 -o cal.yaml
    drake-leap emulate --object tomato; drake-leap run --port /dev/pts/N
    drake-leap sweep SPEC.yaml -o results.parquet; drake-leap report results.parquet -o report/
    drake-leap bench [--json]

Shorten a run for tests with the scenario's own options (``--duration 0.5 --hold 0``), not a test mode.
"""

import os
import sys

from drake_leap.cli.bench import add_bench_parser
from drake_leap.cli.calibrate import add_calibrate_parser
from drake_leap.cli.check import add_check_parser
from drake_leap.cli.emulate import add_emulate_parser
from drake_leap.cli.logs import add_log_commands
from drake_leap.cli.models import add_models_parser
from drake_leap.cli.options import MAX_REPEATS, Parser, check_outputs, repeats, to_json
from drake_leap.cli.run import add_run_parser
from drake_leap.cli.simulate import add_simulate_parsers
from drake_leap.cli.sweep import add_sweep_commands



def _version():
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"drake-leap {version('drake_leap')} (drake {version('drake')}, Python {sys.version.split()[0]})"
    except PackageNotFoundError:
        return "drake-leap (not installed)"


def make_parser():
    parser = Parser(prog="drake-leap", description="Sensorless stiffness perception on a LEAP finger (Drake).")
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    add_simulate_parsers(sub)
    add_emulate_parser(sub)
    add_run_parser(sub)
    add_calibrate_parser(sub)
    add_check_parser(sub)
    add_models_parser(sub)
    add_log_commands(sub)
    add_sweep_commands(sub)
    add_bench_parser(sub, repeats, MAX_REPEATS)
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
            args = make_parser().parse_args(argv)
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

            print(to_json(summary) if getattr(args, "json", False) else summary_line(summary), flush=True)
        stopped = False
        if summary is not None:  # a run ended: a stop of its own (RunStopped), or a fault with what it recorded
            from drake_leap.trials import RunStopped

            stopped = isinstance(e, RunStopped)
        return _fail(1, f"{'stopped' if stopped else 'error'}: {_first_line(e)}")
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
