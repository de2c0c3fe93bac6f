"""``drake-leap calibrate``: the finger identifies its own torque reading and friction in free space
(simulated, or the hand on --port), then presses a reference object if given."""

from drake_leap.cli.options import add_overwrite, add_scenario_options, hardware_config, scenario_from_args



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
    from drake_leap.calibration.routine import calibrate, report
    from drake_leap.calibration.file import save_calibration

    config = hardware_config(args) if args.port or args.config else None
    scenario = scenario_from_args(args, hardware=config is not None)
    calibration, data, hand_seconds = calibrate(scenario, config=config, reference_stiffness_n_per_mm=args.reference_stiffness,
                                                reference_object=args.reference_object,
                                                before_reference=reference_prompt(config), settings=sweep_settings(args),
                                                reference_tolerance_percent=args.reference_tolerance)
    print(report(calibration), flush=True)  # first: what the hand time found is never lost to a failed save
    try:
        save_calibration(calibration, args.calibration_output)
    except OSError as e:
        import tempfile

        with tempfile.NamedTemporaryFile("w", suffix=".yaml", prefix="calibration-", delete=False) as spare:
            pass
        save_calibration(calibration, spare.name)
        raise OSError(f"-o {args.calibration_output} could not be written ({e.strerror or e}): the calibration is "
                      f"saved in {spare.name} instead") from None
    print(f"{hand_seconds:.1f} s of hand time; written to {args.calibration_output}")
    if args.plot:
        from drake_leap.analysis.plots import plot_calibration

        plot_calibration(data, calibration, scenario).savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")


def sweep_settings(args):
    """The calibration's sweeps, ``--sweeps`` seconds long and at ``--sweeps-rate`` Hz if given."""
    from drake_leap.calibration.sweeps import SweepSettings

    given = {"duration": args.sweeps, "rate_hz": args.sweeps_rate}
    return SweepSettings(**{k: v for k, v in given.items() if v is not None})


def add_calibrate_parser(sub):
    """The ``calibrate`` subcommand (with the scenario's and the overwrite options of the others)."""
    p = sub.add_parser("calibrate", help="identify the finger's friction and torque reading in free space")
    from drake_leap.scenario import Scenario

    add_scenario_options(p, Scenario(), with_object=False, kind="calibrate")
    p.add_argument("--config", help="hardware YAML (keys of drake_leap.hardware.HardwareConfig)")
    p.add_argument("--port", help="calibrate the hand on this serial port (default: the simulated --hand)")
    p.add_argument("-o", "--output", dest="calibration_output", required=True, help="calibration YAML to write")
    p.add_argument("--reference-stiffness", type=float, help="then press an object of this known stiffness, N/mm")
    p.add_argument("--reference-object", help="simulation: press this Table I object as the reference")
    p.add_argument("--reference-tolerance", type=float, default=0.0, metavar="P",
                   help="how well the reference's stiffness is known, ± %% of it (a bound; default 0): every later interval takes it")
    p.add_argument("--plot", help="draw measured torque against the fitted model to this image")
    from drake_leap.calibration.sweeps import SweepSettings

    p.add_argument("--sweeps", type=float, metavar="SECONDS", help=f"time of the free-space sweeps, s (default "
                   f"{SweepSettings().duration:g}): longer identifies the gains better (README, Real motors)")
    p.add_argument("--sweeps-rate", type=float, metavar="HZ", help=f"control rate of the sweeps, Hz (default "
                   f"{SweepSettings().rate_hz:g}): more readings identify the gains better; lower it for a bus that "
                   "cannot keep up")
    add_overwrite(p)
    p.set_defaults(func=cmd_calibrate, outputs=("calibration_output", "plot"), inputs=("scenario", "config"))
