"""``drake-leap models``: every object model on every object, estimated with ``auto`` (the study of
``analysis.model_study``), or the cost of one trial per model."""

import contextlib

from drake_leap.cli.options import add_scenario_options, scenario_from_args, to_json



def models_cost(args):
    """``drake-leap models --cost``: one trial's cost per object model (``bench.object_model_cost``)."""
    from drake_leap.benchmarks.cost import object_model_cost

    result = object_model_cost(args.repeats)
    print(to_json(result) if args.json else "\n".join(
        f"{m:<22} trial {r['trial_wall_s']:.3f} s ({r['ratio_to_spring']:.2f}x the spring's; plant step "
        f"{r['plant_step_s'] * 1e3:.2f} ms), its fit {r['fit_wall_s']:.3f} s" for m, r in result.items()))


def cmd_models(args, scenario):
    """``drake-leap models``: the object-model study (analysis.model_study) on the scenario's settings."""
    from drake_leap.analysis.model_study import calibrated, confusion, run_model_study, study_text, worst_errors
    from drake_leap.trials import simulate

    if args.cost:
        return models_cost(args)
    if args.spring:
        from drake_leap.analysis.model_study import spring_honesty, spring_honesty_text

        counts = spring_honesty(scenario, extra=not args.catalogue_only)
        print(to_json(counts) if args.json else spring_honesty_text(counts))
        return None
    if args.calibrate and scenario.hand == "ideal":
        raise ValueError("--calibrate is for a simulated hand with real motors: add --hand realistic")
    if args.calibrate and args.emulated:
        raise ValueError("--calibrate and --emulated: calibrate the emulated hand with drake-leap calibrate, then --calibration")
    runner = emulated_trial if args.emulated else simulate
    with calibrated(scenario) if args.calibrate else contextlib.nullcontext((scenario, None)) as (scenario, _):
        rows = run_model_study(scenario, runner=runner, extra=not args.catalogue_only)
    if args.json:
        print(to_json({"rows": rows, "worst_errors": worst_errors(rows), "confusion": confusion(rows)}))
        return
    print(study_text(rows))


def emulated_trial(scenario):
    """One trial of the study through the hardware path: the real SDK to the lock-step emulated hand
    (``emulator.make_emulated_hand``) holding the scenario's object; (summary, logs, station)."""
    from drake_leap.emulator.hand import make_emulated_hand
    from drake_leap.hardware import HardwareConfig
    from drake_leap.trials import run_on_hand

    import dynamixel_sdk.port_handler as port_handler

    config = HardwareConfig()
    emulator, _, _ = make_emulated_hand(scenario, config)
    # The SDK gives up on a reply after 2 x LATENCY_TIMER + 2 ms (34 ms); the emulator's thread on a
    # loaded machine can miss that, and this unpaced study has no deadline to keep.
    saved, port_handler.LATENCY_TIMER = port_handler.LATENCY_TIMER, 250
    try:
        with emulator:
            config.port = emulator.port_path
            return run_on_hand(scenario, config, realtime=False)
    finally:
        port_handler.LATENCY_TIMER = saved


def add_models_parser(sub):
    """The ``models`` subcommand."""
    from drake_leap.scenario import Scenario

    p = sub.add_parser("models", help="every object model on every object, estimated with auto: errors and confusion table")
    add_scenario_options(p, Scenario(), with_object=False)
    p.add_argument("--catalogue-only", action="store_true", help="the six Table I objects only (not the two others)")
    p.add_argument("--calibrate", action="store_true",
                   help="with --hand realistic: calibrate the hand first (free space and a reference press) and use it")
    p.add_argument("--emulated", action="store_true",
                   help="each trial through the hardware path to the lock-step emulated hand (real motor resolution)")
    p.add_argument("--cost", action="store_true", help="instead: the cost of one trial with each object model")
    p.add_argument("--spring", action="store_true",
                   help="instead: the default spring estimator on every model and object: converged, and the truth inside")
    p.add_argument("--repeats", type=int, default=5, help="with --cost: trials per model (medians)")
    p.add_argument("--json", action="store_true", help="print one JSON object (rows, worst errors, confusion)")
    p.set_defaults(func=lambda args: cmd_models(args, scenario_from_args(args, object_name="mango")), inputs=("scenario",))
