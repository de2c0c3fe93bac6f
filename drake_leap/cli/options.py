"""What the commands share: the parser that fails in one line, the scenario's options and the
scenario they give, the hardware config, the object-model options, the checks of output files.

Nothing of the package or pydrake is imported at module level: the parser is built before anything
heavy, so that even a Ctrl-C during start-up ends in one line.
"""

import argparse
import json
import math
import os
import tempfile
from pathlib import Path

MAX_REPEATS = 1000
IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".tif", ".tiff", ".webp", ".eps", ".ps", ".svgz", ".pgf")



class Parser(argparse.ArgumentParser):
    """Bad arguments end in one line on stderr and exit status 2, not a usage dump; options are never
    abbreviated (``--dep 3`` is not ``--depth 3``)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def repeats(text):
    """argparse type: a whole number of repeats, 1 to MAX_REPEATS."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got '{text}'") from None
    if not 1 <= value <= MAX_REPEATS:
        raise argparse.ArgumentTypeError(f"must be from 1 to {MAX_REPEATS}, got {value}")
    return value


def add_object_options(parser):
    from drake_leap.systems.spring_object import OBJECTS

    group = parser.add_mutually_exclusive_group()
    group.add_argument("--object", help=f"Table I object: {', '.join(OBJECTS)}")
    group.add_argument("--stiffness", type=float, help="a custom object's stiffness, N/mm")
    parser.add_argument("--diameter", type=float, help="a custom object's diameter, mm (default 50)")


def add_scenario_options(parser, defaults, with_object=True, kind="simulate"):
    """The scenario's options, their help showing this command's defaults (and, simulated, those on
    real motors: ``scenario.REAL_MOTOR_SETTINGS``, which the Scenario takes on a realistic or calibrated hand).
    Only those that mean something where the command runs: ``kind`` "hardware" (a hand on a bus: no
    simulated hand or object model) or "calibrate" (no method, estimate, precision nor calibration)."""
    from drake_leap.scenario import REAL_MOTOR_SETTINGS, as_calibrated, hardware_scenario

    if with_object:
        add_object_options(parser)
    d = as_calibrated(defaults) if kind == "calibrate" else defaults  # a calibration's presses are its trials'
    parser.add_argument("--scenario", help="scenario YAML (keys of drake_leap.scenario.Scenario); options override it")
    on_port = f"; {hardware_scenario().depth_mm:g} with --port" if kind == "calibrate" else ""  # on a hand, the hardware path's
    parser.add_argument("--depth", type=float, help=f"commanded deformation, mm (default {d.depth_mm:g}{on_port})")
    where = " with a calibration" if kind == "hardware" else " on real motors"
    real = {} if kind == "calibrate" or (d.object is None and kind != "hardware") else {key: f"; {v:g}{where}" for key, v in REAL_MOTOR_SETTINGS.items()}
    parser.add_argument("--duration", type=float, help=f"time of the cubic press, s (default {d.duration_s:g}{real.get('duration_s', '')})")
    parser.add_argument("--hold", type=float, help=f"hold after the press, s (default {d.hold_s:g}{real.get('hold_s', '')})")
    parser.add_argument("--forgetting", type=float, help=f"RLS forgetting factor in (0, 1] (default {d.forgetting:g})")
    parser.add_argument("--rate", type=float, help=f"control and estimation rate, Hz (default {d.rate_hz:g}{real.get('rate_hz', '')})")
    parser.add_argument("--observer-gain", type=float,
                        help=f"momentum observer gain K_O, 1/s, at most the rate (default half the rate: {d.observer_gain_per_s:g} at {d.rate_hz:g} Hz)")
    parser.add_argument("--kp", type=float, help=f"controller position gain, 1/s^2 (default {d.kp:g}{real.get('kp', '')})")
    parser.add_argument("--kd", type=float, help=f"controller velocity gain, 1/s (default {d.kd:g}{real.get('kd', '')})")
    parser.add_argument("--no-compensation", action="store_true", help="do not feed the observed torque back (eq. 9)")
    if kind in ("simulate", "hardware"):
        add_grasp_options(parser, friction=kind == "simulate")
    if kind != "calibrate":
        parser.add_argument("--precision", type=float,
                            help="end the press as soon as the 95 %% interval's half-width is within this, %% of the estimate")
        add_model_options(parser, simulated=kind == "simulate")
    add_motor_options(parser, simulated=kind != "hardware", estimating=kind != "calibrate")


def add_grasp_options(parser, friction=True):
    """--grasp, and (``friction``: a simulated object's) --friction."""
    parser.add_argument("--grasp", choices=("planar", "pinch"),
                        help="planar: the paper's finger and a force law (default); pinch: the full hand, the object "
                             "between the index and thumb pads (docs/pinch.md)")
    if friction:
        parser.add_argument("--friction", type=float, help="with --grasp pinch: the object's μ against the pads (default 0.8)")


def check_output(path, option, suffixes=None):
    """Refuses, before any work, an output file that could not be written: an empty name, a folder,
    anything there but a regular file (a link, a device: never replaced nor written through), a
    missing folder or one where a file cannot be created (tried: permissions say nothing to root on
    /proc or a read-only disk), or (with ``suffixes``) a name without one of them."""
    if path is None:
        return
    if not path.strip():
        raise ValueError(f"{option}: the file name is empty")
    target = Path(path)
    if target.is_dir():
        raise ValueError(f"{option} {path}: is a folder; give a file name")
    if target.is_symlink() or (target.exists() and not target.is_file()):
        raise ValueError(f"{option} {path}: exists and is not a regular file: refusing to replace it")
    folder = target.parent
    if not folder.is_dir():
        raise ValueError(f"{option} {path}: there is no folder {folder}")
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".drake-leap-check-"):
            pass
    except OSError as e:
        raise ValueError(f"{option} {path}: a file cannot be written in {folder} ({e.strerror})") from None
    if suffixes and target.suffix.lower() not in suffixes:
        raise ValueError(f"{option} {path}: give a file name ending in {', '.join(suffixes[:3])}, ... (the image format)")


def scenario_from_args(args, object_name=None, hardware=False, emulated=False):
    """The trial the options give: ``hardware``, a command on a bus; ``emulated``, the emulated hand,
    which ticks at the hardware commands' rate (the real-motor loop is the simulation's own)."""
    from drake_leap.scenario import PAPER_SETTINGS, Scenario, hardware_scenario, load_scenario

    # The hand's own defaults (the real-motor loop on real motors) are the Scenario's; on the hardware
    # commands a calibration says the motors are real, and the emulated hand ticks at their rate.
    # The pinch has its own loop and press (docs/pinch.md), wherever it runs.
    pinch = getattr(args, "grasp", None) == "pinch"
    if pinch:
        defaults = Scenario(object=None) if hardware else Scenario()  # on a hand, the object is unknown
    else:
        defaults = hardware_scenario() if hardware else Scenario(**PAPER_SETTINGS) if emulated else Scenario()
    scenario = load_scenario(args.scenario, defaults) if getattr(args, "scenario", None) is not None else defaults
    option = {name: getattr(args, name, None) for name in (
        "depth", "duration", "hold", "forgetting", "rate", "observer_gain", "kp", "kd", "stiffness", "object", "diameter")}
    options = {
        "depth_mm": option["depth"], "duration_s": option["duration"], "hold_s": option["hold"],
        "forgetting": option["forgetting"], "rate_hz": option["rate"], "observer_gain": option["observer_gain"],
        "kp": option["kp"], "kd": option["kd"], "diameter_mm": option["diameter"],
        **{key: getattr(args, key, None) for key in ("hand", "seed", "motor", "protocol", "cycles", "method", "calibration", "grasp")},
        "friction_coefficient": getattr(args, "friction", None),
    }
    if object_name is not None:
        options["object"], scenario.stiffness_n_per_mm, scenario.diameter_mm = object_name, None, None
    elif option["stiffness"] is not None:
        # A custom object is no Table I object: the log's scenario must not name one.
        options["stiffness_n_per_mm"], scenario.object = option["stiffness"], None
    elif option["object"] is not None:
        options["object"], scenario.stiffness_n_per_mm = option["object"], None
    for key, value in options.items():
        if value is not None:
            setattr(scenario, key, value)
    if getattr(args, "no_compensation", False):
        scenario.compensation = False
    if getattr(args, "precision", None) is not None:
        scenario.precision_percent, scenario.stop_at_precision = args.precision, True
    apply_model_options(scenario, args)
    if getattr(args, "hand_effect", None):
        scenario.hand_effects = {**scenario.hand_effects, **object_parameters(args.hand_effect, "--hand-effect")}
    scenario.validate(require_object=not hardware)
    return scenario


def report_result(result, as_json, wall=True, text=None):
    """Prints a trial's result: one JSON object, or one line (``text``: its own words); returns the exit
    status: 1, with a line on stderr saying why, when there is no estimate to give (no contact, or
    data that do not fit a spring), else 0."""
    import sys

    from drake_leap.analysis.experiments import summary_line
    from drake_leap.summary import NO_ESTIMATE

    print(to_json(result) if as_json else summary_line(result, wall) if text is None else text(result), flush=True)
    if result.get("status") in NO_ESTIMATE:
        print(f"drake-leap: no estimate: {result['note']}", file=sys.stderr)
        return 1
    return 0


def to_json(value):
    """JSON that strict parsers accept: a value that is not a finite number (an open bound, no
    estimate) is null, never NaN or Infinity."""
    def clean(v):
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        if isinstance(v, float) or type(v).__module__ == "numpy":
            v = v.item() if hasattr(v, "item") else v
            return v if not isinstance(v, float) or math.isfinite(v) else None
        return v

    return json.dumps(clean(value), allow_nan=False)


def add_overwrite(parser):
    parser.add_argument("--overwrite", action="store_true", help="replace output files that exist")


def check_outputs(args):
    """Refuses, before any work, an output that could not be written (``check_output``), to replace an
    existing one without ``--overwrite``, or to write an output over an input or over another output
    (``s.yaml`` as both scenario and log)."""
    inputs = {key: getattr(args, key) for key in getattr(args, "inputs", ()) if getattr(args, key, None)}
    outputs = {key: getattr(args, key) for key in getattr(args, "outputs", ()) if getattr(args, key, None) is not None}
    seen = {os.path.realpath(path): f"--{key}" for key, path in inputs.items()}
    for key, path in outputs.items():
        option = "-o" if key in ("output", "calibration_output") else f"--{key}"  # calibrate's -o has its own name
        real = os.path.realpath(path)
        if path and real in seen:
            raise ValueError(f"{option} {path} is also {seen[real]}: refusing to write over it")
        seen[real] = option
        check_output(path, option, IMAGE_SUFFIXES if key in ("output", "plot") else None)
        if os.path.exists(path) and not args.overwrite:
            raise ValueError(f"{option} {path} exists: give --overwrite to replace it")


def add_motor_options(parser, hand_only=False, simulated=True, estimating=True):
    """--hand and --seed (``simulated``), --motor, and unless ``hand_only`` (the emulator) --protocol,
    --cycles and (``estimating``) --method, --calibration."""
    if simulated:
        from drake_leap.systems.hands import HAND_EFFECTS

        parser.add_argument("--hand", choices=("ideal", "realistic"), help="simulated hand (default ideal)")
        parser.add_argument("--seed", type=int, help="which realistic hand (default 0)")
        parser.add_argument("--hand-effect", action="append", metavar="KEY=VALUE", default=[],
                            help="change the simulated hand's truth for this command only, for studies of a hand that "
                                 f"drifted since its calibration (repeatable): {', '.join(HAND_EFFECTS)}")
    parser.add_argument("--motor", choices=("xl330", "xc330"), help="motor type: xl330 (LEAP Lite; default) or xc330 (full LEAP)")
    if hand_only:
        return
    parser.add_argument("--protocol", choices=("press", "press_release", "rising"), help="press_release (default on real motors): "
                        "press, hold, release half way, hold; rising (the default with --precision on real motors): cycles to "
                        "depths rising in equal steps to --depth")
    parser.add_argument("--cycles", type=int, help="cycles of press_release (default 2: each after the first presses "
                        "back to depth, holds, releases half way again and holds) or of rising (default 5)")
    if estimating:
        parser.add_argument("--method", choices=("project", "paper"), help="paper: press only, λ 0.5, no calibration")
        parser.add_argument("--calibration", help="calibration YAML (drake-leap calibrate) for the observer")


def hardware_config(args):
    """The hardware config of --config (or the defaults), with --port and --motor applied, validated."""
    from drake_leap.hardware import HardwareConfig, load_hardware_config

    config = load_hardware_config(args.config) if args.config is not None else HardwareConfig()
    port = getattr(args, "port", None)
    if port is not None:
        if not port.strip():
            raise ValueError("--port: the port name is empty")
        config.port = port
    apply_motor(config, args)
    config.validate()
    return config


def apply_motor(config, args):
    """--motor on a hardware config: its type and, unless a config file gives one, its nominal constant."""
    motor = getattr(args, "motor", None)
    if motor is not None:
        from drake_leap.systems.hands import MOTOR_TYPES

        config.motor = motor
        if args.config is None:
            config.torque_constant_nm_per_a = MOTOR_TYPES[motor].torque_constant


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


def object_parameters(pairs, option="--object-parameter"):
    """{key: value} from KEY=VALUE strings; ValueError naming a malformed one."""
    parameters = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        try:
            parameters[key.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not key.strip():
            raise ValueError(f"{option} {pair}: expected KEY=NUMBER")
    return parameters


def apply_model_options(scenario, args):
    """Sets the scenario's object model, its parameters and the estimate model from the options given."""
    if getattr(args, "object_model", None) is not None:
        scenario.object_model = args.object_model
    if getattr(args, "object_parameter", None):
        scenario.object_parameters = {**scenario.object_parameters, **object_parameters(args.object_parameter)}
    if getattr(args, "estimate_model", None) is not None:
        scenario.estimate_model = args.estimate_model
