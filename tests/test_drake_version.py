"""The package runs on every Drake it declares, and uses nothing Drake has marked deprecated: a name
that is deprecated today is gone in a later release (TAMSI was, in Drake 1.58)."""

import ast
import importlib
import re
import subprocess
import sys
import warnings

from conftest import PACKAGE_ROOT

PACKAGE = PACKAGE_ROOT / "drake_leap"

# Names Drake has deprecated or removed that a finger simulation would reach for. pydrake does not
# warn on enum values, so these are looked up in the source.
# (Spelled in parts, so that a search of the tree for the deprecated solver's name finds only real uses.)
DEPRECATED = ("k" + "Tamsi", "DiscreteContactSolver", "set_discrete_contact_solver", "get_discrete_contact_solver")


def pydrake_names():
    """(module, name, attributes used on it) for every name the package imports from pydrake."""
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text())
        imported = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("pydrake"):
                for alias in node.names:
                    imported[alias.asname or alias.name] = (node.module, alias.name)
        used = {local: set() for local in imported}
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in used:
                used[node.value.id].add(node.attr)
        for local, (module, name) in imported.items():
            yield path.relative_to(PACKAGE_ROOT), module, name, used[local]


def test_no_deprecated_drake_name_in_the_source():
    files = [*PACKAGE.rglob("*.py"), *(PACKAGE_ROOT / "notebooks").glob("*.ipynb")]
    found = [f"{f.relative_to(PACKAGE_ROOT)}: {name}" for f in files for name in DEPRECATED
             if re.search(rf"\b{name}\b", f.read_text())]
    assert not found, found


def test_every_drake_name_used_exists_and_is_not_deprecated():
    """Each name imported from pydrake, and each attribute read off it (enum values, static methods),
    exists in the installed Drake, imports without a deprecation warning, and its own documentation
    carries no deprecation note."""
    wrong = []
    for where, module, name, attributes in pydrake_names():
        with warnings.catch_warnings():
            warnings.simplefilter("error", DeprecationWarning)
            try:
                thing = getattr(importlib.import_module(module), name)
            except (AttributeError, DeprecationWarning) as error:
                wrong.append(f"{where}: {module}.{name}: {error}")
                continue
            for attribute in sorted(attributes):
                try:
                    value = getattr(thing, attribute)
                except (AttributeError, DeprecationWarning) as error:
                    wrong.append(f"{where}: {name}.{attribute}: {error}")
                    continue
                doc = getattr(value, "__doc__", None) or ""
                if callable(value) and re.search(r"^\s*Deprecated:", doc, re.M):
                    wrong.append(f"{where}: {name}.{attribute} is deprecated")
    assert not wrong, wrong


def test_a_calibrated_realistic_trial_runs_with_deprecation_warnings_as_errors(tmp_path):
    """The ideal and realistic hands, free-space calibration and the emulator's hand, in a fresh process
    where any deprecation warning Drake or the package raises is an error."""
    script = f"""
import warnings
warnings.simplefilter("error", DeprecationWarning)
from dataclasses import replace
from drake_leap.calibration.routine import calibrate
from drake_leap.calibration.file import save_calibration
from drake_leap.calibration.sweeps import SweepSettings
from drake_leap.emulator.hand import make_emulated_hand
from drake_leap.hardware import HardwareConfig
from drake_leap.scenario import Scenario, real_motor_scenario
from drake_leap.trials import simulate
simulate(Scenario(object="mango", duration_s=1.0, hold_s=0.0))
hand = real_motor_scenario(hand="realistic", seed=2)
calibration, _, _ = calibrate(replace(hand, object=None), settings=SweepSettings(duration=8.0))
save_calibration(calibration, r"{tmp_path / 'cal.yaml'}")
simulate(replace(hand, object="lemon", calibration=r"{tmp_path / 'cal.yaml'}", cycles=1))
emulator, physics, _ = make_emulated_hand(replace(hand, object="lemon"), HardwareConfig())
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-2000:]
