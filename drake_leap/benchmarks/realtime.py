"""``drake-leap bench --realtime-pairs``: ``emulate`` and ``run`` in real time, as a user runs them,
beside busy loops and behind a slow USB adapter; what each pair ended with."""

import json
import os
import subprocess
import sys
import tempfile

OBJECTS = ("tomato", "lemon", "mango", "orange", "potato", "sponge_ball")
# Within this |error| a completed pair counts as right: the bar for each hand.
WITHIN_PERCENT = {"ideal": 2.0, "realistic": 3.0}
OUTCOMES = ("within", "beyond", "refused_at_start_up", "late", "safety_limit", "other")


def realistic_calibrations(seeds, folder):
    """Each realistic hand ``seeds`` calibrated as the README's recipe does it, through the bus
    (``calibrate --port`` on the lock-step emulator: a calibration is done once, on a quiet machine,
    and the hand checks it was made on itself); {seed: calibration file in ``folder``}.

    Raises:
        ValueError: a hand whose calibration failed, naming it and the line it failed with.
    """
    from tqdm import tqdm

    from drake_leap.analysis.realistic import REFERENCE_N_PER_MM

    reference, paths = f"{REFERENCE_N_PER_MM:g}", {}
    for seed in tqdm(list(seeds), unit="calibration", file=sys.stderr, disable=None):
        paths[seed] = os.path.join(folder, f"hand_{seed}.yaml")
        emulate = ["--hand", "realistic", "--seed", str(seed), "--lockstep", "--free-space", "--then-reference", reference]
        out = with_emulator(emulate, ["calibrate", "--reference-stiffness", reference, "-o", paths[seed]])
        if out.returncode != 0:
            last = (out.stderr.strip().splitlines() or [f"exit {out.returncode}"])[-1]
            raise ValueError(f"hand {seed}'s calibration failed: {last}")
    return paths


def with_emulator(emulate_args, client_args, timeout=180):
    """``drake-leap emulate`` with ``emulate_args``, and the ``client_args`` command given its port
    (``--port``); the client's CompletedProcess."""
    command = [sys.executable, "-m", "drake_leap"]
    emulator = subprocess.Popen([*command, "emulate", *emulate_args], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        port = emulator.stdout.readline().strip()
        return subprocess.run([*command, *client_args[:1], "--port", port, *client_args[1:]], capture_output=True, text=True,
                              timeout=timeout, stdin=subprocess.DEVNULL)
    finally:
        emulator.terminate()
        emulator.wait(timeout=10)


def outcome(pair, within_percent):
    """Which of ``OUTCOMES`` a pair's row (its error, or the line it stopped or was refused with) is."""
    stopped = pair["stopped"]
    if stopped is None:
        return "within" if abs(pair["error_percent"]) <= within_percent else "beyond"
    if "a read takes" in stopped:
        return "refused_at_start_up"
    return "late" if "loop is late" in stopped else "safety_limit" if "limit" in stopped else "other"


def truth_inside(summary):
    """Whether a completed run's 95 % interval holds the true stiffness (an open bound holds all on
    its side); None without an interval or a truth."""
    interval, truth = summary.get("stiffness_interval_n_per_mm"), summary.get("true_stiffness_n_per_mm")
    if not interval or truth is None or interval == [None, None]:
        return None
    return (interval[0] is None or interval[0] <= truth) and (interval[1] is None or truth <= interval[1])


def run_pair(name, emulate_args, run_args):
    """One ``emulate`` (real time, on a pty) and ``run --port`` against it; the pair's row."""
    out = with_emulator(["--object", name, *emulate_args], ["run", "--object", name, "--json", *run_args])
    summary = json.loads(out.stdout.splitlines()[0]) if out.stdout.strip() else {}
    return {"object": name, "error_percent": summary.get("error_percent"), "status": summary.get("status"),
            "interval_n_per_mm": summary.get("stiffness_interval_n_per_mm"),
            "truth_inside": truth_inside(summary) if out.returncode == 0 else None,
            "late_ticks": summary.get("late_ticks"), "max_lateness_ms": summary.get("max_lateness_ms"),
            "stopped": (out.stderr.strip() or f"exit {out.returncode}") if out.returncode else None}


def realtime_pairs(pairs=20, objects=OBJECTS, busy=1, usb_ms=(0.0, 0.0), hand="ideal"):
    """``pairs`` real-time ``emulate`` + ``run`` pairs over ``objects``, beside ``busy`` processes that
    each keep a core busy (``while True: pass``), the emulator's replies ``usb_ms`` = (latency, jitter)
    late. ``hand`` "realistic": pair k is realistic hand k + 1, calibrated before the busy loops start
    (``realistic_calibrations``), and run with its calibration (the real-motor loop, 100 Hz).

    Returns:
        dict: counts of ``OUTCOMES`` (within ``WITHIN_PERCENT[hand]``), and per pair the object, error
        % or stop line, status, late ticks and the largest lateness, ms.
    """
    from tqdm import tqdm

    usb = ["--usb-latency-ms", f"{usb_ms[0]:g}", "--usb-jitter-ms", f"{usb_ms[1]:g}"]
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        calibrations = realistic_calibrations(range(1, pairs + 1), folder) if hand == "realistic" else {}
        burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(int(busy))]
        try:
            for k in tqdm(range(pairs), unit="pair", file=sys.stderr, disable=None):
                if hand == "realistic":
                    emulate, run = ["--hand", "realistic", "--seed", str(k + 1)], ["--calibration", calibrations[k + 1]]
                else:
                    emulate, run = ["--seed", str(k)], []
                rows.append(run_pair(objects[k % len(objects)], [*emulate, *usb], run))
        finally:
            for burner in burners:
                burner.kill()
                burner.wait()
    within = WITHIN_PERCENT[hand]
    counts = {key: 0 for key in OUTCOMES}
    for row in rows:
        counts[outcome(row, within)] += 1
    completed = [row["truth_inside"] for row in rows if row["truth_inside"] is not None]
    return {"pairs": pairs, "hand": hand, "within_percent": within, "busy_loops": int(busy), "usb_latency_ms": usb_ms[0],
            "usb_jitter_ms": usb_ms[1], "counts": counts, "truth_inside": [sum(completed), len(completed)], "outcomes": rows}


def realtime_text(result):
    """``realtime_pairs``'s result as the one line ``bench --realtime-pairs`` prints."""
    usb = (f", replies {result['usb_latency_ms']:g} ms late (+ up to {result['usb_jitter_ms']:g} ms)"
           if result["usb_latency_ms"] or result["usb_jitter_ms"] else "")
    names = {"within": f"within {result['within_percent']:g} %", "beyond": f"beyond {result['within_percent']:g} %"}
    return (f"{result['pairs']} real-time emulate + run pairs, the {result['hand']} hand, {result['busy_loops']} busy "
            f"loops beside them{usb}: " + ", ".join(f"{n} {names.get(k, k.replace('_', ' '))}" for k, n in result["counts"].items())
            + "; the truth inside the 95 % interval in {} of the {} that completed".format(*result["truth_inside"]))
