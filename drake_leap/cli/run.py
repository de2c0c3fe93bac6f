"""``drake-leap run``: the press and estimate on a LEAP hand, through the Dynamixel motors."""

from drake_leap.cli.options import add_overwrite, add_scenario_options, hardware_config, report_result, scenario_from_args



def cmd_run(args):
    from drake_leap.trials import run_on_hand

    config = hardware_config(args)
    scenario = scenario_from_args(args, hardware=True)
    if scenario.grasp == "pinch":
        return run_pinch(args, scenario, config)
    result, _, _ = run_on_hand(scenario, config, log_path=args.log, realtime=not args.no_realtime,
                               overwrite=True)  # check_outputs has refused what --overwrite did not allow
    return report_result(result, args.json)


def run_pinch(args, scenario, config):
    """``run --grasp pinch``: all 16 motors, the pinch's plan and estimate (docs/pinch.md)."""
    from drake_leap.pinch.grasp import pinch_line
    from drake_leap.pinch.on_hand import run_pinch_on_hand

    result = run_pinch_on_hand(scenario, config, realtime=not args.no_realtime, log_path=args.log)
    return report_result(result, args.json, text=pinch_line)


def add_run_parser(sub):
    """The ``run`` subcommand."""
    from drake_leap.scenario import hardware_scenario

    p = sub.add_parser("run", help="the squeeze and estimate on a LEAP hand through Dynamixel motors")
    add_scenario_options(p, hardware_scenario(), kind="hardware")
    p.add_argument("--config", help="hardware YAML (keys of drake_leap.hardware.HardwareConfig)")
    p.add_argument("--port", help="serial port of the Dynamixel bus (overrides the config's)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--log", help="write the time series to this CSV file")
    p.add_argument("--no-realtime", action="store_true", help="do not pace at wall-clock speed (lock-step emulator only)")
    add_overwrite(p)
    p.set_defaults(func=cmd_run, outputs=("log",), inputs=("scenario", "config", "calibration"))
