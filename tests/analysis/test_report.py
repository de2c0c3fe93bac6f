"""The report of a results table: groups, figures, interval coverage, files written, the command."""

import subprocess

import numpy as np
import pandas as pd
import pytest
from conftest import CLI

from drake_leap.analysis.report import INTERVAL, group_columns, summary_table, swept, write_report


def results_table():
    """A table as a sweep writes it: two objects × two λ, each over five sampled kp, one trial failed."""
    rng = np.random.default_rng(0)
    rows = []
    for trial, (obj, lam, kp) in enumerate((o, lam, kp) for o in ("lemon", "mango") for lam in (0.5, 0.95)
                                            for kp in rng.uniform(400, 900, 13)):
        k = {"lemon": 0.079, "mango": 0.034}[obj]
        error = (1 + 10 * (lam == 0.95)) * (trial % 13 + 1) * 0.01  # %: lemon and mango alike
        rows.append({"trial": trial, "object": obj, "forgetting": lam, "kp": kp, "compensation": True,
                     "true_stiffness_n_per_mm": k, "error_percent": -error if trial % 2 else error,
                     "stiffness_interval_n_per_mm": [k * 0.9999, k * 1.0001], "error": None,
                     "status": "converged" if trial % 13 else "unconverged", "scenario": f"object: {obj}\n"})
    rows[3].update(error_percent=None, stiffness_interval_n_per_mm=None, status=None, error="ValueError: no")
    return pd.DataFrame(rows)


def test_groups_are_the_swept_fields_with_few_values():
    table = results_table()
    assert swept(table) == ["object", "forgetting", "kp"]
    assert group_columns(table) == ["object", "forgetting"]
    assert group_columns(table, ["object"]) == ["object"]
    with pytest.raises(ValueError, match="no column 'method' in the results"):
        group_columns(table, ["method"])


def test_summary_figures_per_group():
    summary = summary_table(results_table())
    assert list(summary["object"]) == ["lemon", "lemon", "mango", "mango"]
    first = summary.iloc[0]  # lemon, λ 0.5: |errors| 0.01 .. 0.13 %, trial 3 (0.04 %) failed
    assert first["trials"] == 13 and first["failed"] == 1
    errors = np.array([0.01 * (i + 1) for i in range(13) if i != 3])
    assert first["median_abs_error_percent"] == pytest.approx(np.median(errors))
    assert first["p95_abs_error_percent"] == pytest.approx(np.quantile(errors, 0.95))
    assert first["worst_abs_error_percent"] == pytest.approx(0.13)
    assert summary.iloc[1]["worst_abs_error_percent"] == pytest.approx(1.43)
    assert (summary["interval_coverage"] == 1.0).all()
    # 12 of 12 inside: Wilson's lower bound is 1 / (1 + z²/n); the half-widths are 0.01 % of the truth
    assert first["coverage_wilson_low"] == pytest.approx(1 / (1 + 1.96**2 / 12)) and first["coverage_wilson_high"] == pytest.approx(1.0)
    assert first["median_half_width_percent"] == pytest.approx(0.01, rel=0.01)
    assert first["converged_share"] == pytest.approx(11 / 13) and first["converged_wrong_share"] == 0.0
    assert list(summary["status"]) == ["converged 11, unconverged 1"] + ["converged 12, unconverged 1"] * 3
    table = results_table()
    table.loc[table["object"] == "mango", INTERVAL] = pd.Series([[0.0, 0.01]] * 26, index=table.index[26:])
    by_object = summary_table(table, ["object"])
    assert list(by_object["interval_coverage"]) == [1.0, 0.0]
    assert list(by_object["converged_wrong_share"]) == [0.0, 1.0]  # the truth outside each converged one
    assert summary_table(table.drop(columns=[INTERVAL]), ["object"])["interval_coverage"].isna().all()


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_intervals_read_back_from_either_file_as_they_were_written(tmp_path, suffix):
    from drake_leap.analysis.results import Results, read_results

    path = tmp_path / f"r{suffix}"
    writer = Results(path)
    for row in results_table().to_dict("records")[:5]:
        writer.add(row | {INTERVAL: None if row[INTERVAL] is None else [np.float64(b) for b in row[INTERVAL]]})
    writer.add({"trial": 5, "object": "rigid", "true_stiffness_n_per_mm": 100.0, "error": None, INTERVAL: [1.0, None],
                "status": "stiffer_than_measurable", "scenario": "object: rigid\n"})
    writer.close()
    table = read_results(path)
    assert list(table[INTERVAL].iloc[4]) == pytest.approx(results_table()[INTERVAL].iloc[4])
    assert list(table[INTERVAL].iloc[5]) == [1.0, None]
    assert summary_table(table, ["object"])["interval_coverage"].tolist() == [1.0, 1.0]


def test_report_files_and_command(tmp_path):
    table = results_table()
    summary, paths = write_report(table, tmp_path / "report")
    assert [p.name for p in paths] == ["summary.csv", "summary.txt", "errors.png", "estimates.png", "intervals.png",
                                       "error_vs_forgetting.png", "error_vs_kp.png"]
    assert all(p.stat().st_size > 0 for p in paths)
    assert pd.read_csv(paths[0])["trials"].tolist() == [13, 13, 13, 13]
    table.to_parquet(tmp_path / "r.parquet")
    out = subprocess.run([*CLI, "report", "r.parquet", "-o", "rep", "--by", "object"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].split()[:4] == ["object", "trials", "failed", "median_abs_error_percent"]
    assert lines[1].split()[:3] == ["lemon", "26", "1"] and lines[-1].startswith("wrote rep/summary.csv")
    again = [*CLI, "report", "r.parquet", "-o", "rep"]
    out = subprocess.run(again, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and out.stderr == "drake-leap: error: -o rep exists: give --overwrite to replace it\n"
    assert subprocess.run([*again, "--overwrite"], cwd=tmp_path, capture_output=True, timeout=120).returncode == 0
    out = subprocess.run([*CLI, "report", "missing.parquet", "-o", "rep2"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and out.stderr == "drake-leap: error: results missing.parquet: no such file\n"
    trial = [*CLI, "report", "r.parquet", "--trial"]
    out = subprocess.run([*trial, "30"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout == "object: mango\n"
    out = subprocess.run([*trial, "99"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and out.stderr == "drake-leap: error: no trial 99 in the results\n"


def test_report_of_a_sweep_whose_trials_all_failed(tmp_path):
    table = pd.DataFrame({"trial": [0, 1], "object": ["lemon", "mango"], "error": ["ValueError: a", "ValueError: b"]})
    summary, paths = write_report(table, tmp_path)
    assert [p.name for p in paths] == ["summary.csv", "summary.txt"]
    assert list(summary["failed"]) == [1, 1] and summary["median_abs_error_percent"].isna().all()


def test_a_hands_seed_is_a_name_not_a_quantity(tmp_path):
    """Seeds are grouped by and put on a categorical axis, never plotted against as a continuous value."""
    table = results_table().assign(seed=lambda t: t["trial"] % 5 + 1).drop(columns=["kp", "forgetting"])
    summary, paths = write_report(table, tmp_path, by=["seed"])
    assert "error_vs_seed.png" not in [p.name for p in paths] and list(summary["seed"]) == [1, 2, 3, 4, 5]
    assert [p.name for p in paths][2:] == ["errors.png", "estimates.png", "intervals.png"]
