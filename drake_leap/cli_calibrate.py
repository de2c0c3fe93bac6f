"""``drake-leap calibrate``: the command over ``calibration.calibrate`` (its own module: cli.py stays
readable)."""


def cmd_calibrate(args):
    """Calibrates the simulated hand (or the one on --port), writes the YAML, reports."""
    from drake_leap.calibration import calibrate, report
    from drake_leap.calibration_file import save_calibration
    from drake_leap.cli import _hardware_config, _scenario

    config = _hardware_config(args) if args.port or args.config else None
    scenario = _scenario(args, hardware=config is not None)
    calibration, data, hand_seconds = calibrate(scenario, config=config, reference_stiffness_n_per_mm=args.reference_stiffness,
                                                reference_object=args.reference_object)
    save_calibration(calibration, args.output)
    print(report(calibration))
    print(f"{hand_seconds:.1f} s of hand time; written to {args.output}")
    if args.plot:
        from drake_leap.analysis.plots import plot_calibration

        plot_calibration(data, calibration, scenario).savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")


def add_calibrate_parser(sub, add_scenario_options, add_overwrite):
    """The ``calibrate`` subcommand (with the scenario's and the overwrite options of the others)."""
    p = sub.add_parser("calibrate", help="identify the finger's friction and torque reading in free space")
    add_scenario_options(p, with_object=False)
    p.add_argument("--config", help="hardware YAML (keys of drake_leap.hardware.HardwareConfig)")
    p.add_argument("--port", help="calibrate the hand on this serial port (default: the simulated --hand)")
    p.add_argument("-o", "--output", required=True, help="calibration YAML to write")
    p.add_argument("--reference-stiffness", type=float, help="then press an object of this known stiffness, N/mm")
    p.add_argument("--reference-object", help="simulation: press this Table I object as the reference")
    p.add_argument("--plot", help="draw measured torque against the fitted model to this image")
    add_overwrite(p)
    p.set_defaults(func=cmd_calibrate, outputs=("output", "plot"), inputs=("scenario", "config"))
