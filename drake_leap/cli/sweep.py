"""The ``drake-leap sweep`` and ``drake-leap report`` commands: many trials, and what they add up to.

Thin over ``analysis.sweep`` and ``analysis.report``.
The package is imported inside each command (see ``options``).
"""

import os
import sys

from drake_leap.cli.options import add_overwrite


def cmd_sweep(args):
    """Returns the exit status: 0, or 128 + the signal's number if interrupted (the rows finished kept)."""
    from drake_leap.analysis.results import read_results
    from drake_leap.analysis.spec import load_spec
    from drake_leap.analysis.sweep import run_sweep

    if os.path.realpath(args.output) == os.path.realpath(args.spec):
        raise ValueError(f"-o {args.output} is also the spec: refusing to write over it")
    trials = load_spec(args.spec)
    try:
        table = run_sweep(trials, args.output, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                          overwrite=args.overwrite, progress=not args.quiet)
    except KeyboardInterrupt as e:  # Ctrl-C, SIGTERM, SIGHUP (signals.Terminated)
        kept = len(read_results(args.output)) if os.path.exists(args.output) else 0
        print(f"drake-leap: {'interrupted' if getattr(e, 'signum', 2) == 2 else f'terminated by {e}'}: {kept} of "
              f"{len(trials)} trials kept in {args.output}; --resume runs the rest", file=sys.stderr)
        return getattr(e, "exit_status", 130)
    failed = table[table["error"].notna()]
    print(f"{len(table)} of {len(trials)} trials in {args.output}, {len(failed)} failed"
          + (f" (trial {failed['trial'].iloc[0]}: {failed['error'].iloc[0]})" if len(failed) else ""))


def cmd_report(args):
    from drake_leap.analysis.report import summary_text, trial_scenario, write_report
    from drake_leap.analysis.results import read_results

    table = read_results(args.results)
    if args.output is not None and os.path.exists(args.output) and not args.overwrite:
        raise ValueError(f"-o {args.output} exists: give --overwrite to replace it")
    if args.trial is not None:
        print(trial_scenario(table, args.trial), end="")
    elif args.output is None:
        raise ValueError("give -o DIRECTORY for the report (or --trial N for one trial's scenario)")
    else:
        summary, paths = write_report(table, args.output, by=args.by.split(",") if args.by else None)
        print(f"{summary_text(summary)}\nwrote {', '.join(str(p) for p in paths)}")


def add_sweep_commands(sub):
    """Adds ``sweep`` and ``report`` to the command's subparsers (``add_overwrite`` gives ``--overwrite``)."""
    p = sub.add_parser("sweep", help="many trials from a spec (grid, random sample), in parallel on Dask")
    p.add_argument("spec", help="sweep spec YAML: base, grid, sample (see README)")
    p.add_argument("-o", "--output", required=True, help="results table, written as trials end (.parquet or .csv)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, help="local worker processes (default one per core; 0: in this process)")
    where.add_argument("--scheduler", help="a running Dask scheduler to use instead (tcp://HOST:PORT)")
    again = p.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true", help="keep the trials already in the results; run the rest")
    again.add_argument("--overwrite", action="store_true", help="replace the results if they exist")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)  # its output is checked by the results file (--resume, --overwrite)
    p = sub.add_parser("report", help="summary tables and plots of a sweep's results")
    p.add_argument("results", help="results table of drake-leap sweep")
    p.add_argument("-o", "--output", help="directory to write the report to")
    p.add_argument("--by", help="columns to group by, comma-separated (default: the swept fields with few values)")
    p.add_argument("--trial", type=int, help="print this trial's scenario YAML (for simulate --scenario) instead")
    add_overwrite(p)
    p.set_defaults(func=cmd_report)  # its output is a directory
