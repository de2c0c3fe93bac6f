"""The notebooks run top to bottom (converted to scripts, as manipulation's tests do), with short runs
chosen through each notebook's own parameters cell; and they are committed without outputs."""

import json
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from conftest import CLI  # noqa: E402

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"


def run_notebook(name, **parameters):
    """Executes the notebook's code cells in order, overriding parameters right after the cell tagged
    "parameters" (as papermill does); returns the notebook's variables."""
    notebook = json.loads((NOTEBOOKS / name).read_text())
    code = []
    for cell in notebook["cells"]:
        if cell["cell_type"] != "code":
            continue
        code.append("".join(cell["source"]))
        if "parameters" in cell["metadata"].get("tags", []):
            code.append("\n".join(f"{key} = {value!r}" for key, value in parameters.items()))
    namespace = {"__name__": "__main__"}
    try:
        exec(compile("\n\n".join(code), str(NOTEBOOKS / name), "exec"), namespace)
    finally:
        plt.close("all")
    return namespace


def test_notebooks_committed_without_outputs():
    names = sorted(p.name for p in NOTEBOOKS.glob("*.ipynb"))
    assert names == ["build_diagram.ipynb", "log_analysis.ipynb", "object_models.ipynb", "pinch_grasp.ipynb", "real_motors.ipynb",
                     "sensitivity.ipynb", "table2_fig7.ipynb"]
    for name in names:
        notebook = json.loads((NOTEBOOKS / name).read_text())
        for cell in notebook["cells"]:
            if cell["cell_type"] == "code":
                assert cell["outputs"] == [] and cell["execution_count"] is None, name
        assert sum("parameters" in c["metadata"].get("tags", []) for c in notebook["cells"]) == 1, name


def test_table2_notebook_matches_the_command_line():
    import subprocess

    namespace = run_notebook("table2_fig7.ipynb")  # paper settings: the full table (about 1.5 s)
    cli = json.loads(subprocess.run([*CLI, "table", "--json"], capture_output=True, text=True, check=True).stdout)
    ours = {r["object"]: r for r in namespace["rows"]}
    for row in cli:
        for key in ("estimated_stiffness_n_per_mm", "error_percent", "settle_deformation_mm", "settle_time_s"):
            assert ours[row["object"]][key] == row[key]


def test_sensitivity_notebook_runs():
    namespace = run_notebook(
        "sensitivity.ipynb", OBJECTS=("mango",), DURATION_S=1.0, HOLD_S=0.2, FORGETTING_VALUES=[0.5, 0.95],
        OBSERVER_GAIN_VALUES=[10.0, 25.0], RATE_VALUES=[50.0, 100.0], KP_VALUES=[400.0, 900.0], COMPENSATION_VALUES=[True, False],
        REAL_OBJECTS=("mango",), DEPTH_VALUES=[5.0], DURATION_VALUES=[2.0], REAL_OBSERVER_GAIN_VALUES=[50.0])
    assert len(namespace["rows"]) == 2
    real = namespace["real_results"]  # the calibrated realistic hand, its own press: within a few percent
    assert all(abs(r["error_percent"]) < 5.0 for rows in real.values() for r in rows)


def test_log_analysis_notebook_runs(tmp_path):
    from drake_leap.analysis.experiments import record_log
    from drake_leap.scenario import Scenario

    path = record_log(Scenario(object="lemon", duration_s=1.0, hold_s=0.3), tmp_path / "lemon.csv")
    namespace = run_notebook("log_analysis.ipynb", LOG_PATH=str(path), FORGETTING=0.9)
    assert namespace["result"]["forgetting"] == 0.9 and namespace["result"]["object"] == "lemon"


def test_build_diagram_notebook_runs():
    namespace = run_notebook("build_diagram.ipynb", DURATION_S=1.0, HOLD_S=0.5)
    assert namespace["estimate"] * 1e-3 == pytest.approx(0.075, rel=1e-3)
    assert namespace["swapped"] * 1e-3 == pytest.approx(0.05, rel=1e-3)


def test_object_models_notebook_runs():
    namespace = run_notebook("object_models.ipynb", OBJECT="potato", MODELS=("spring", "standard_linear_solid"), DURATION_S=1.5, HOLD_S=0.5)
    (spring, *_), (sls, k_true, k_rls, k_model, errors, inside) = namespace["rows"]
    assert spring == "spring" and sls == "standard_linear_solid"
    assert k_model == pytest.approx(k_true, rel=0.01) and abs(k_rls - k_true) > 0.02 * k_true
    x = namespace["demo"]["standard_linear_solid"]["deformation_mm"]  # pressed, held, then released part way
    assert x[-1] < 0.8 * x.max() and x[-1] > 0.2 * x.max()


def test_real_motors_notebook_runs():
    namespace = run_notebook("real_motors.ipynb", SEED=2, OBJECT="sponge_ball", SEEDS=(1,), OBJECTS=("mango", "sponge_ball"))
    coverage = namespace["grid"]["coverage"]
    assert set(coverage) == {"calibrated", "free_space", "paper"} and coverage["calibrated"]["all"]["trials"] == 2
    assert namespace["summary"]["calibration"].endswith("cal.yaml") and namespace["summary"]["status"] != "stopped"


def test_pinch_grasp_notebook_runs():
    namespace = run_notebook("pinch_grasp.ipynb", OBJECT="tomato", FRICTIONS=(0.8, 0.1))
    held, slippery = (trial["estimate"] for trial in namespace["trials"].values())
    assert held["status"] in ("converged", "not_converged") and slippery["status"] == "stopped"
    assert abs(held["stiffness_n_per_m"] / 36.0 - 1) < 0.03 and slippery["stiffness_n_per_m"] is None
    assert namespace["sliding"]["estimate"]["status"] == "slipped" and namespace["sliding"]["held"]
