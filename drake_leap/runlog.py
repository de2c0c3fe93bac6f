"""Run logs: one CSV of the time series of a trial, with the scenario in the header.

Columns, at the control rate, SI units: time_s; q1..q3_rad; v1..v3_rad_per_s; tau1..tau3_nm (torque
measured); force_x_n, force_y_n (observed force of the object on the fingertip, finger plane of the hand
frame); observed_force_n (its pressing component along the squeeze axis); deformation_m (forward
kinematics of the measured angles); stiffness_n_per_m (online estimate); covariance; true_force_n and
true_deformation_m (simulation only; nan otherwise); stiffness_se_n_per_m, stiffness_low_n_per_m,
stiffness_high_n_per_m (the estimate's standard error and 95 % interval; inf before it has learnt);
press_phase (0 pressing, 1 held at the press force, 2 stopped at the precision); lateness_s (on
hardware: how late the tick ran against the wall clock; nan otherwise). Two header lines start with '#' (the format, then
``# scenario: {...}`` the scenario as JSON), then the column names, then one row per control tick.
Each row holds what the ports showed at that tick, before the tick's discrete updates: the observer's
outputs (force) and the estimate are those of the previous tick; state, torque and deformation are now.
``numpy.loadtxt(path, delimiter=",", skiprows=3)`` or ``pandas.read_csv(path, comment="#")`` read it.
"""

import contextlib
import json
import os
import time
from dataclasses import dataclass

import numpy as np

COLUMNS_V1 = (
    ["time_s"] + [f"q{i}_rad" for i in (1, 2, 3)] + [f"v{i}_rad_per_s" for i in (1, 2, 3)]
    + [f"tau{i}_nm" for i in (1, 2, 3)]
    + ["force_x_n", "force_y_n", "observed_force_n", "deformation_m", "stiffness_n_per_m", "covariance",
       "true_force_n", "true_deformation_m"]
)
# v2: the estimate's interval, the press phase and the hardware's lateness of each tick.
COLUMNS = COLUMNS_V1 + ["stiffness_se_n_per_m", "stiffness_low_n_per_m", "stiffness_high_n_per_m", "press_phase",
                        "lateness_s"]


def log_table(logs, squeeze_axis_H):
    """The log's rows as an (N, len(COLUMNS)) array from Station.logs(); NaN where there is no truth."""
    n = len(logs["time"])
    nan = np.full((n, 1), np.nan)
    observed = -(logs["tip_force"] @ np.asarray(squeeze_axis_H))[:, None]
    return np.hstack([
        logs["time"][:, None], logs["state"], logs["torque_measured"], logs["tip_force"], observed,
        logs["deformation"], logs["stiffness"], logs["covariance"],
        logs.get("true_contact_force", nan), logs.get("true_deformation", nan),
        logs["stiffness_standard_error"], logs["stiffness_interval"], logs["press_phase"], logs.get("lateness", nan),
    ])


HEADER = "# drake_leap run log v2"
FORMATS = {"# drake_leap run log v1": COLUMNS_V1, HEADER: COLUMNS}  # v1 logs read with nan for the rest


@dataclass
class RunLog:
    """A log read back: the scenario it was recorded with, and its columns by name (1-D arrays)."""

    path: str
    scenario: dict
    columns: dict

    def __getitem__(self, name):
        return self.columns[name]


def start_log(path, scenario: dict):
    """Starts the CSV (before a run, so that a bad path fails first): two header lines (format,
    scenario as JSON) and the column names."""
    with open(path, "w") as f:
        f.write(f"{HEADER}\n# scenario: {json.dumps(scenario)}\n")
        f.write(",".join(COLUMNS) + "\n")


def append_rows(path, rows):
    """Appends rows at full double precision (so that offline replays reproduce the online numbers)."""
    with open(path, "a") as f:
        np.savetxt(f, rows, delimiter=",", fmt="%.17g")


class LogError(OSError):
    """Writing the run log failed (full disk, removed folder, ...): the message names the file."""


class LogWriter:
    """Streams a run's rows into its log while it runs, so that a killed process keeps them.

    ``write(logs)`` appends the rows of ``logs`` (a ``Station.logs()``) not yet written, as whole
    lines flushed to the operating system, at most every ``interval_s`` of wall time (and always with
    ``final=True``): a SIGKILL or a crash loses at most that interval.
    """

    def __init__(self, path, scenario: dict, squeeze_axis_H, interval_s=0.1):
        self.path, self.rows, self.interval_s = str(path), 0, float(interval_s)
        self._axis = np.asarray(squeeze_axis_H)
        self._last = time.monotonic()
        self._file, self._whole = None, 0  # _whole: bytes of whole lines written
        self._attempt(lambda: start_log(path, scenario))
        self._file = self._attempt(lambda: open(path, "a"))
        self._whole = self._file.tell()

    def due(self):
        """Whether ``interval_s`` has passed since the last write (so that a write would append)."""
        return self._file is not None and time.monotonic() - self._last >= self.interval_s

    def write(self, logs, final=False):
        """Appends the new rows (if ``final``, or if ``interval_s`` has passed since the last write).

        Raises:
            LogError: the file cannot be written (it is then closed; later calls do nothing).
        """
        if self._file is None or not (final or self.due()):
            return
        new = {name: series[self.rows:] for name, series in logs.items()}
        if len(new["time"]):
            text = "\n".join(",".join(f"{x:.17g}" for x in row) for row in log_table(new, self._axis)) + "\n"
            self._attempt(lambda: (self._file.write(text), self._file.flush()))
            self.rows += len(new["time"])
        self._last = time.monotonic()
        if final:
            self._attempt(self._file.close)
            self._file = None

    def _attempt(self, action):
        try:
            result = action()
        except OSError as e:
            if self._file is not None:
                with contextlib.suppress(OSError, ValueError):
                    self._file.close()
                self._file = None
                with contextlib.suppress(OSError):  # a partly written line goes: the log stays whole
                    os.truncate(self.path, self._whole)
            raise LogError(f"log {self.path}: {e.strerror or e}") from None
        if self._file is not None and not self._file.closed:
            self._whole = self._file.tell()
        return result



def read_log(path) -> RunLog:
    """Reads a run log, checking it whole.

    Raises:
        ValueError: naming the file, the line and the problem, for a missing, malformed or truncated log.
    """
    try:
        with open(path) as f:
            lines = f.read().splitlines()
    except OSError as e:
        raise ValueError(f"log {path}: {e.strerror}") from None
    if not lines or lines[0] not in FORMATS:
        raise ValueError(f"log {path}: not a drake_leap run log (no '{HEADER}' header)")
    columns = FORMATS[lines[0]]
    if len(lines) < 3 or not lines[1].startswith("# scenario: "):
        raise ValueError(f"log {path}: truncated in its header")
    try:
        scenario = json.loads(lines[1][len("# scenario: "):])
    except json.JSONDecodeError as e:
        raise ValueError(f"log {path}, line 2: unreadable scenario ({e.msg})") from None
    if lines[2].split(",") != columns:
        raise ValueError(f"log {path}, line 3: columns are not those of a drake_leap run log")
    rows = []
    for number, line in enumerate(lines[3:], start=4):
        fields = line.split(",")
        if len(fields) != len(columns):
            raise ValueError(f"log {path}, line {number}: {len(fields)} of {len(columns)} values (truncated?)")
        try:
            rows.append([float(x) for x in fields])
        except ValueError:
            raise ValueError(f"log {path}, line {number}: a value is not a number") from None
    if not rows:
        raise ValueError(f"log {path}: no samples")
    data = np.array(rows)
    if np.any(np.diff(data[:, 0]) <= 0):
        raise ValueError(f"log {path}: times do not increase")
    found = {name: data[:, i] for i, name in enumerate(columns)}
    return RunLog(str(path), scenario, {name: found.get(name, np.full(len(data), np.nan)) for name in COLUMNS})


def as_run_log(logs, squeeze_axis_H, scenario: dict, path="") -> RunLog:
    """The in-memory RunLog of a run's Station.logs(), as if written and read back."""
    return RunLog(path, scenario, dict(zip(COLUMNS, log_table(logs, squeeze_axis_H).T)))
