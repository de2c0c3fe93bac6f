"""The report of a sweep's results table: per-group accuracy figures and the plots people ask for first.

Groups are the swept scenario fields with few values (the grid's: object, forgetting, ...), or any
columns given; a field sampled over many values is plotted against, not grouped by. Each group's
figures: trials, failed, median, 95th percentile and worst |error| (%), the fraction of stiffness
intervals (the summary's ``stiffness_interval_n_per_mm``) that hold the true stiffness with its Wilson
95 % interval, the intervals' median half-width (% of the estimate), the share ``converged`` and the
share converged but wrong (the truth outside, or |error| beyond the precision), and how many trials
ended in each status. A hand's ``seed`` is a name, not a quantity: it is grouped and plotted by, never
plotted against.
"""

import re
from dataclasses import fields
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from drake_leap.scenario import Scenario

MAX_GROUP_VALUES = 12  # a swept field with more distinct values is a continuous parameter
CATEGORICAL = ("seed",)  # numbers that name things: another seed is another hand, not a larger one
INTERVAL = "stiffness_interval_n_per_mm"  # the summary's [low, high]


def fmt(value, spec):
    """``format(value, spec)``, or a dash for None (a value not measured), as wide as the spec asks."""
    if value is None:
        align, width = re.match(r"([<>^]?)(\d*)", spec).groups()
        return format("—", f"{align or '>'}{width}")
    return format(value, spec)


def _key(value):
    """A cell as something hashable (lists become tuples), for counting and grouping."""
    return tuple(value) if isinstance(value, (list, np.ndarray)) else value


def swept(table: pd.DataFrame):
    """The scenario fields that take more than one value in the table, in the scenario's order."""
    names = [f.name for f in fields(Scenario) if f.name in table]
    return [name for name in names if table[name].map(_key).nunique(dropna=False) > 1]


def _is_numeric(column: pd.Series):
    """A quantity to plot against: numbers, but not booleans nor numbers that name things (``CATEGORICAL``)."""
    return (pd.api.types.is_numeric_dtype(column) and not pd.api.types.is_bool_dtype(column)
            and column.name not in CATEGORICAL)


def group_columns(table: pd.DataFrame, by=None):
    """The columns to group by: ``by`` (checked), or the swept fields with at most MAX_GROUP_VALUES values."""
    if by:
        missing = [c for c in by if c not in table]
        if missing:
            raise ValueError(f"no column '{missing[0]}' in the results (columns: {', '.join(table.columns)})")
        return list(by)
    return [c for c in swept(table) if table[c].map(_key).nunique(dropna=False) <= MAX_GROUP_VALUES]


def wilson_interval(successes, trials, z=1.96):
    """The Wilson score interval of a proportion (low, high); (nan, nan) with no trials."""
    if trials == 0:
        return float("nan"), float("nan")
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * np.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    return float(centre - half), float(centre + half)


def intervals(rows: pd.DataFrame):
    """(low, high) N/mm per row, nan where a row has none or an open bound (null in JSON)."""
    def pair(v):
        if v is None or np.isscalar(v):
            return (np.nan, np.nan)
        return tuple(np.nan if b is None else b for b in v)

    return np.array(rows[INTERVAL].map(pair).tolist(), float).reshape(-1, 2).T


def coverage(rows: pd.DataFrame):
    """Fraction of the rows' stiffness intervals that hold the true stiffness (None without intervals);
    an open upper bound (stiffer than measurable) holds any truth above its lower bound."""
    if INTERVAL not in rows:
        return None
    held, known = _held(rows)
    return float(held[known].mean()) if known.any() else None


def _held(rows: pd.DataFrame):
    low, high = intervals(rows)
    truth = rows["true_stiffness_n_per_mm"].to_numpy(float)
    high = np.where(np.isfinite(low) & np.isnan(high), np.inf, high)
    known = np.isfinite(low) & ~np.isnan(high) & np.isfinite(truth)
    return (low <= truth) & (truth <= high), known


def _estimates(rows: pd.DataFrame):
    """The estimates, N/mm: the column, else the truth and the error, else nan."""
    if "estimated_stiffness_n_per_mm" in rows:
        return rows["estimated_stiffness_n_per_mm"].to_numpy(float)
    if {"error_percent", "true_stiffness_n_per_mm"} <= set(rows):
        return rows["true_stiffness_n_per_mm"].to_numpy(float) * (1 + rows["error_percent"].to_numpy(float) / 100)
    return np.full(len(rows), np.nan)


def interval_figures(rows: pd.DataFrame):
    """Coverage with its Wilson 95 % interval, median half-width (% of the estimate), the share
    converged and the share converged but wrong; None for each that cannot be measured."""
    out = {"coverage_wilson_low": None, "coverage_wilson_high": None, "median_half_width_percent": None,
           "converged_share": None, "converged_wrong_share": None}
    if INTERVAL not in rows or "true_stiffness_n_per_mm" not in rows:
        return out
    held, known = _held(rows)
    out["coverage_wilson_low"], out["coverage_wilson_high"] = wilson_interval(int(held[known].sum()), int(known.sum()))
    low, high = intervals(rows)
    k = _estimates(rows)
    with np.errstate(invalid="ignore", divide="ignore"):
        half = 100 * 0.5 * (high - low) / np.abs(k)
    half = half[np.isfinite(half)]
    out["median_half_width_percent"] = float(np.median(half)) if half.size else None
    if "status" in rows and len(rows):
        converged = (rows["status"] == "converged").to_numpy()
        precision = rows["precision_percent"].to_numpy(float) if "precision_percent" in rows else np.full(len(rows), 2.0)
        error = rows["error_percent"].abs().to_numpy(float) if "error_percent" in rows else np.full(len(rows), np.nan)
        wrong = converged & known & (~held | (error > precision))
        out["converged_share"] = float(converged.mean())
        out["converged_wrong_share"] = float(wrong.sum() / converged.sum()) if converged.any() else 0.0
    return out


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
        **interval_figures(rows),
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


def plot_estimates(table: pd.DataFrame, by):
    """Each trial's estimate over its truth (ratio), with its 95 % interval as a bar, trials side by
    side per group (a categorical axis), the truth at 1; a trial whose interval misses it in red."""
    rows = table[table["true_stiffness_n_per_mm"].notna()] if "true_stiffness_n_per_mm" in table else table.iloc[:0]
    labels = _label(rows, by).to_numpy()
    order = np.argsort(labels, kind="stable")
    rows, labels = rows.iloc[order], labels[order]
    truth = rows["true_stiffness_n_per_mm"].to_numpy(float)
    k = _estimates(rows)
    low, high = intervals(rows) if INTERVAL in rows else (np.full(len(rows), np.nan),) * 2
    held, _ = _held(rows) if INTERVAL in rows else (np.ones(len(rows), bool), None)
    fig, ax = plt.subplots(figsize=(max(6, 0.12 * len(rows) + 2), 4))
    x = np.arange(len(rows))
    for colour, mask in (("tab:blue", held), ("tab:red", ~held)):
        ax.errorbar(x[mask], (k / truth)[mask], yerr=np.abs(np.vstack([k - low, high - k]) / truth)[:, mask],
                    fmt="o", ms=3, color=colour, ecolor=colour, elinewidth=0.8, label=None)
    ax.axhline(1.0, color="k", lw=0.8)
    starts = [i for i in range(len(labels)) if i == 0 or labels[i] != labels[i - 1]]
    ax.set_xticks(starts, [labels[i] for i in starts], rotation=45, ha="right", fontsize=7)
    ax.set_ylabel("estimate / truth (bars: 95 % interval)")
    ax.set_title("estimates against the truth; red: interval misses it")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def plot_intervals_and_status(summary: pd.DataFrame, by):
    """Per group: coverage with its Wilson interval, median half-width, and the status mix."""
    names = _label(summary, by).tolist()
    x = np.arange(len(summary))
    fig, (ax_c, ax_w, ax_s) = plt.subplots(1, 3, figsize=(max(9, 0.9 * len(names) + 6), 4))
    cover = summary["interval_coverage"].astype(float).to_numpy()
    lo, hi = (summary[c].astype(float).to_numpy() for c in ("coverage_wilson_low", "coverage_wilson_high"))
    ax_c.errorbar(x, 100 * cover, yerr=100 * np.abs(np.vstack([cover - lo, hi - cover])), fmt="o")
    ax_c.axhline(95, color="k", ls=":", lw=0.8)
    ax_c.set_ylabel("truth inside the 95 % interval (%)")
    ax_w.bar(x, summary["median_half_width_percent"].astype(float).to_numpy())
    ax_w.set_ylabel("median half-width (% of the estimate)")
    counts = [dict(item.rsplit(" ", 1) for item in (text or "").split(", ") if item) for text in summary["status"]]
    bottom = np.zeros(len(summary))
    for status in sorted({k for c in counts for k in c}):
        n = np.array([int(c.get(status, 0)) for c in counts], float)
        ax_s.bar(x, n, bottom=bottom, label=status)
        bottom += n
    ax_s.set_ylabel("trials by status")
    ax_s.legend(fontsize=7)
    for ax in (ax_c, ax_w, ax_s):
        ax.set_xticks(x, names, rotation=45, ha="right", fontsize=7)
        ax.grid(True, alpha=0.3)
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
    """Writes ``summary.csv``, ``summary.txt``, ``errors.png``, ``estimates.png`` (estimate against truth,
    interval bars), ``intervals.png`` (coverage, width and status mix per group) and one
    ``error_vs_<field>.png`` per swept numeric field to ``directory`` (created); returns (summary table,
    paths written)."""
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
    if INTERVAL in table:
        paths += [directory / "estimates.png", directory / "intervals.png"]
        figures += [(paths[-2], plot_estimates(table, by)), (paths[-1], plot_intervals_and_status(summary, by))]
    for parameter in (p for p in swept(table) if _is_numeric(table[p])):
        paths.append(directory / f"error_vs_{parameter}.png")
        figures.append((paths[-1], plot_error_against(table, parameter, by)))
    for path, fig in figures:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return summary, paths
