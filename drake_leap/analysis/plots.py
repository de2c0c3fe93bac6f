"""Figures of runs: what a researcher wants to see first (the paper's Fig. 7 and Fig. 9).

Every function takes RunLogs (``runlog.read_log`` or ``runlog.as_run_log``) and returns the figure.
"""

import io
import shutil
import subprocess

import matplotlib.pyplot as plt
import numpy as np

from drake_leap.analysis.offline import scenario_of
from drake_leap.runlog import RunLog
from drake_leap.systems.estimator import EstimatorSettings

# Axis labels of the parameters a sweep varies (Scenario fields), with their units.
PARAMETER_LABELS = {
    "forgetting": "forgetting factor λ",
    "observer_gain": "observer gain K_O (1/s)",
    "rate_hz": "control rate (Hz)",
    "kp": "controller gain kp (1/s²)",
    "kd": "controller gain kd (1/s)",
    "depth_mm": "press depth (mm)",
    "duration_s": "press duration (s)",
}


def _true_stiffness_n_per_mm(log: RunLog):
    target = scenario_of(log).target()
    return None if target is None else target.stiffness_n_per_mm


def run_title(log: RunLog):
    """What was pressed: "mango (0.034 N/mm)", "custom object (0.05 N/mm)" or "unknown object"."""
    target = scenario_of(log).target()
    if target is None:
        return "unknown object"
    name = "custom object" if target.name == "custom" else target.name.replace("_", " ")
    return f"{name} ({target.stiffness_n_per_mm:g} N/mm)"


def estimate_n_per_mm(log: RunLog):
    """The online estimate, N/mm; nan before its first update (the covariance still at P₀: nothing
    learnt yet, and 0 there would read as an estimate)."""
    learnt = log["covariance"] < EstimatorSettings.initial_covariance
    return np.where(learnt, log["stiffness_n_per_m"] * 1e-3, np.nan)


def interval_band_n_per_mm(log: RunLog):
    """The RLS's 95 % interval per row, N/mm, clipped at 0 (a stiffness is never negative); nan where
    it is still unbounded (nothing learnt), so that the band starts where knowledge does."""
    low, high = log["stiffness_low_n_per_m"] * 1e-3, log["stiffness_high_n_per_m"] * 1e-3
    bounded = np.isfinite(low) & np.isfinite(high)
    return np.where(bounded, np.maximum(low, 0.0), np.nan), np.where(bounded, high, np.nan)


def status_changes(log: RunLog):
    """[(time s, what)]: the first row whose interval is within the scenario's precision (converged,
    as the summary judges it), and each change of the press governor's phase."""
    s, out = scenario_of(log), []
    k, (low, high) = log["stiffness_n_per_m"], (log["stiffness_low_n_per_m"], log["stiffness_high_n_per_m"])
    with np.errstate(invalid="ignore", divide="ignore"):
        within = np.isfinite(high - low) & (k > 0) & (0.5 * (high - low) <= 1e-2 * s.precision_percent * np.abs(k))
    if within.any():
        out.append((float(log["time_s"][np.argmax(within)]), f"within {s.precision_percent:g} %"))
    phase = np.nan_to_num(log["press_phase"], nan=0.0)
    names = {1: "force limit: held", 2: "precision reached: released"}
    for i in np.flatnonzero(np.diff(phase) != 0) + 1:
        out.append((float(log["time_s"][i]), names.get(int(phase[i]), f"phase {phase[i]:g}")))
    return out


def mark_status_changes(ax, log: RunLog):
    for t, what in status_changes(log):
        ax.axvline(t, color="grey", lw=0.8, ls="--")
        ax.annotate(what, (t, 1.0), xycoords=("data", "axes fraction"), rotation=90, va="top", ha="right", fontsize=7)


def plot_run(log: RunLog, title=None, cycle_n_per_mm=None):
    """Deformation, force and stiffness estimate against time (three stacked panels), the estimate
    with its 95 % band and where its status changed (``status_changes``); with
    ``cycle_n_per_mm`` (a press and release's estimate per row, ``offline.cycle_estimate_n_per_mm``)
    that estimate too, beside the log's RLS."""
    t = log["time_s"]
    fig, (ax_x, ax_f, ax_k) = plt.subplots(3, 1, sharex=True, figsize=(7, 7))
    ax_x.plot(t, log["deformation_m"] * 1e3, label="measured (forward kinematics)")
    if np.all(np.isfinite(log["true_deformation_m"])):
        ax_x.plot(t, log["true_deformation_m"] * 1e3, "--", label="true")
    ax_x.set_ylabel("deformation (mm)")
    ax_f.plot(t, log["observed_force_n"], label="observed (momentum observer)")
    if np.all(np.isfinite(log["true_force_n"])):
        ax_f.plot(t, log["true_force_n"], "--", label="true")
    ax_f.set_ylabel("pressing force (N)")
    if cycle_n_per_mm is not None:
        ax_k.plot(t, cycle_n_per_mm, label="cycle estimate (press and release: the run's)")
    ax_k.plot(t, estimate_n_per_mm(log), label="RLS estimate")
    low, high = interval_band_n_per_mm(log)
    ax_k.fill_between(t, low, high, alpha=0.2, label="its 95 % interval")
    mark_status_changes(ax_k, log)
    k_true = _true_stiffness_n_per_mm(log)
    if k_true is not None:
        ax_k.axhline(k_true, color="k", ls=":", label=f"true {k_true:g} N/mm")
        ax_k.set_ylim(0, 2 * k_true)
    ax_k.set_ylabel("stiffness (N/mm)")
    ax_k.set_xlabel("time (s)")
    for ax in (ax_x, ax_f, ax_k):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(title or run_title(log))
    fig.tight_layout()
    return fig


def plot_force_deformation(log: RunLog, fit=None, title=None):
    """Observed (and true) force against deformation, with a fitted line K·x + b (N/mm, N) if given."""
    fig, ax = plt.subplots(figsize=(5, 4))
    x = log["deformation_m"] * 1e3
    ax.plot(x, log["observed_force_n"], ".", ms=3, label="observed force")
    if np.all(np.isfinite(log["true_force_n"])):
        ax.plot(x, log["true_force_n"], "-", lw=1, label="true force")
    if fit is not None and fit[0] is not None:
        xs = np.linspace(0, x.max(), 2)
        ax.plot(xs, fit[0] * xs + fit[1], "k--", label=f"fit {fit[0]:.4f} N/mm")
    ax.set_xlabel("deformation (mm)")
    ax.set_ylabel("force (N)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or run_title(log))
    fig.tight_layout()
    return fig


def plot_objects(logs: dict):
    """Fig. 7: fingertip deformation and stiffness estimate over time, one curve per object, each
    estimate with its 95 % band."""
    fig, (ax_x, ax_k) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    for name, log in logs.items():
        line, = ax_x.plot(log["time_s"], log["deformation_m"] * 1e3, label=name)
        ax_k.plot(log["time_s"], estimate_n_per_mm(log), color=line.get_color())
        ax_k.fill_between(log["time_s"], *interval_band_n_per_mm(log), color=line.get_color(), alpha=0.15)
        k_true = _true_stiffness_n_per_mm(log)
        if k_true is not None:
            ax_k.axhline(k_true, color=line.get_color(), ls=":", lw=0.8)
    ax_x.set_ylabel("deformation (mm)")
    ax_k.set_ylabel("stiffness estimate (N/mm)")
    ax_k.set_ylim(0, 0.15)
    ax_k.set_xlabel("time (s)")
    ax_x.legend(fontsize=8, ncol=3)
    for ax in (ax_x, ax_k):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def plot_sweep_estimates(rows, parameter, title=None):
    """Each estimate over its truth, with its 95 % interval as a bar, against one scenario parameter
    (rows from ``experiments.studies``), per object; a row with no estimate is left out."""
    fig, ax = plt.subplots(figsize=(6, 3.5))
    names = list(dict.fromkeys(r["object"] for r in rows))
    for i, name in enumerate(names):
        mine = [r for r in rows if r["object"] == name and r["estimated_stiffness_n_per_mm"] is not None]
        k_true = np.array([r["true_stiffness_n_per_mm"] for r in mine])
        k = np.array([r["estimated_stiffness_n_per_mm"] for r in mine])
        low, high = (np.array([np.nan if b is None else b for b in bounds], float)
                     for bounds in zip(*[r["stiffness_interval_n_per_mm"] for r in mine]))
        x = np.array([r[parameter] for r in mine], float) * (1 + 0.01 * (i - len(names) / 2))  # side by side
        ax.errorbar(x, k / k_true, yerr=np.abs(np.vstack([k - low, high - k])) / k_true, fmt="o", ms=3,
                    capsize=2, label=name.replace("_", " "))
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel(PARAMETER_LABELS.get(parameter, parameter))
    ax.set_ylabel("estimate / truth (bars: 95 %)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or f"estimates against {PARAMETER_LABELS.get(parameter, parameter)}")
    fig.tight_layout()
    return fig


def half_width_percent(row):
    """A summary's 95 % half-width, % of its estimate; nan without a two-sided interval."""
    low, high = row["stiffness_interval_n_per_mm"]
    k = row["estimated_stiffness_n_per_mm"]
    return np.nan if None in (low, high, k) or not k else 100 * 0.5 * (high - low) / abs(k)


def plot_sweep(rows, parameter, title=None, settle=True):
    """Final error, beside the 95 % interval's half-width (dotted), and (with ``settle``) the deformation
    at which the estimate settled within 2 %, against one scenario parameter (rows from
    ``experiments.sweep``), per object."""
    label = PARAMETER_LABELS.get(parameter, parameter)
    fig, axes = plt.subplots(1, 2 if settle else 1, figsize=(9, 3.5) if settle else (5, 3.5), squeeze=False)
    ax_e = axes[0, 0]
    for name in dict.fromkeys(r["object"] for r in rows):
        mine = [r for r in rows if r["object"] == name]
        values = [r[parameter] for r in mine]
        line, = ax_e.plot(values, [np.nan if r["error_percent"] is None else abs(r["error_percent"]) for r in mine], "o-",
                          label=name.replace("_", " "))
        ax_e.plot(values, [half_width_percent(r) for r in mine], ":", color=line.get_color())  # what the interval allows
        if settle:
            axes[0, 1].plot(values, [np.nan if r["settle_deformation_mm"] is None else r["settle_deformation_mm"]
                                     for r in mine], "o-")
    ax_e.set_yscale("log")
    ax_e.set_ylabel("|final error| (%); dotted: the 95 % half-width")
    if settle:
        axes[0, 1].set_ylabel("deformation when settled within 2 % (mm)")
    for ax in axes[0]:
        ax.set_xlabel(label)
        ax.grid(True, alpha=0.3)
    ax_e.legend(fontsize=8)
    fig.suptitle(title or f"sensitivity to the {label}")
    fig.tight_layout()
    return fig


def plot_convergence(logs: dict, parameter, title=None):
    """|error| of the online estimate over time, one curve per value of ``parameter`` (``logs``:
    {value: RunLog} of one object, e.g. ``experiments.sweep(..., with_logs=True)[1][name]``)."""
    label = PARAMETER_LABELS.get(parameter, parameter)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for value, log in logs.items():
        k_true = _true_stiffness_n_per_mm(log)
        ax.plot(log["time_s"], 100 * np.abs(estimate_n_per_mm(log) - k_true) / k_true, label=f"{value:g}")
    ax.set_yscale("log")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("|estimate error| (%)")
    ax.grid(True, alpha=0.3)
    ax.legend(title=label, fontsize=8)
    ax.set_title(title or f"{run_title(next(iter(logs.values())))}: convergence against the {label}")
    fig.tight_layout()
    return fig


def draw_diagram(diagram, max_depth=1):
    """The diagram's block picture as Graphviz draws it (needs Graphviz's ``dot``: Debian's graphviz)."""
    dot = shutil.which("dot")
    if dot is None:
        raise RuntimeError("drawing a diagram needs Graphviz's `dot` program (apt-get install graphviz)")
    png = subprocess.run([dot, "-Tpng", "-Gdpi=80"], input=diagram.GetGraphvizString(max_depth=max_depth).encode(),
                         capture_output=True, check=True).stdout
    image = plt.imread(io.BytesIO(png), format="png")
    fig, ax = plt.subplots(figsize=(image.shape[1] / 80, image.shape[0] / 80))
    ax.imshow(image)
    ax.axis("off")
    fig.tight_layout()
    return fig


def plot_calibration(data, calibration, scenario):
    """Measured torque against the calibrated model on the free-space sweeps, per joint, both
    directions (up: moving in +q, down: −q), against the joint angle."""
    from drake_leap.calibration.routine import predicted_torque
    from drake_leap.systems.finger_model import JOINTS

    predicted = predicted_torque(data, calibration, scenario)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
    for i, (ax, name) in enumerate(zip(axes, JOINTS)):
        use = data["mask"][:, i]
        q, tau, v = data["state"][use, i], data["torque"][use, i], data["desired_velocity"][use, i]
        for sign, colour, label in ((1, "tab:red", "up"), (-1, "tab:blue", "down")):
            pick = np.sign(v) == sign
            ax.plot(q[pick], 1e3 * tau[pick], ".", ms=2, color=colour, alpha=0.4, label=f"measured, {label}")
            order = np.argsort(q[pick])
            ax.plot(q[pick][order], 1e3 * predicted[use, i][pick][order], "-", lw=1, color=colour, label=f"fit, {label}")
        ax.set_title(name)
        ax.set_xlabel("joint angle (rad)")
        ax.set_ylabel("torque reading (mN·m)")
        ax.legend(fontsize=7)
    fig.suptitle(f"calibration of {calibration.hand}: residual "
                 + ", ".join(f"{1e3 * r:.2f}" for r in calibration.residual_rms_nm) + " mN·m")
    return fig


def plot_model_loops(demo):
    """For each object model (``model_study.model_demo``), above: force against deformation (the true
    force, the observed one, the fitted model's prediction, and the lines of the paper's RLS estimate,
    its last, and of the true quasi-static stiffness); below: the same forces against time, where the
    press, the holds and the release show."""
    fig, axes = plt.subplots(2, len(demo), figsize=(3.6 * len(demo), 6.4), squeeze=False)
    for column, (model, run) in enumerate(demo.items()):
        summary, x, t = run["summary"], run["deformation_mm"], run["time_s"]
        fitted = f"fitted {summary['estimate_model'].replace('_', ' ')}"
        loop, history = axes[0][column], axes[1][column]
        loop.plot(run["true_deformation_mm"], run["true_force_n"], label="true force")
        loop.plot(x, run["observed_force_n"], ".", ms=2, label="observed")
        loop.plot(x, run["fitted_force_n"], "--", label=fitted)
        depth = np.linspace(0.0, np.max(x), 2)
        k_rls, k_true = run["rls_n_per_mm"][-1], summary["true_stiffness_n_per_mm"]
        loop.plot(depth, k_rls * depth, ":", label=f"paper's RLS K {k_rls:.4f} N/mm")
        loop.plot(depth, k_true * depth, "k:", lw=0.8, label=f"quasi-static K {k_true:.4f} N/mm")
        loop.set_title(model.replace("_", " "))
        loop.set_xlabel("deformation (mm)")
        loop.legend(fontsize=6)
        history.plot(t, run["true_force_n"], label="true force")
        history.plot(t, run["observed_force_n"], ".", ms=2, label="observed")
        history.plot(t, run["fitted_force_n"], "--", label=fitted)
        history.set_xlabel("time (s)")
    axes[0][0].set_ylabel("pressing force (N)")
    axes[1][0].set_ylabel("pressing force (N)")
    fig.tight_layout()
    return fig


def plot_grasp(trials: dict, title=None):
    """Pinch trials (``pinch.pinch_trial``, by label) over time: the squeeze both fingers' observers
    measure, and the object's height, from where the placing hand left it (mm)."""
    fig, (force_ax, height_ax) = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    for label, trial in trials.items():
        logs = trial["logs"]
        force_ax.plot(logs["time"], trial["squeeze_n"], label=f"{label}: {trial['estimate']['status']}")
        height = logs["object_state"][:, 6]
        height_ax.plot(logs["time"], 1e3 * (height - height[0]), label=label)
    force_ax.set_ylabel("squeeze (N)")
    height_ax.set_ylabel("object height (mm)")
    height_ax.set_xlabel("time (s)")
    height_ax.set_ylim(-30.0, 10.0)
    force_ax.legend()
    if title:
        fig.suptitle(title)
    return fig
