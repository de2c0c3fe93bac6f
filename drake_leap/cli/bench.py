"""``drake-leap bench``: its options and what it prints (the measurements are in ``benchmarks``)."""

import math
from dataclasses import replace

from drake_leap.cli.options import to_json

MAX_BUSY_LOOPS = 16


def add_bench_parser(sub, repeats, max_repeats):
    """The ``bench`` command; ``repeats`` parses a count (1 to ``max_repeats``)."""
    p = sub.add_parser("bench", help="real-time factor, table wall time, cost per control tick")
    p.add_argument("--json", action="store_true")
    p.add_argument("--repeats", type=repeats, default=5, help=f"trials and tables to time, 1 to {max_repeats} (default 5)")
    p.add_argument("--realtime-pairs", type=repeats, metavar="N",
                   help="instead: N real-time emulate + run pairs, one core kept busy; their outcomes")
    p.add_argument("--idle", action="store_true", help="with --realtime-pairs: no busy core (--busy 0)")
    p.add_argument("--busy", type=int, metavar="LOOPS",
                   help=f"with --realtime-pairs: this many busy loops beside the pairs, 0 to {MAX_BUSY_LOOPS} (default 1)")
    p.add_argument("--usb-latency-ms", type=float, metavar="L", help="with --realtime-pairs: the emulator's replies L ms late")
    p.add_argument("--usb-jitter-ms", type=float, metavar="J", help="with --realtime-pairs: plus up to J ms at random")
    p.add_argument("--hand", choices=("ideal", "realistic"),
                   help="with --realtime-pairs: the emulated hand (default ideal; realistic: pair k on hand k+1, calibrated first)")
    p.add_argument("--sweep", action="store_true", help="instead: the sweep engine (2 workers against 1, cost per trial, memory)")
    p.add_argument("--estimators", action="store_true",
                   help="instead: what estimation costs a control tick on a calibrated realistic hand (RLS, cycle estimator, checkpoint)")
    p.add_argument("--realistic", action="store_true", help="instead: the realistic-hand grid (6 objects x seeds)")
    p.add_argument("--pinch", action="store_true",
                   help="instead: the pinch grasp's figures (the 6 objects, and a held-out grasp per seed: --seeds, default 40)")
    p.add_argument("--coverage", action="store_true", help="with --realistic: the intervals' coverage by object too")
    p.add_argument("--hand-effect", action="append", metavar="KEY=VALUE", default=[],
                   help="with --realistic: how each hand changed between its calibration and its trials (repeatable)")
    p.add_argument("--hand-rpy-deg", type=float, nargs=3, metavar=("ROLL", "PITCH", "YAW"),
                   help="with --realistic: the palm's orientation for calibrations and trials alike (default: pressing straight down)")
    p.add_argument("--reference-error", type=float, metavar="P",
                   help="with --realistic: each calibration's reference P %% stiffer than declared (a study; -30 to 30)")
    p.add_argument("--reference-tolerance", type=float, metavar="P",
                   help="with --realistic: the calibrations told the reference is known to ±P %% (calibrate --reference-tolerance)")
    p.add_argument("--precision", type=float, metavar="P",
                   help="with --realistic: each press ends once its 95 %% interval is within ±P %% (calibrated on the rising press)")
    p.add_argument("--check", action="store_true",
                   help="with --realistic: the in-session check on each hand before its trials, and the trials of the hands it passed")
    from drake_leap.calibration.sweeps import SweepSettings

    p.add_argument("--sweeps", type=float, metavar="SECONDS",
                   help=f"with --realistic: the calibrations' free-space sweeps, s (default {SweepSettings().duration:g})")
    p.add_argument("--sweeps-rate", type=float, metavar="HZ",
                   help=f"with --realistic: the calibrations' sweeps' control rate, Hz (default {SweepSettings().rate_hz:g})")
    p.add_argument("--seeds", type=int, help="with --realistic (default 20), --pinch (40) or --emulator-parity (2): seeds 1..N")
    p.add_argument("--emulator-parity", action="store_true", help="instead: the calibrated pipeline on seeded realistic "
                   "hands, simulated and through the lock-step emulator, side by side")
    p.add_argument("--objects", nargs="+", metavar="NAME", help="with --emulator-parity: the objects (default mango potato)")
    p.add_argument("--hardware-defaults", action="store_true",
                   help="with --emulator-parity: both sides at the hardware path's defaults (8 mm, λ 0.95, the "
                   "real-motor loop a calibration takes; default: bench --realistic's 5 mm, λ 0.5)")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args):
    for given, option in ((args.sweeps, "--sweeps"), (args.sweeps_rate, "--sweeps-rate"), (args.coverage or None, "--coverage"),
                          (args.hand_effect or None, "--hand-effect"), (args.check or None, "--check"),
                          (args.hand_rpy_deg, "--hand-rpy-deg"), (args.reference_error, "--reference-error"),
                          (args.reference_tolerance, "--reference-tolerance"), (args.precision, "--precision")):
        if given is not None and not args.realistic:
            raise ValueError(f"{option} is for bench --realistic" + (" (the calibrations' sweeps)" if "sweeps" in option else ""))
    if args.realistic:
        return bench_realistic(args)
    if args.pinch:
        from drake_leap.benchmarks.pinch import pinch_grid, pinch_text

        result = pinch_grid(range(1, _seeds(args, 40) + 1), progress=True)
        print(to_json(result) if args.json else pinch_text(result))
        return None
    if args.emulator_parity:
        return bench_parity(args)
    if args.estimators:
        from drake_leap.benchmarks.estimators import estimator_cost_text, estimator_tick_cost

        result = estimator_tick_cost()
        print(to_json(result) if args.json else estimator_cost_text(result))
        return None
    from drake_leap.benchmarks.cost import measure_all, report_text, sweep_figures

    pairs_only = ((args.idle or None, "--idle"), (args.busy, "--busy"), (args.usb_latency_ms, "--usb-latency-ms"),
                  (args.usb_jitter_ms, "--usb-jitter-ms"), (args.hand, "--hand"))
    for given, option in pairs_only:
        if given is not None and not args.realtime_pairs:
            raise ValueError(f"{option} is for bench --realtime-pairs")
    if args.realtime_pairs:
        from drake_leap.emulator.faults import check_usb_delay

        busy = (0 if args.idle else 1) if args.busy is None else args.busy
        if not 0 <= busy <= MAX_BUSY_LOOPS or (args.idle and busy):
            raise ValueError(f"--busy {busy}: give 0 to {MAX_BUSY_LOOPS} busy loops (--idle is --busy 0)")
        usb = (args.usb_latency_ms or 0.0, args.usb_jitter_ms or 0.0)
        check_usb_delay(*usb)
        from drake_leap.benchmarks.realtime import realtime_pairs, realtime_text

        result = realtime_pairs(args.realtime_pairs, busy=busy, usb_ms=usb, hand=args.hand or "ideal")
        print(to_json(result) if args.json else realtime_text(result))
        return None
    if args.sweep:
        result = sweep_figures(args.repeats)
    else:
        result = measure_all(args.repeats)
    print(to_json(result) if args.json else report_text(result))


def bench_realistic(args):
    """``bench --realistic``: the grid of ``analysis.realistic.realistic_grid``, through the sweep engine
    (its progress bar on stderr)."""
    from drake_leap.analysis.realistic import realistic_grid, realistic_grid_text

    from drake_leap.cli.calibrate import sweep_settings

    from drake_leap.cli.options import object_parameters
    from drake_leap.systems.hands import check_hand_effects

    from drake_leap.scenario import real_motor_scenario

    effects = object_parameters(args.hand_effect, "--hand-effect")
    check_hand_effects(effects)
    base = real_motor_scenario(hand="ideal", hand_rpy_deg=args.hand_rpy_deg)
    if args.precision is not None:
        base = replace(base, precision_percent=args.precision, stop_at_precision=True)
    base.validate(require_object=False)
    if args.hand_rpy_deg is not None:
        from drake_leap.calibration.routine import check_gravity_loads

        check_gravity_loads(base)
    error, tolerance = args.reference_error or 0.0, args.reference_tolerance or 0.0
    if not (math.isfinite(error) and abs(error) <= 30.0):
        raise ValueError(f"--reference-error {error:g}: a percentage from -30 to 30")
    if not (math.isfinite(tolerance) and 0.0 <= tolerance <= 30.0):
        raise ValueError(f"--reference-tolerance {tolerance:g}: a percentage from 0 to 30")
    result = realistic_grid(seeds=range(1, _seeds(args, 20) + 1), base=base, progress=True, sweeps=sweep_settings(args),
                            hand_effects=effects, check=args.check, reference_error_percent=error,
                            reference_tolerance_percent=tolerance)
    print(to_json(result) if args.json else realistic_grid_text(result, by_object=args.coverage))


def bench_parity(args):
    """``bench --emulator-parity``: ``benchmarks.parity.parity_grid`` on seeds 1..N."""
    from drake_leap.benchmarks.parity import OBJECTS_DEFAULT, parity_grid, parity_text
    from drake_leap.scenario import hardware_scenario

    base = hardware_scenario(object="mango") if args.hardware_defaults else None  # None: the real-motor loop
    result = parity_grid(seeds=range(1, _seeds(args, 2) + 1), objects=args.objects or OBJECTS_DEFAULT, base=base)
    print(to_json(result) if args.json else parity_text(result))


def _seeds(args, default):
    seeds = default if args.seeds is None else args.seeds
    if seeds < 1:
        raise ValueError(f"--seeds must be at least 1, got {seeds}")
    return seeds
