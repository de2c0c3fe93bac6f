"""The layout of docs/architecture.md holds: imports only point down, modules stay readable, and the
source tree runs as it is (from a checkout, not installed) as well as installed."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import CLI, PACKAGE_ROOT

PACKAGE = PACKAGE_ROOT / "drake_leap"

# What each layer may import of drake_leap (besides itself). The top modules sit in one layer above
# systems and hardware; emulator and analysis above them; cli and bench on top.
TOP = {"scenario", "limits", "station", "press_release", "trials", "runlog", "visualization", "signals", "calibration",
       "summary", "consistency", "pinch"}
# Leaf modules under everything (they import nothing of drake_leap): reading YAML files safely.
BASE = {"typed_yaml"}
ALLOWED = {
    "base": set(),
    "systems": {"base"},
    "hardware": {"base"},
    "top": {"base", "systems", "hardware"} | TOP,
    "emulator": {"base", "systems", "hardware"} | TOP,
    "analysis": {"base", "systems", "hardware"} | TOP,
    "benchmarks": {"base", "systems", "hardware", "emulator", "analysis"} | TOP,
    "cli": {"base", "systems", "hardware", "emulator", "analysis", "benchmarks"} | TOP,
}
LIMITS = {"module": 400, "class": 200, "function": 60}


def layer(module):
    """'base', 'systems', 'hardware', 'emulator', 'analysis', 'benchmarks', 'cli' (cli/, __main__) or 'top'."""
    parts = module.split(".")[1:]
    if parts[0] in BASE:
        return "base"
    if parts[0] in ("systems", "hardware", "emulator", "analysis", "benchmarks"):
        return parts[0]
    return "cli" if parts[0] in ("cli", "__main__") else "top"


def modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        name = ".".join(("drake_leap", *path.relative_to(PACKAGE).with_suffix("").parts)).removesuffix(".__init__")
        yield name, path, ast.parse(path.read_text())


def imported(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            yield node.module
        elif isinstance(node, ast.Import):
            yield from (a.name for a in node.names)


def test_imports_only_point_down():
    wrong = []
    for name, _, tree in modules():
        if name == "drake_leap":
            continue
        own = layer(name)
        for target in imported(tree):
            if not target.startswith("drake_leap.") or target.startswith("drake_leap.models"):
                continue
            other = target.split(".")[1]
            if layer(target) != own and other not in ALLOWED[own] and layer(target) not in ALLOWED[own]:
                wrong.append(f"{name} imports {target}")
    assert not wrong, wrong


def test_modules_classes_and_functions_stay_readable():
    too_long = []
    for name, path, tree in modules():
        lines = len(path.read_text().splitlines())
        if lines > LIMITS["module"]:
            too_long.append(f"module {name}: {lines} lines")
        for node in ast.walk(tree):
            kind = {ast.ClassDef: "class", ast.FunctionDef: "function"}.get(type(node))
            if kind and node.end_lineno - node.lineno + 1 > LIMITS[kind]:
                too_long.append(f"{kind} {name}.{node.name}: {node.end_lineno - node.lineno + 1} lines")
    assert not too_long, too_long


def test_the_project_stands_alone():
    """No file points to design notes outside the repository."""
    root = PACKAGE_ROOT
    files = [*PACKAGE.rglob("*.py"), *(root / "tests").rglob("*.py"), *(root / "notebooks").glob("*.ipynb"),
             *(root / "docs").glob("*.md"), root / "README.md"]
    markers = ("DESIGN" + ".md", "../" + "shared")
    pointing = [str(f) for f in files if f.exists() and any(m in f.read_text() for m in markers)]
    assert not pointing, pointing


@pytest.mark.skipif(not (PACKAGE_ROOT / "pyproject.toml").exists(), reason="the package is installed, not a checkout")
def test_the_source_tree_runs_as_it_is(tmp_path):
    """From the repository root, without installing: the models come from the repository's models/."""
    out = subprocess.run([sys.executable, "-c", "from drake_leap.systems.finger_model import models_folder; print(models_folder())"],
                         cwd=PACKAGE_ROOT, capture_output=True, text=True, check=True)
    assert Path(out.stdout.strip()) == PACKAGE_ROOT / "models"


def test_the_command_finds_its_models_from_any_folder(tmp_path):
    out = subprocess.run([*CLI, "simulate", "--object", "lemon", "--duration", "0.5", "--hold", "0", "--json"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr


def test_no_import_circles():
    """No module reaches itself through the package's imports, those inside functions included."""
    graph = {}
    for name, _, tree in modules():
        graph[name] = {t for t in imported(tree) if t.startswith("drake_leap.") and not t.startswith("drake_leap.models")}
    circles = []

    def visit(node, path):
        for target in sorted(graph.get(node, ())):
            if target == path[0]:
                circles.append(" -> ".join([*path, target]))
            elif target not in path and len(path) < 12:
                visit(target, [*path, target])

    for name in graph:
        visit(name, [name])
    assert not circles, circles[:5]


def test_no_top_level_module_is_a_folder_in_disguise():
    """A top-level module named after another (``cli_motors`` beside ``cli``) belongs in its folder."""
    names = {p.stem for p in PACKAGE.glob("*.py")} | {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    disguised = sorted(n for n in names for other in names if n != other and n.startswith(other + "_"))
    assert not disguised, disguised


def test_the_simulated_hands_truth_is_read_only_by_the_simulated_block_and_the_emulator():
    """Estimation, calibration and the command line never read a realistic hand's drawn parameters (nor
    the effects that change them): only the simulated finger block (station.simulated_finger) and the
    emulator's physics call the functions that make them."""
    truth = {"hand_parameters", "make_hand", "realistic_hand", "with_effects", "draw_motor"}
    allowed = {"drake_leap.station", "drake_leap.emulator.hand", "drake_leap.scenario", "drake_leap.systems.hands"}
    readers = set()
    for name, _, tree in modules():
        for node in ast.walk(tree):
            if isinstance(node, ast.Call):
                f = node.func
                called = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
                if called in truth and name not in allowed:
                    readers.add(f"{name}: {called}")
    assert not readers, sorted(readers)


def test_every_subpackage_is_installed():
    """``pip install .`` ships only the packages pyproject.toml lists: a folder left out is missing
    from every installed copy (the editable one of development still finds it)."""
    import tomllib

    repository = Path(__file__).resolve().parents[1]  # the checkout's, whichever copy is installed
    listed = set(tomllib.loads((repository / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    source = repository / "drake_leap"
    folders = {"drake_leap"} | {f"drake_leap.{p.name}" for p in source.iterdir() if (p / "__init__.py").exists()}
    assert folders <= listed, sorted(folders - listed)
