"""The ``drake-leap estimate`` and ``drake-leap plot`` commands: what a run log says, offline.

Thin over ``analysis.offline`` and
``analysis.plots``. The log is read first, before pydrake is imported: a wrong file is refused at once.
"""

from drake_leap.cli.options import add_model_options, add_overwrite, report_result


def cmd_estimate(args):
    from drake_leap.runlog import read_log

    log = read_log(args.log)
    if log.kind == "pinch":
        return estimate_pinch(args, log)
    from drake_leap.analysis.experiments import estimate_text
    from drake_leap.analysis.offline import estimate

    result, _ = estimate(log, forgetting=args.forgetting, observer_gain=args.observer_gain, calibration=args.calibration,
                         estimate_model=args.estimate_model)
    return report_result(result, args.json, text=estimate_text)


def estimate_pinch(args, log):
    """``estimate`` of a pinch's log: its readings re-estimated (docs/pinch.md); the finger's
    estimator options do not apply to it."""
    given = [name for name in ("forgetting", "observer_gain", "calibration", "estimate_model") if getattr(args, name, None) is not None]
    if given:
        raise ValueError(f"--{given[0].replace('_', '-')}: a pinch's log is re-estimated with the pinch's own estimate (docs/pinch.md)")
    import time

    from drake_leap.pinch.grasp import pinch_line
    from drake_leap.pinch.on_hand import estimate_pinch_log

    start = time.perf_counter()
    result = estimate_pinch_log(log)
    return report_result(result | {"wall_time_s": time.perf_counter() - start}, args.json, text=pinch_line)


def cmd_plot(args):
    from drake_leap.runlog import read_log

    log = read_log(args.log)
    if log.kind == "pinch":
        raise ValueError(f"plot {args.log}: a pinch's log is not plotted yet (notebooks/pinch_grasp.ipynb draws a pinch)")
    import matplotlib

    matplotlib.use("Agg")  # a file, never a window
    from drake_leap.analysis.offline import cycle_estimate_n_per_mm
    from drake_leap.analysis.plots import plot_run

    plot_run(log, cycle_n_per_mm=cycle_estimate_n_per_mm(log, calibration=args.calibration)).savefig(args.output, dpi=120)
    print(f"wrote {args.output}")


def add_log_commands(sub):
    """The ``estimate`` and ``plot`` subcommands."""
    p = sub.add_parser("estimate", help="re-run the observer and estimator offline on a run log")
    p.add_argument("log", help="a CSV run log (simulate --log, run --log)")
    p.add_argument("--forgetting", type=float, help="RLS forgetting factor in (0, 1] (default: the log's; not the cycle estimator's)")
    p.add_argument("--observer-gain", type=float, help="observer gain K_O, 1/s (default: the log's)")
    p.add_argument("--calibration", help="calibration YAML for the observer (default: the log's)")
    add_model_options(p, simulated=False)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_estimate, inputs=("log",))
    p = sub.add_parser("plot", help="deformation, force and stiffness estimate against time, from a run log")
    p.add_argument("log", help="a CSV run log")
    p.add_argument("-o", "--output", required=True, help="image file to write (.png, .pdf, .svg)")
    p.add_argument("--calibration", help="calibration YAML for a press and release's cycle estimate (default: the log's)")
    add_overwrite(p)
    p.set_defaults(func=cmd_plot, outputs=("output",), inputs=("log", "calibration"))
