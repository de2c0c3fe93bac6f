"""The command line's object-model parts: the options ``--object-model``, ``--object-parameter``,
``--estimate-model``, the words of a model estimate, and ``drake-leap models`` (the study)."""

import json
def add_model_options(parser, simulated=True):
    from drake_leap.systems.model_selection import ESTIMATE_MODELS
    from drake_leap.systems.object_models import MODELS

    if simulated:
        parser.add_argument("--object-model", choices=MODELS, metavar="NAME",
                            help=f"the simulated object's model: {', '.join(MODELS)} (default spring)")
        parser.add_argument("--object-parameter", action="append", metavar="KEY=VALUE", default=[],
                            help="one of the model's parameters instead of the catalogue's, SI units as in its key "
                                 "(e.g. damping_n_s_per_m=2.0); repeat for more")
    parser.add_argument("--estimate-model", choices=ESTIMATE_MODELS, metavar="NAME",
                        help=f"the model to estimate: {', '.join(ESTIMATE_MODELS)} (default spring: the paper's RLS)")


def object_parameters(pairs):
    """{key: value} from KEY=VALUE strings; ValueError naming a malformed one."""
    parameters = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        try:
            parameters[key.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not key.strip():
            raise ValueError(f"--object-parameter {pair}: expected KEY=NUMBER")
    return parameters


def model_words(r):
    """The object model's estimate: its parameters with their 95 % intervals (and, with auto, what was
    chosen from what); None for the paper's spring on a spring."""
    if r.get("estimate_model", "spring") == "spring" and r.get("object_model", "spring") == "spring":
        return None
    if r["estimate_model"] == "spring":
        return f"object {r['object_model']}, estimated as the paper's spring"
    values = ", ".join(f"{key} {value:.4g} [{low:.4g}, {high:.4g}]" for (key, value), (low, high)
                       in zip(r["parameters"].items(), r["parameter_intervals"].values()))
    chosen = (f", chosen by BIC from {', '.join(r['model_fits'])}" if r.get("model_fits") else "")
    return (f"estimated as {r['estimate_model']}{chosen}: {values}; K is the quasi-static stiffness at "
            f"{r['known_at_deformation_mm']:.2f} mm (object {r['object_model']})")


def cmd_models(args, scenario):
    """``drake-leap models``: the object-model study (analysis.model_study) on the scenario's settings."""
    from drake_leap.analysis.model_study import confusion, run_model_study, study_text, worst_errors

    rows = run_model_study(scenario, extra=not args.catalogue_only)
    if args.json:
        print(json.dumps({"rows": rows, "worst_errors": worst_errors(rows), "confusion": confusion(rows)}))
        return
    print(study_text(rows))


def add_models_parser(sub, add_scenario_options, make_scenario):
    """The ``models`` subcommand (its scenario options and scenario builder given by the caller)."""
    p = sub.add_parser("models", help="every object model on every object, estimated with auto: errors and confusion table")
    add_scenario_options(p, with_object=False)
    p.add_argument("--catalogue-only", action="store_true", help="the six Table I objects only (not the two others)")
    p.add_argument("--json", action="store_true", help="print one JSON object (rows, worst errors, confusion)")
    p.set_defaults(func=lambda args: cmd_models(args, make_scenario(args)), inputs=("scenario",))
