"""``drake-leap check``: the calibration checked on the hand as it is now, before a batch of trials
(``calibration.check``: the press of nothing again); exit status 1 if the hand has changed."""

from drake_leap.cli.options import add_scenario_options, hardware_config, scenario_from_args, to_json


def cmd_check(args):
    from drake_leap.calibration.check import check_calibration, check_text
    from drake_leap.calibration.file import gravity_in_hand, load_calibration

    config = hardware_config(args) if args.port or args.config else None
    scenario = scenario_from_args(args, hardware=config is not None)
    calibration = load_calibration(args.calibration)
    calibration.check_for(scenario.hand_label if config is None else None, scenario.motor, gravity_in_hand(scenario))
    report = check_calibration(scenario, calibration, config)
    print(to_json(report) if args.json else check_text(report), flush=True)
    return 0 if report["status"] == "consistent" else 1


def add_check_parser(sub):
    p = sub.add_parser("check", help="check a calibration on the hand as it is now (7 s: a press of nothing), before trials")
    from drake_leap.scenario import Scenario

    add_scenario_options(p, Scenario(), with_object=False, kind="calibrate")
    p.add_argument("--calibration", required=True, help="the calibration YAML to check (drake-leap calibrate)")
    p.add_argument("--config", help="hardware YAML (keys of drake_leap.hardware.HardwareConfig)")
    p.add_argument("--port", help="check the hand on this serial port (default: the simulated --hand)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_check, inputs=("scenario", "config", "calibration"))
