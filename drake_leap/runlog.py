"""Run logs: one CSV of the time series of a trial, with the scenario in the header.

Columns, at the control rate, SI units: time_s; q1..q3_rad; v1..v3_rad_per_s; tau1..tau3_nm (torque
measured); force_x_n, force_y_n (observed force of the object on the fingertip, finger plane of the hand
frame); observed_force_n (its pressing component along the squeeze axis); deformation_m (forward
kinematics of the measured angles); stiffness_n_per_m (online estimate); covariance; true_force_n and
true_deformation_m (simulation only; nan otherwise); stiffness_se_n_per_m, stiffness_low_n_per_m,
stiffness_high_n_per_m (the estimate's standard error and 95 % interval; inf before it has learnt);
press_phase (0 pressing, 1 held at the press force, 2 stopped at the precision); lateness_s (on
hardware: how late the tick ran against the wall clock; nan otherwise); reading_interval_s (on
hardware: the wall-clock time from the last tick's reading, which the observer integrated over; nan
otherwise). Two header lines start with '#' (the format, then
``# scenario: {...}`` the scenario as JSON), then the column names, then one row per control tick.
Each row holds what the ports showed at that tick, before the tick's discrete updates: the observer's
outputs (force) and the estimate are those of the previous tick; state, torque and deformation are now.
``numpy.loadtxt(path, delimiter=",", skiprows=3)`` or ``pandas.read_csv(path, comment="#")`` read it.

A pinch's log (``PINCH_HEADER``) has the same two header lines and the whole hand's readings instead,
by motor ID: time_s; q0..q15_rad; v0..v15_rad_per_s; tau0..tau15_nm (torque measured);
reading_interval_s (on a hand, each tick's measured length; nan simulated).
"""

import contextlib
import functools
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
COLUMNS_V2 = COLUMNS_V1 + ["stiffness_se_n_per_m", "stiffness_low_n_per_m", "stiffness_high_n_per_m", "press_phase",
                           "lateness_s"]
# v3: the hardware's measured interval between readings.
COLUMNS = COLUMNS_V2 + ["reading_interval_s"]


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
        logs.get("reading_interval", nan),
    ])


HEADER = "# drake_leap run log v3"
# The pinch's (docs/pinch.md): the whole hand's readings by motor ID, rad, rad/s and N·m (torque measured).
PINCH_HEADER = "# drake_leap pinch log v1"
PINCH_COLUMNS = (["time_s"] + [f"q{i}_rad" for i in range(16)] + [f"v{i}_rad_per_s" for i in range(16)]
                 + [f"tau{i}_nm" for i in range(16)] + ["reading_interval_s"])
# Older logs read with nan for the rest.
FORMATS = {"# drake_leap run log v1": COLUMNS_V1, "# drake_leap run log v2": COLUMNS_V2, HEADER: COLUMNS,
           PINCH_HEADER: PINCH_COLUMNS}


def pinch_table(logs, by_motor_id):
    """A pinch log's rows, (N, 50), from its logs (``time``, ``state`` in the hand plant's order,
    ``torque`` by motor ID, a hand's measured tick lengths ``interval``, nan without); ``by_motor_id``:
    the permutation P, q_by_id = P q."""
    P = np.asarray(by_motor_id)
    state, t = np.asarray(logs["state"]), np.asarray(logs["time"])
    interval = np.asarray(logs.get("interval", np.full(len(t), np.nan)), float)
    return np.hstack([t[:, None], state[:, :16] @ P.T, state[:, 16:] @ P.T, logs["torque"], interval[:, None]])


def pinch_log_writer(path, scenario, by_motor_id, recorded_on):
    """A ``LogWriter`` of a pinch's log (``PINCH_HEADER``; its scenario, as given, says where it was
    ``recorded_on``: "simulation" or "hardware")."""
    table = functools.partial(pinch_table, by_motor_id=by_motor_id)
    return LogWriter(path, scenario.as_given() | {"recorded_on": recorded_on}, table=table, header=PINCH_HEADER)


def pinch_logs(log, by_motor_id):
    """The logs (``time``, ``state`` in the hand plant's order, ``torque`` by motor ID) of a pinch
    ``RunLog``: what ``pinch.estimate.hand_estimate`` reads."""
    P = np.asarray(by_motor_id)
    q, v = (np.column_stack([log[f"{kind}{i}_{unit}"] for i in range(16)]) for kind, unit in (("q", "rad"), ("v", "rad_per_s")))
    return {"time": log["time_s"], "state": np.hstack([q @ P, v @ P]),
            "torque": np.column_stack([log[f"tau{i}_nm"] for i in range(16)]), "interval": log["reading_interval_s"]}


@dataclass
class RunLog:
    """A log read back: the scenario it was recorded with, and its columns by name (1-D arrays);
    ``kind``: "planar" (the finger's) or "pinch" (the whole hand's)."""

    path: str
    scenario: dict
    columns: dict
    kind: str = "planar"

    def __getitem__(self, name):
        return self.columns[name]


def start_log(path, scenario: dict, header=HEADER):
    """Starts the CSV (before a run, so that a bad path fails first): two header lines (format,
    scenario as JSON) and the column names."""
    with open(path, "w") as f:
        f.write(f"{header}\n# scenario: {json.dumps(scenario)}\n")
        f.write(",".join(FORMATS[header]) + "\n")


class LogError(OSError):
    """Writing the run log failed (full disk, removed folder, ...): the message names the file."""


class LogWriter:
    """Streams a run's rows into its log while it runs, so that a killed process keeps them.

    ``write(logs)`` appends the rows of ``logs`` (a ``Station.logs()``) not yet written, as whole
    lines flushed to the operating system, at most every ``interval_s`` of wall time (and always with
    ``final=True``): a SIGKILL or a crash loses at most that interval. A pinch's log: ``table`` makes
    its rows from its logs, under ``PINCH_HEADER``.
    """

    def __init__(self, path, scenario: dict, squeeze_axis_H=None, interval_s=0.1, table=None, header=HEADER):
        self.path, self.rows, self.interval_s = str(path), 0, float(interval_s)
        self._table = table or functools.partial(log_table, squeeze_axis_H=np.asarray(squeeze_axis_H))
        self._last = time.monotonic()
        self._file, self._whole = None, 0  # _whole: bytes of whole lines written
        self._attempt(lambda: start_log(path, scenario, header))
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
            text = "\n".join(",".join(f"{x:.17g}" for x in row) for row in self._table(new)) + "\n"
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



MAX_ROWS = 50_001  # one row per control tick and the first: limits.MAX_TICKS + 1
MAX_LINE_BYTES = 1 << 16
# nan where there is nothing to record (no truth on hardware, no lateness in simulation); the
# interval infinite before anything is learnt; every other value of a log is finite.
MAYBE_NAN = ("true_force_n", "true_deformation_m", "lateness_s", "reading_interval_s")  # a pinch's too
MAYBE_INFINITE = ("stiffness_se_n_per_m", "stiffness_low_n_per_m", "stiffness_high_n_per_m")


def read_log(path) -> RunLog:
    """Reads a run log (either format), checking it as it streams: the header first (so that a
    binary or endless file is refused at once), then each row.

    Raises:
        ValueError: naming the file, the line and the problem, for a missing, malformed, truncated
            or non-finite log, or one of more rows than a trial has.
    """
    try:
        with open(path, "rb") as f:
            scenario, columns = _read_header(f, path)
            pinch = columns is PINCH_COLUMNS
            rows = []
            for number, line in _lines(f, path, first=4, drop_cut=True):
                if len(rows) == MAX_ROWS:
                    raise ValueError(f"log {path}: more than {MAX_ROWS:,} rows, longer than any trial")
                rows.append(_row(line, path, number, columns))
    except OSError as e:
        raise ValueError(f"log {path}: {e.strerror}") from None
    if not rows:
        raise ValueError(f"log {path}: no samples")
    data = np.array(rows)
    _check_finite(data, path, columns)
    if np.any(np.diff(data[:, 0]) <= 0):
        raise ValueError(f"log {path}: times do not increase")
    found = {name: data[:, i] for i, name in enumerate(columns)}
    if pinch:
        return RunLog(str(path), scenario, found, kind="pinch")
    return RunLog(str(path), scenario, {name: found.get(name, np.full(len(data), np.nan)) for name in COLUMNS})


def _lines(f, path, first, drop_cut=False):
    """(line number, text) of the binary file ``f`` from its current line on, each checked for length
    and UTF-8. ``drop_cut``: a last line without its newline is left out, the rows before it whole (a
    run killed mid-write cuts the batch it was writing: even one write to a file can stop part way)."""
    for number, raw in enumerate(iter(lambda: f.readline(MAX_LINE_BYTES + 1), b""), start=first):
        if len(raw) > MAX_LINE_BYTES:
            raise ValueError(f"log {path}, line {number}: longer than {MAX_LINE_BYTES // 1024} KB (not a run log?)")
        if drop_cut and not raw.endswith(b"\n"):  # only the last line can lack it
            return
        try:
            yield number, raw.decode("utf-8").rstrip("\r\n")
        except UnicodeDecodeError:
            raise ValueError(f"log {path}, line {number}: not text (not a run log?)") from None


def _read_header(f, path):
    """Checks the three header lines; returns the scenario (a dict) and the format's columns."""
    first = f.readline(max(map(len, FORMATS)) + 2).rstrip(b"\r\n").decode("utf-8", "replace")
    if first not in FORMATS:
        raise ValueError(f"log {path}: not a drake_leap run log (no '{HEADER}' or '{PINCH_HEADER}' header)")
    header = [line for _, line in zip(range(2), _lines(f, path, first=2))]
    if len(header) < 2 or not header[0][1].startswith("# scenario: "):
        raise ValueError(f"log {path}: truncated in its header")
    try:
        scenario = json.loads(header[0][1][len("# scenario: "):])
    except json.JSONDecodeError as e:
        raise ValueError(f"log {path}, line 2: unreadable scenario ({e.msg})") from None
    if not isinstance(scenario, dict):
        kind = {list: "an array", str: "a string", bool: "true or false"}.get(type(scenario), "a number or null")
        raise ValueError(f"log {path}, line 2: the scenario is {kind}, not a JSON object")
    if header[1][1].split(",") != FORMATS[first]:
        raise ValueError(f"log {path}, line 3: columns are not those of a drake_leap run log")
    return scenario, FORMATS[first]


def _row(line, path, number, columns):
    fields = line.split(",")
    if len(fields) != len(columns):
        raise ValueError(f"log {path}, line {number}: {len(fields)} of {len(columns)} values (truncated?)")
    try:
        return [float(x) for x in fields]
    except ValueError:
        raise ValueError(f"log {path}, line {number}: a value is not a number") from None


def _check_finite(data, path, columns):
    """Every value finite, except ``MAYBE_NAN``'s nan and ``MAYBE_INFINITE``'s infinities."""
    bad = ~np.isfinite(data)
    for i, name in enumerate(columns):
        if name in MAYBE_NAN:
            bad[:, i] = np.isinf(data[:, i])
        elif name in MAYBE_INFINITE:
            bad[:, i] = np.isnan(data[:, i])
    if bad.any():
        row, column = np.argwhere(bad)[0]
        raise ValueError(f"log {path}, line {row + 4}: {columns[column]} is {data[row, column]} (a log's values must be finite)")


def as_run_log(logs, squeeze_axis_H, scenario: dict, path="") -> RunLog:
    """The in-memory RunLog of a run's Station.logs(), as if written and read back."""
    return RunLog(path, scenario, dict(zip(COLUMNS, log_table(logs, squeeze_axis_H).T)))
