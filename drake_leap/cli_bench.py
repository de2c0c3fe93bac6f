"""``drake-leap bench``: its options and what it prints (the measurements are in ``bench``)."""

import json


def add_bench_parser(sub, repeats, max_repeats):
    """The ``bench`` command; ``repeats`` parses a count (1 to ``max_repeats``)."""
    p = sub.add_parser("bench", help="real-time factor, table wall time, cost per control tick")
    p.add_argument("--json", action="store_true")
    p.add_argument("--repeats", type=repeats, default=5, help=f"trials and tables to time, 1 to {max_repeats} (default 5)")
    p.add_argument("--realtime-pairs", type=repeats, metavar="N",
                   help="instead: N real-time emulate + run pairs, one core kept busy; their outcomes")
    p.add_argument("--idle", action="store_true", help="with --realtime-pairs: no busy core")
    p.add_argument("--sweep", action="store_true", help="instead: the sweep engine (2 workers against 1, cost per trial, memory)")
    p.add_argument("--realistic", action="store_true", help="instead: the realistic-hand grid (6 objects x seeds)")
    p.add_argument("--seeds", type=int, default=20, help="with --realistic: seeds 1..N (default 20)")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args):
    if args.realistic:
        return bench_realistic(args)
    from drake_leap.bench import measure_all, realtime_pairs, report_text, sweep_figures

    if args.realtime_pairs:
        result = realtime_pairs(args.realtime_pairs, busy=not args.idle)
    elif args.sweep:
        result = sweep_figures(args.repeats)
    else:
        result = measure_all(args.repeats)
    print(json.dumps(result) if args.json else report_text(result))


def bench_realistic(args):
    """``bench --realistic``: the grid of ``analysis.realistic.realistic_grid``, through the sweep engine
    (its progress bar on stderr)."""
    from drake_leap.analysis.realistic import realistic_grid, realistic_grid_text

    if args.seeds < 1:
        raise ValueError(f"--seeds must be at least 1, got {args.seeds}")
    result = realistic_grid(seeds=range(1, args.seeds + 1), progress=True)
    print(json.dumps(result) if args.json else realistic_grid_text(result))
