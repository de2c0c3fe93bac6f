"""The report of a sweep's results table: per-group accuracy figures and the plots people ask for first.

Groups are the swept scenario fields with few values (the grid's: object, forgetting, ...), or any
columns given; a field sampled over many values is plotted against, not grouped by. Each group's
figures: trials, failed, median, 95th percentile and worst |error| (%), the fraction of stiffness
intervals (the summary's ``stiffness_interval_n_per_mm``) that hold the true stiffness, and how many
trials ended in each status.
"""

from dataclasses import fields
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from drake_leap.scenario import Scenario

MAX_GROUP_VALUES = 12  # a swept field with more distinct values is a continuous parameter
INTERVAL = "stiffness_interval_n_per_mm"  # the summary's [low, high]


def _key(value):
    """A cell as something hashable (lists become tuples), for counting and grouping."""
    return tuple(value) if isinstance(value, (list, np.ndarray)) else value


def swept(table: pd.DataFrame):
    """The scenario fields that take more than one value in the table, in the scenario's order."""
    names = [f.name for f in fields(Scenario) if f.name in table]
    return [name for name in names if table[name].map(_key).nunique(dropna=False) > 1]


def _is_numeric(column: pd.Series):
    return pd.api.types.is_numeric_dtype(column) and not pd.api.types.is_bool_dtype(column)


def group_columns(table: pd.DataFrame, by=None):
    """The columns to group by: ``by`` (checked), or the swept fields with at most MAX_GROUP_VALUES values."""
    if by:
        missing = [c for c in by if c not in table]
        if missing:
            raise ValueError(f"no column '{missing[0]}' in the results (columns: {', '.join(table.columns)})")
        return list(by)
    return [c for c in swept(table) if table[c].map(_key).nunique(dropna=False) <= MAX_GROUP_VALUES]


def coverage(rows: pd.DataFrame):
    """Fraction of the rows' stiffness intervals that hold the true stiffness (None without intervals)."""
    if INTERVAL not in rows:
        return None
    pairs = rows[INTERVAL].map(lambda v: (np.nan, np.nan) if v is None or np.isscalar(v) else tuple(v))
    low, high = np.array(pairs.tolist(), float).reshape(-1, 2).T
    truth = rows["true_stiffness_n_per_mm"].to_numpy(float)
    known = np.isfinite(low) & np.isfinite(high) & np.isfinite(truth)
    held = (low <= truth) & (truth <= high)
    return float(held[known].mean()) if known.any() else None


def _statuses(rows: pd.DataFrame):
    """How many trials ended in each status, as text ("converged 18, unconverged 2"); None without."""
    if "status" not in rows or rows["status"].isna().all():
        return None
    return ", ".join(f"{status} {n}" for status, n in rows["status"].value_counts().sort_index().items())


def _figures(rows: pd.DataFrame):
    error = rows["error_percent"].abs().dropna() if "error_percent" in rows else pd.Series(dtype=float)
    failed = int(rows["error"].notna().sum()) if "error" in rows else 0
    return {
        "trials": len(rows), "failed": failed,
        "median_abs_error_percent": float(error.median()) if len(error) else None,
        "p95_abs_error_percent": float(error.quantile(0.95)) if len(error) else None,
        "worst_abs_error_percent": float(error.max()) if len(error) else None,
        "interval_coverage": coverage(rows),
        "status": _statuses(rows),
    }


def summary_table(table: pd.DataFrame, by=None) -> pd.DataFrame:
    """One row per group (all rows as one group without group columns): the figures of the module
    docstring."""
    by = group_columns(table, by)
    if not by:
        return pd.DataFrame([_figures(table)])
    keyed = table.assign(**{c: table[c].map(_key) for c in by})
    out = [{**dict(zip(by, key if isinstance(key, tuple) else (key,))), **_figures(rows)}
           for key, rows in keyed.groupby(by, sort=True, dropna=False)]
    return pd.DataFrame(out)


def summary_text(summary: pd.DataFrame):
    """The summary table as aligned text (a dash where nothing was measured)."""
    return summary.to_string(index=False, na_rep="—", float_format=lambda v: f"{v:.4g}")


def _label(table, by):
    if not by:
        return pd.Series("all", index=table.index)
    return table[by].astype(str).agg(" ".join, axis=1)


def plot_error_distribution(table: pd.DataFrame, by):
    """Signed final error (%) of each group as a box plot with the trials over it."""
    labels = _label(table, by)
    groups = [(name, table.loc[labels == name, "error_percent"].dropna()) for name in sorted(labels.unique())]
    fig, ax = plt.subplots(figsize=(max(5, 0.6 * len(groups) + 2), 4))
    ax.boxplot([g for _, g in groups], showfliers=False)
    for i, (_, g) in enumerate(groups, start=1):
        ax.plot(np.full(len(g), i) + np.linspace(-0.15, 0.15, len(g)), g, ".", ms=3, alpha=0.5)
    ax.set_xticks(range(1, len(groups) + 1), [name for name, _ in groups], rotation=45, ha="right", fontsize=8)
    ax.set_ylabel("final error (%)")
    ax.set_title("error per " + (" × ".join(by) if by else "sweep"))
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def plot_error_against(table: pd.DataFrame, parameter, by):
    """|final error| (%) against one swept parameter, a series per group of the other group columns."""
    others = [c for c in by if c != parameter]
    labels = _label(table, others)
    fig, ax = plt.subplots(figsize=(6, 4))
    for name in sorted(labels.unique()):
        rows = table[labels == name].sort_values(parameter)
        many = rows[parameter].nunique() > MAX_GROUP_VALUES
        ax.plot(rows[parameter], rows["error_percent"].abs(), "." if many else "o-", label=name if others else None)
    ax.set_yscale("log")
    ax.set_xlabel(parameter)
    ax.set_ylabel("|final error| (%)")
    ax.grid(True, alpha=0.3)
    if others:
        ax.legend(fontsize=7, title=" ".join(others), title_fontsize=7)
    fig.tight_layout()
    return fig


def trial_scenario(table: pd.DataFrame, trial):
    """The YAML of one trial's scenario (``drake-leap simulate --scenario`` runs it again)."""
    if not {"trial", "scenario"} <= set(table):
        raise ValueError("the results have no trial scenarios (not a drake-leap sweep's table)")
    found = table.loc[table["trial"] == trial, "scenario"]
    if found.empty:
        raise ValueError(f"no trial {trial} in the results")
    return found.iloc[0]


def write_report(table: pd.DataFrame, directory, by=None):
    """Writes ``summary.csv``, ``summary.txt``, ``errors.png`` and one ``error_vs_<field>.png`` per swept
    numeric field to ``directory`` (created); returns (summary table, paths written)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    by = group_columns(table, by)
    summary = summary_table(table, by)
    paths = [directory / "summary.csv", directory / "summary.txt"]
    summary.to_csv(paths[0], index=False)
    paths[1].write_text(summary_text(summary) + "\n")
    if "error_percent" not in table:  # every trial failed, or none knew its true stiffness
        return summary, paths
    paths.append(directory / "errors.png")
    figures = [(paths[2], plot_error_distribution(table, [c for c in by if not _is_numeric(table[c])] or by))]
    for parameter in (p for p in swept(table) if _is_numeric(table[p])):
        paths.append(directory / f"error_vs_{parameter}.png")
        figures.append((paths[-1], plot_error_against(table, parameter, by)))
    for path, fig in figures:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return summary, paths
