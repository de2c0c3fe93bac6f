"""``drake-leap simulate`` (one simulated press) and ``drake-leap table`` (the paper's Table II)."""

import sys

from drake_leap.cli.options import add_overwrite, add_scenario_options, report_result, scenario_from_args, to_json



def cmd_simulate(args):
    from drake_leap.trials import simulate

    scenario = scenario_from_args(args)
    meshcat = None
    if args.meshcat or args.html:
        from drake_leap.visualization import start_meshcat

        meshcat = start_meshcat()
        if args.meshcat:
            print(f"Meshcat: {meshcat.web_url()}", file=sys.stderr, flush=True)
    if scenario.grasp == "pinch":
        from drake_leap.pinch.grasp import pinch_line, simulate_pinch

        status = report_result(simulate_pinch(scenario, meshcat, args.html, args.log), args.json, text=pinch_line)
    else:
        result, _, _ = simulate(scenario, log_path=args.log, meshcat=meshcat, html_path=args.html, realtime=args.meshcat,
                                overwrite=True)  # check_outputs has refused what --overwrite did not allow
        status = report_result(result, args.json)
    if args.html:
        print(f"replay saved to {args.html}", file=sys.stderr)
    if args.meshcat and sys.stdin.isatty():
        input(f"the replay stays at {meshcat.web_url()}; press Enter to quit ")
    return status


def cmd_table(args):
    from drake_leap.analysis.experiments import run_table, table_text

    scenario = scenario_from_args(args, object_name="mango")
    if scenario.grasp == "pinch":
        return pinch_table(scenario, args.json)
    rows = run_table(scenario)
    if args.json:
        print(to_json(rows))
        return
    print(table_text(rows))


def pinch_table(scenario, as_json):
    """The six Table I objects pinched, a line each (or a JSON list), with a progress bar."""
    from tqdm import tqdm

    from drake_leap.pinch.grasp import pinch_line, simulate_pinch
    from drake_leap.systems.spring_object import OBJECTS

    rows = []
    for name in tqdm(OBJECTS, desc="pinch", unit="object", file=sys.stderr, disable=not sys.stderr.isatty()):
        rows.append(simulate_pinch(scenario.with_changes(object=name)))
    print(to_json(rows) if as_json else "\n".join(pinch_line(r) for r in rows))


def add_simulate_parsers(sub):
    """The ``simulate`` and ``table`` subcommands."""
    from drake_leap.scenario import Scenario

    p = sub.add_parser("simulate", help="one simulated squeeze and estimate")
    add_scenario_options(p, Scenario())
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--log", help="write the time series to this CSV file")
    p.add_argument("--meshcat", action="store_true", help="show the run live in Meshcat (localhost), in real time")
    p.add_argument("--html", help="save a self-contained Meshcat replay of the run to this HTML file")
    add_overwrite(p)
    p.set_defaults(func=cmd_simulate, outputs=("log", "html"), inputs=("scenario",))
    p = sub.add_parser("table", help="all six objects of the paper, beside its Table II simulation column")
    add_scenario_options(p, Scenario(), with_object=False)
    p.add_argument("--json", action="store_true", help="print a JSON list")
    p.set_defaults(func=cmd_table, inputs=("scenario",))
