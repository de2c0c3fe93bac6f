"""Run logs: one CSV of the time series of a trial, with the scenario in the header.

Columns, at the control rate, SI units: time_s; q1..q3_rad; v1..v3_rad_per_s; tau1..tau3_nm (torque
measured); force_x_n, force_y_n (observed force of the object on the fingertip, finger plane of the hand
frame); observed_force_n (its pressing component along the squeeze axis); deformation_m (forward
kinematics of the measured angles); stiffness_n_per_m (online estimate); covariance; true_force_n and
true_deformation_m (simulation only; empty otherwise). Lines starting with '#' are the header:
``numpy.loadtxt(path, delimiter=",", skiprows=...)`` or ``pandas.read_csv(path, comment="#")`` read it.
"""

import json

import numpy as np

COLUMNS = (
    ["time_s"] + [f"q{i}_rad" for i in (1, 2, 3)] + [f"v{i}_rad_per_s" for i in (1, 2, 3)]
    + [f"tau{i}_nm" for i in (1, 2, 3)]
    + ["force_x_n", "force_y_n", "observed_force_n", "deformation_m", "stiffness_n_per_m", "covariance",
       "true_force_n", "true_deformation_m"]
)


def log_table(logs, squeeze_axis_H):
    """The log's rows as an (N, len(COLUMNS)) array from Station.logs(); NaN where there is no truth."""
    n = len(logs["time"])
    nan = np.full((n, 1), np.nan)
    observed = -(logs["tip_force"] @ np.asarray(squeeze_axis_H))[:, None]
    return np.hstack([
        logs["time"][:, None], logs["state"], logs["torque_measured"], logs["tip_force"], observed,
        logs["deformation"], logs["stiffness"], logs["covariance"],
        logs.get("true_contact_force", nan), logs.get("true_deformation", nan),
    ])


def write_log(path, rows, scenario: dict):
    """Writes the CSV: a header line with the scenario as JSON, the column names, the rows."""
    with open(path, "w") as f:
        f.write(f"# drake_leap run log; scenario: {json.dumps(scenario)}\n")
        f.write(",".join(COLUMNS) + "\n")
        np.savetxt(f, rows, delimiter=",", fmt="%.10g")
