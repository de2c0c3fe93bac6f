"""The command line's parts for real motors (beside cli.py, which stays readable): the hand and
method options and ``drake-leap calibrate`` (``bench --realistic`` is in cli_bench). Nothing of the
package or pydrake is imported at module level: cli.py imports this before anything heavy."""



def add_motor_options(parser, hand_only=False):
    """--hand, --seed, --motor and (unless ``hand_only``: the emulator) --protocol, --method, --calibration."""
    parser.add_argument("--hand", choices=("ideal", "realistic"), help="simulated hand (default ideal)")
    parser.add_argument("--seed", type=int, help="which realistic hand (default 0)")
    parser.add_argument("--motor", choices=("xl330", "xc330"), help="motor type: xl330 (LEAP Lite; default) or xc330 (full LEAP)")
    if hand_only:
        return
    parser.add_argument("--protocol", choices=("press", "press_release"), help="press_release (default on real motors): "
                        "press, hold, release half way, hold")
    parser.add_argument("--cycles", type=int, help="press_release's cycles (default 2): each after the first presses "
                        "back to depth, holds, releases half way again and holds")
    parser.add_argument("--method", choices=("project", "paper"), help="paper: press only, λ 0.5, no calibration")
    parser.add_argument("--calibration", help="calibration YAML (drake-leap calibrate) for the observer")


def hardware_config(args):
    """The hardware config of --config (or the defaults), with --port and --motor applied, validated."""
    from drake_leap.hardware import HardwareConfig, load_hardware_config

    config = load_hardware_config(args.config) if args.config is not None else HardwareConfig()
    port = getattr(args, "port", None)
    if port is not None:
        if not port.strip():
            raise ValueError("--port: the port name is empty")
        config.port = port
    apply_motor(config, args)
    config.validate()
    return config


def apply_motor(config, args):
    """--motor on a hardware config: its type and, unless a config file gives one, its nominal constant."""
    motor = getattr(args, "motor", None)
    if motor is not None:
        from drake_leap.systems.hands import MOTOR_TYPES

        config.motor = motor
        if args.config is None:
            config.torque_constant_nm_per_a = MOTOR_TYPES[motor].torque_constant


def emulated_hand_words(scenario, config, target, free_space, reference=False):
    """What ``emulate`` says it emulates."""
    holding = f"{target.name} ({target.stiffness_n_per_mm:g} N/mm)"
    if free_space:
        holding = "nothing (free space)" + (f", then a reference: {holding}" if reference else "")
    return f"a {scenario.hand} LEAP hand of {config.motor_name} motors holding {holding}"


def reference_prompt(config):
    """What ``calibrate`` calls before the reference press: on a hand, wait (torque off) until the
    object is placed; None in simulation and on the emulator (``emulate --then-reference`` places it)."""
    if config is None or str(config.port).startswith("/dev/pts/"):
        return None

    def ask():
        try:
            input("the finger is done in free space (torque off): put the reference object between the thumb and the "
                  "finger, in contact, then press Enter ")
        except EOFError:
            raise ValueError("the reference press needs the object placed: run calibrate --port from a terminal, "
                             "or without --reference-stiffness") from None

    return ask


def cmd_calibrate(args):
    """Calibrates the simulated hand (or the one on --port), writes the YAML, reports."""
    from drake_leap.calibration import calibrate, report
    from drake_leap.calibration_file import save_calibration
    from drake_leap.cli import _scenario

    config = hardware_config(args) if args.port or args.config else None
    scenario = _scenario(args, hardware=config is not None)
    calibration, data, hand_seconds = calibrate(scenario, config=config, reference_stiffness_n_per_mm=args.reference_stiffness,
                                                reference_object=args.reference_object,
                                                before_reference=reference_prompt(config), settings=sweep_settings(args))
    save_calibration(calibration, args.calibration_output)
    print(report(calibration))
    print(f"{hand_seconds:.1f} s of hand time; written to {args.calibration_output}")
    if args.plot:
        from drake_leap.analysis.plots import plot_calibration

        plot_calibration(data, calibration, scenario).savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")


def sweep_settings(args):
    """The calibration's sweeps, ``--sweeps`` seconds long and at ``--sweeps-rate`` Hz if given."""
    from drake_leap.calibration_sweeps import SweepSettings

    given = {"duration": args.sweeps, "rate_hz": args.sweeps_rate}
    return SweepSettings(**{k: v for k, v in given.items() if v is not None})


def add_calibrate_parser(sub, add_scenario_options, add_overwrite):
    """The ``calibrate`` subcommand (with the scenario's and the overwrite options of the others)."""
    p = sub.add_parser("calibrate", help="identify the finger's friction and torque reading in free space")
    from drake_leap.scenario import Scenario

    add_scenario_options(p, Scenario(), with_object=False)
    p.add_argument("--config", help="hardware YAML (keys of drake_leap.hardware.HardwareConfig)")
    p.add_argument("--port", help="calibrate the hand on this serial port (default: the simulated --hand)")
    p.add_argument("-o", "--output", dest="calibration_output", required=True, help="calibration YAML to write")
    p.add_argument("--reference-stiffness", type=float, help="then press an object of this known stiffness, N/mm")
    p.add_argument("--reference-object", help="simulation: press this Table I object as the reference")
    p.add_argument("--plot", help="draw measured torque against the fitted model to this image")
    from drake_leap.calibration_sweeps import SweepSettings

    p.add_argument("--sweeps", type=float, metavar="SECONDS", help=f"time of the free-space sweeps, s (default "
                   f"{SweepSettings().duration:g}): longer identifies the gains better (README, Real motors)")
    p.add_argument("--sweeps-rate", type=float, metavar="HZ", help=f"control rate of the sweeps, Hz (default "
                   f"{SweepSettings().rate_hz:g}): more readings identify the gains better; lower it for a bus that "
                   "cannot keep up")
    add_overwrite(p)
    p.set_defaults(func=cmd_calibrate, outputs=("calibration_output", "plot"), inputs=("scenario", "config"))
