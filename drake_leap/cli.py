"""drake-leap: simulate the squeeze, reproduce the paper's Table II, benchmark.

    drake-leap simulate --object mango [--depth 5 --duration 4 --forgetting 0.5 --rate 50] [--json] [--log run.csv]
    drake-leap simulate --stiffness 0.05
    drake-leap table [--json]
    drake-leap bench [--json]

Shorten a run for tests with the scenario's own options (``--duration 0.5 --hold 0``), not a test mode.
"""

import argparse
import json
import statistics
import subprocess
import sys
import time

# The package (and pydrake) is imported inside main(), so that even a Ctrl-C during start-up ends in
# one line rather than a traceback.


class _Parser(argparse.ArgumentParser):
    """Bad arguments end in one line on stderr and exit status 2, not a usage dump."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _add_scenario_options(parser, with_object=True):
    from drake_leap.systems.spring_object import OBJECTS

    if with_object:
        group = parser.add_mutually_exclusive_group()
        group.add_argument("--object", help=f"Table I object: {', '.join(OBJECTS)} (default mango)")
        group.add_argument("--stiffness", type=float, help="a custom object's stiffness, N/mm")
        parser.add_argument("--diameter", type=float, help="a custom object's diameter, mm (default 50)")
    parser.add_argument("--scenario", help="scenario YAML (keys of drake_leap.scenario.Scenario); options override it")
    parser.add_argument("--depth", type=float, help="commanded deformation, mm (default 5)")
    parser.add_argument("--duration", type=float, help="time of the cubic press, s (default 4)")
    parser.add_argument("--hold", type=float, help="hold after the press, s (default 1)")
    parser.add_argument("--forgetting", type=float, help="RLS forgetting factor in (0, 1] (default 0.5)")
    parser.add_argument("--rate", type=float, help="control and estimation rate, Hz (default 50)")
    parser.add_argument("--observer-gain", type=float, help="momentum observer gain K_O, 1/s (default half the rate: 25 at 50 Hz)")
    parser.add_argument("--kp", type=float, help="controller position gain, 1/s^2 (default 900)")
    parser.add_argument("--kd", type=float, help="controller velocity gain, 1/s (default 60)")
    parser.add_argument("--no-compensation", action="store_true", help="do not feed the observed torque back (eq. 9)")
    parser.add_argument("--precision", type=float,
                        help="end the press as soon as the 95 %% interval's half-width is within this, %% of the estimate")
    _add_hand_options(parser)
    parser.add_argument("--protocol", choices=("press", "press_release"), help="press_release (default on real motors): "
                        "press, hold, release half way, hold")
    parser.add_argument("--method", choices=("project", "paper"), help="paper: press only, λ 0.5, no calibration")
    parser.add_argument("--calibration", help="calibration YAML (drake-leap calibrate) for the observer")


def _add_hand_options(parser):
    parser.add_argument("--hand", choices=("ideal", "realistic"), help="simulated hand (default ideal)")
    parser.add_argument("--seed", type=int, help="which realistic hand (default 0)")
    parser.add_argument("--motor", choices=("xl330", "xc330"), help="motor type: xl330 (LEAP Lite; default) or xc330 (full LEAP)")


def _scenario(args, object_name=None, hardware=False):
    from drake_leap.scenario import Scenario, hardware_scenario, load_scenario

    defaults = hardware_scenario() if hardware else Scenario()
    scenario = load_scenario(args.scenario, defaults) if getattr(args, "scenario", None) else defaults
    options = {
        "depth_mm": args.depth, "duration_s": args.duration, "hold_s": args.hold, "forgetting": args.forgetting,
        "rate_hz": args.rate, "observer_gain": args.observer_gain, "kp": args.kp, "kd": args.kd,
        "hand": args.hand, "seed": args.seed, "motor": args.motor, "protocol": args.protocol, "method": args.method,
        "calibration": args.calibration,
    }
    if object_name is not None:
        options["object"], scenario.stiffness_n_per_mm, scenario.diameter_mm = object_name, None, None
    elif getattr(args, "stiffness", None) is not None:
        options["stiffness_n_per_mm"] = args.stiffness
    elif getattr(args, "object", None) is not None:
        options["object"], scenario.stiffness_n_per_mm = args.object, None
    if getattr(args, "diameter", None) is not None:
        options["diameter_mm"] = args.diameter
    for key, value in options.items():
        if value is not None:
            setattr(scenario, key, value)
    if args.no_compensation:
        scenario.compensation = False
    if getattr(args, "precision", None) is not None:
        scenario.precision_percent, scenario.stop_at_precision = args.precision, True
    scenario.validate(require_object=not hardware)
    return scenario


def _fmt(value, spec):
    from drake_leap.analysis.experiments import fmt

    return fmt(value, spec)


def _estimate_words(r):
    """The estimate as its status allows: a number with its interval only when converged."""
    low, high = r["stiffness_interval_n_per_mm"]
    k, interval = r["estimated_stiffness_n_per_mm"], f"95 % interval [{low:.5f}, {high:.5f}]"
    status = r["status"]
    if status == "converged":
        return f"K = {k:.5f} N/mm ({interval}, converged within {r['precision_percent']:g} %)"
    if status == "stiffer_than_measurable":
        return (f"stiffer than measurable: K ≥ {r['stiffness_lower_bound_n_per_mm']:.5f} N/mm "
                f"(the press force came first, at {r['known_at_deformation_mm']:.3f} mm)")
    if status == "stopped":
        return f"STOPPED ({r['stop_reason']}); last estimate {k:.5f} N/mm, not converged"
    return f"not converged: K ≈ {k:.5f} N/mm, {interval}, wider than {r['precision_percent']:g} %"


def _summary_line(r, wall=True):
    """One line: the estimate in the words of its status, against the truth where it is known."""
    parts = [_estimate_words(r)]
    if r["press_end"] != "depth":
        parts.append(f"press ended at the {r['press_end'].replace('_', ' ')}: {r['known_at_deformation_mm']:.2f} mm, "
                     f"{r['known_at_force_n']:.3f} N")
    if r["true_stiffness_n_per_mm"] is not None:
        numbered = r["status"] in ("converged", "not_converged")
        parts.append(f"true {r['true_stiffness_n_per_mm']:g}" + (f", error {r['error_percent']:+.3f} %" if numbered else ""))
        parts.append(f"settled within 2 % {_fmt(r['settle_time_s'], '.2f')} s after contact, at "
                     f"{_fmt(r['settle_deformation_mm'], '.2f')} mm" if r["settle_time_s"] is not None
                     else "never settled within 2 %")
    parts.append(f"max deformation {r['max_deformation_mm']:.2f} mm")
    if wall:
        parts.append(f"{r['wall_time_s']:.2f} s wall")
    return f"{r['object'] or 'unknown object'}: " + "; ".join(parts)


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
    print(json.dumps(result) if args.json else _summary_line(result), flush=True)
    if args.html:
        print(f"replay saved to {args.html}", file=sys.stderr)
    if args.meshcat and sys.stdin.isatty():
        input(f"the replay stays at {meshcat.web_url()}; press Enter to quit ")


def _hardware_config(args):
    from drake_leap.hardware import HardwareConfig, load_hardware_config

    from drake_leap.systems.hands import MOTOR_TYPES

    config = load_hardware_config(args.config) if args.config else HardwareConfig()
    if getattr(args, "port", None):
        config.port = args.port
    if getattr(args, "motor", None):
        config.motor = args.motor
        if not args.config:  # the motor type's nominal constant, unless a config gives one
            config.torque_constant_nm_per_a = MOTOR_TYPES[args.motor].torque_constant
    config.validate()
    return config


def cmd_emulate(args):
    import time as _time

    from drake_leap.emulator import MotorChainEmulator
    from drake_leap.emulator.hand import FingerPhysics

    config = _hardware_config(args)
    scenario = _scenario(args)
    scenario.motor = config.motor
    # Lock-step: one control period per goal-current write. Real time: the motors' physics follows
    # the wall clock at the plant's step, whatever the client's rate.
    step = scenario.period if args.lockstep else scenario.plant_time_step_s
    physics = FingerPhysics(scenario, config, step, free_space=args.free_space)
    emulator = MotorChainEmulator(list(config.pressing_ids) + list(config.held_ids), physics=physics,
                                  lockstep=args.lockstep, period=step)
    physics.initialize(emulator.motors)
    with emulator:
        print(emulator.port_path, flush=True)
        timing = (f"lock-step, {scenario.rate_hz:g} Hz (run at the same --rate)" if args.lockstep
                  else f"real time, physics every {step * 1e3:g} ms")
        holding = "nothing (free space)" if args.free_space else \
            f"{physics.target.name} ({physics.target.stiffness_n_per_mm:g} N/mm)"
        print(f"emulating a {scenario.hand} LEAP hand of {config.motor_name} motors holding {holding}, "
              f"{timing}; Ctrl-C to stop", file=sys.stderr, flush=True)
        while emulator.failure() is None:
            _time.sleep(0.1)
        raise RuntimeError(f"the emulator stopped: {emulator.failure()}")


def cmd_run(args):
    from drake_leap.trials import run_on_hand

    config = _hardware_config(args)
    scenario = _scenario(args, hardware=True)
    result, _, _ = run_on_hand(scenario, config, log_path=args.log, realtime=not args.no_realtime)
    print(json.dumps(result) if args.json else _summary_line(result), flush=True)


def cmd_table(args):
    from drake_leap.analysis.experiments import run_table, table_text

    rows = run_table(_scenario(args, object_name="mango"))
    if args.json:
        print(json.dumps(rows))
        return
    print(table_text(rows))


def cmd_estimate(args):
    from drake_leap.analysis.offline import estimate
    from drake_leap.runlog import read_log

    result, _ = estimate(read_log(args.log), forgetting=args.forgetting, observer_gain=args.observer_gain,
                         calibration=args.calibration)
    if args.json:
        print(json.dumps(result))
        return
    print(_summary_line(result, wall=False))
    fit = result["offline_fit_n_per_mm"]
    print(f"offline linear fit of observed force on deformation: {_fmt(fit, '.5f')} N/mm "
          f"(intercept {_fmt(result['offline_fit_intercept_n'], '+.4f')} N)"
          + ("" if result["true_force_fit_n_per_mm"] is None else f"; of the true force: {result['true_force_fit_n_per_mm']:.5f} N/mm"))
    print(f"online estimate in the log: {result['logged_estimate_n_per_mm']:.5f} N/mm "
          f"(largest relative difference from this replay {result['max_relative_difference_from_logged']:.1e}, "
          f"of its interval {result['max_interval_difference_from_logged']:.1e})")


def cmd_plot(args):
    from drake_leap.analysis.plots import plot_run
    from drake_leap.runlog import read_log

    plot_run(read_log(args.log)).savefig(args.output, dpi=120)
    print(f"wrote {args.output}")


def cmd_bench(args):
    if args.realistic:
        from drake_leap.analysis.experiments import realistic_grid, realistic_grid_text

        result = realistic_grid(seeds=range(1, args.seeds + 1), progress=sys.stderr)
        print(json.dumps(result) if args.json else realistic_grid_text(result))
        return
    from drake_leap.bench import control_tick_cost, hardware_loop, realtime_pairs, trial_real_time_factor

    if args.realtime_pairs:
        result = realtime_pairs(args.realtime_pairs, busy=not args.idle)
        print(json.dumps(result) if args.json else
              "{pairs} real-time emulate + run pairs{busy}: ".format(
                  pairs=result["pairs"], busy=", one core kept busy" if result["busy_core"] else "")
              + ", ".join(f"{n} {k.replace('_', ' ')}" for k, n in result["counts"].items()))
        return
    repeats = args.repeats
    rtf = trial_real_time_factor(repeats)
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "drake_leap", "table", "--json"], check=True, stdout=subprocess.DEVNULL)
        walls.append(time.perf_counter() - start)
    tick = control_tick_cost()
    loop = hardware_loop(seconds=2.0, rate_hz=200.0)
    result = {
        "trial_real_time_factor": rtf["median"],
        "trial_wall_time_s": rtf["wall_median_s"],
        "table_wall_time_s": statistics.median(walls),
        "control_tick_cost_us": tick,
        "hardware_loop": loop,
        "repeats": repeats,
    }
    if args.json:
        print(json.dumps(result))
        return
    print(f"one 5 s trial (mango): {rtf['median']:.1f}x real time (median wall {rtf['wall_median_s']:.3f} s of {repeats})")
    print(f"whole table, imports included: {statistics.median(walls):.2f} s (median of {repeats})")
    print("per control tick: controller {controller:.0f} us + observer {observer:.0f} us + RLS {estimator:.0f} us "
          "= {total:.0f} us (medians)".format(**tick))
    print("hardware path against the lock-step emulator (SDK sync read + sync write over a pty), unpaced: "
          "{loop_rate_hz:.0f} ticks/s; per tick {tick_us:.0f} us = bus {bus_us:.0f} us + project {compute_us:.0f} us "
          "(medians of {ticks})".format(**loop))


def _add_overwrite(parser):
    parser.add_argument("--overwrite", action="store_true", help="replace output files that exist")


def check_outputs(args):
    """Refuses, before any work, to replace an existing output without ``--overwrite``, or to write an
    output over an input or over another output (``s.yaml`` as both scenario and log)."""
    import os

    inputs = {key: getattr(args, key) for key in getattr(args, "inputs", ()) if getattr(args, key, None)}
    outputs = {key: getattr(args, key) for key in getattr(args, "outputs", ()) if getattr(args, key, None)}
    seen = {os.path.realpath(path): f"--{key}" for key, path in inputs.items()}
    for key, path in outputs.items():
        real, option = os.path.realpath(path), "-o" if key == "output" else f"--{key}"
        if real in seen:
            raise ValueError(f"{option} {path} is also {seen[real]}: refusing to write over it")
        seen[real] = option
        if os.path.exists(path) and not args.overwrite:
            raise ValueError(f"{option} {path} exists: give --overwrite to replace it")


def _make_parser():
    parser = _Parser(prog="drake-leap", description="Sensorless stiffness perception on a LEAP finger (Drake).")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("simulate", help="one simulated squeeze and estimate")
    _add_scenario_options(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--log", help="write the time series to this CSV file")
    p.add_argument("--meshcat", action="store_true", help="show the run live in Meshcat (localhost), in real time")
    p.add_argument("--html", help="save a self-contained Meshcat replay of the run to this HTML file")
    _add_overwrite(p)
    p.set_defaults(func=cmd_simulate, outputs=("log", "html"), inputs=("scenario",))
    p = sub.add_parser("emulate", help="an emulated hand (XL330 chain on a pseudo-terminal) holding an object")
    _add_scenario_options(p)
    p.add_argument("--config", help="hardware YAML (keys of drake_leap.hardware.HardwareConfig): IDs, signs, limits")
    p.add_argument("--lockstep", action="store_true", help="advance one control tick per goal-current write (deterministic)")
    p.add_argument("--free-space", action="store_true", help="the hand holds nothing, the thumb out of the way (to calibrate)")
    p.set_defaults(func=cmd_emulate, inputs=("scenario", "config"))
    p = sub.add_parser("run", help="the squeeze and estimate on a LEAP hand through Dynamixel motors")
    _add_scenario_options(p)
    p.add_argument("--config", help="hardware YAML (keys of drake_leap.hardware.HardwareConfig)")
    p.add_argument("--port", help="serial port of the Dynamixel bus (overrides the config's)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--log", help="write the time series to this CSV file")
    p.add_argument("--no-realtime", action="store_true", help="do not pace at wall-clock speed (lock-step emulator only)")
    _add_overwrite(p)
    p.set_defaults(func=cmd_run, outputs=("log",), inputs=("scenario", "config", "calibration"))
    from drake_leap.cli_calibrate import add_calibrate_parser

    add_calibrate_parser(sub, _add_scenario_options, _add_overwrite)
    p = sub.add_parser("table", help="all six objects of the paper, beside its Table II simulation column")
    _add_scenario_options(p, with_object=False)
    p.add_argument("--json", action="store_true", help="print a JSON list")
    p.set_defaults(func=cmd_table, inputs=("scenario",))
    p = sub.add_parser("estimate", help="re-run the observer and RLS offline on a run log")
    p.add_argument("log", help="a CSV run log (simulate --log, run --log)")
    p.add_argument("--forgetting", type=float, help="RLS forgetting factor in (0, 1] (default: the log's)")
    p.add_argument("--observer-gain", type=float, help="observer gain K_O, 1/s (default: the log's)")
    p.add_argument("--calibration", help="calibration YAML for the observer (default: the log's)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_estimate, inputs=("log",))
    p = sub.add_parser("plot", help="deformation, force and stiffness estimate against time, from a run log")
    p.add_argument("log", help="a CSV run log")
    p.add_argument("-o", "--output", required=True, help="image file to write (.png, .pdf, .svg)")
    _add_overwrite(p)
    p.set_defaults(func=cmd_plot, outputs=("output",), inputs=("log",))
    p = sub.add_parser("bench", help="real-time factor, table wall time, cost per control tick")
    p.add_argument("--json", action="store_true")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--realistic", action="store_true", help="instead: the realistic-hand grid (objects x seeds), "
                   "calibrated, free-space only and the paper's method")
    p.add_argument("--seeds", type=int, default=20, help="with --realistic: seeds 1..N (default 20)")
    p.add_argument("--realtime-pairs", type=int, metavar="N",
                   help="instead: N real-time emulate + run pairs, one core kept busy; their outcomes")
    p.add_argument("--idle", action="store_true", help="with --realtime-pairs: no busy core")
    p.set_defaults(func=cmd_bench)
    return parser


def _fail(status, message):
    sys.stderr.write(f"drake-leap: {message}\n")
    return status


def main(argv=None):
    from drake_leap.signals import Terminated, stop_on_signals

    args = None
    try:
        with stop_on_signals():  # SIGTERM and SIGHUP end a run as Ctrl-C does: torque off, log kept
            args = _make_parser().parse_args(argv)
            check_outputs(args)
            args.func(args)
    except (ValueError, RuntimeError, OSError) as e:
        # RuntimeError: Drake's own failures (a solver that did not converge, a bad YAML key), and a
        # run that stopped early (trials.RunStopped), whose summary of what it recorded comes first.
        if getattr(e, "summary", None) is not None and args is not None:
            print(json.dumps(e.summary) if getattr(args, "json", False) else _summary_line(e.summary), flush=True)
        return _fail(1, f"{'stopped' if getattr(e, 'summary', None) is not None else 'error'}: "
                        f"{str(e).splitlines()[0] if str(e) else type(e).__name__}")
    except Terminated as e:
        return _fail(e.exit_status, "interrupted" if e.signum == 2 else f"terminated by {e}")
    except KeyboardInterrupt:
        return _fail(130, "interrupted")
    return 0


if __name__ == "__main__":
    sys.exit(main())
