"""Measurements for ``drake-leap bench``: medians, since these machines are shared and noisy."""

import statistics
import time
from dataclasses import replace

import numpy as np

from drake_leap.scenario import Scenario
from drake_leap.station import make_diagram, make_simulator
from drake_leap.trials import simulate


def trial_real_time_factor(repeats, scenario=None):
    """Simulated seconds per wall second of one whole trial (building the diagram included)."""
    scenario = scenario or Scenario()
    walls = [simulate(scenario)[0]["wall_time_s"] for _ in range(repeats)]
    wall = statistics.median(walls)
    return {"median": scenario.end_time / wall, "wall_median_s": wall}


def control_tick_cost(ticks=300, scenario=None):
    """Median wall time of one control tick's work, µs: the controller's computation (inverse dynamics,
    compensation, saturation), the observer's update and the RLS update, in contact mid-squeeze."""
    scenario = scenario or Scenario()
    station = make_diagram(scenario)
    simulator = make_simulator(station)
    simulator.AdvanceTo(scenario.duration_s / 2)
    root = simulator.get_mutable_context()
    diagram = station.diagram
    finger = diagram.GetSubsystemByName("simulated_finger")
    plant = finger.GetSubsystemByName("plant")
    plant_context = plant.GetMyMutableContextFromRoot(root)
    x0 = plant.GetPositionsAndVelocities(plant_context)
    controller = diagram.GetSubsystemByName("controller")
    observer = diagram.GetSubsystemByName("momentum_observer")
    estimator = diagram.GetSubsystemByName("stiffness_estimator")
    contexts = [s.GetMyContextFromRoot(root) for s in (controller, observer, estimator)]
    work = {
        "controller": lambda: controller.get_output_port().Eval(contexts[0]),
        "observer": lambda: observer.EvalUniquePeriodicDiscreteUpdate(contexts[1]),
        "estimator": lambda: estimator.EvalUniquePeriodicDiscreteUpdate(contexts[2]),
    }
    samples = {name: [] for name in work}
    rng = np.random.default_rng(0)
    for _ in range(ticks):
        # A new measured state each tick, so no cached result is reused.
        plant.SetPositionsAndVelocities(plant_context, x0 + 1e-6 * rng.standard_normal(x0.size))
        for name, fn in work.items():
            start = time.perf_counter()
            fn()
            samples[name].append(time.perf_counter() - start)
    cost = {name: 1e6 * statistics.median(s) for name, s in samples.items()}
    cost["total"] = sum(cost.values())
    return cost


def hardware_loop(seconds=2.0, rate_hz=200.0, scenario=None):
    """The hardware path against the emulator, as fast as it goes: a lock-step emulated hand in its own
    process (``drake-leap emulate --lockstep``), the real SDK over the pty, the whole diagram.

    Returns:
        dict: loop rate (ticks/s), and medians per tick of the bus time (the SDK's sync reads and sync
        write, the emulator's replies included) and of the project's own compute (the rest), µs.
    """
    import subprocess
    import sys

    from drake_leap.hardware import DynamixelBus, HardwareConfig
    from drake_leap.scenario import hardware_scenario
    from drake_leap.trials import run_on_hand

    reads, writes = [], []  # (start, end) of each transfer, s

    class TimedBus(DynamixelBus):
        def read_state(self):
            start = time.perf_counter()
            try:
                return super().read_state()
            finally:
                reads.append((start, time.perf_counter()))

        def write_torques(self, torques):
            start = time.perf_counter()
            try:
                return super().write_torques(torques)
            finally:
                writes.append((start, time.perf_counter()))

    scenario = replace(scenario or hardware_scenario(), rate_hz=rate_hz, duration_s=seconds, hold_s=0.0)
    emulator = subprocess.Popen([sys.executable, "-m", "drake_leap", "emulate", "--object", "mango", "--lockstep",
                                 "--rate", str(rate_hz)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        config = HardwareConfig(port=emulator.stdout.readline().strip())
        run_on_hand(scenario, config, realtime=False, bus_class=TimedBus)
    finally:
        emulator.terminate()
        emulator.wait(timeout=10)
    # The first two reads are the start pose and the block's initialization; then a read and a
    # write per tick.
    reads = reads[2:2 + len(writes)]
    starts = np.array([r[0] for r in reads])
    bus = np.array([(r[1] - r[0]) + (w[1] - w[0]) for r, w in zip(reads, writes)])
    tick = statistics.median(np.diff(starts))
    bus_time = statistics.median(bus)
    return {"loop_rate_hz": float(1.0 / tick), "tick_us": float(1e6 * tick), "bus_us": float(1e6 * bus_time),
            "compute_us": float(1e6 * (tick - bus_time)), "ticks": int(len(starts) - 1)}


def measure_all(repeats):
    """Everything ``drake-leap bench`` reports, as a JSON-ready dict (medians of ``repeats``)."""
    import subprocess
    import sys

    rtf = trial_real_time_factor(repeats)
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "drake_leap", "table", "--json"], check=True, stdout=subprocess.DEVNULL)
        walls.append(time.perf_counter() - start)
    return {
        "trial_real_time_factor": rtf["median"],
        "trial_wall_time_s": rtf["wall_median_s"],
        "table_wall_time_s": statistics.median(walls),
        "control_tick_cost_us": control_tick_cost(),
        "hardware_loop": hardware_loop(seconds=2.0, rate_hz=200.0),
        "repeats": repeats,
    }


def report_text(result):
    """``measure_all``'s result as the four lines ``drake-leap bench`` prints (``realtime_pairs``'s
    as one)."""
    if "counts" in result:
        return ("{pairs} real-time emulate + run pairs{busy}: ".format(
            pairs=result["pairs"], busy=", one core kept busy" if result["busy_core"] else "")
            + ", ".join(f"{n} {k.replace('_', ' ')}" for k, n in result["counts"].items()))
    r, tick, loop = result, result["control_tick_cost_us"], result["hardware_loop"]
    return "\n".join([
        f"one 5 s trial (mango): {r['trial_real_time_factor']:.1f}x real time "
        f"(median wall {r['trial_wall_time_s']:.3f} s of {r['repeats']})",
        f"whole table, imports included: {r['table_wall_time_s']:.2f} s (median of {r['repeats']})",
        "per control tick: controller {controller:.0f} us + observer {observer:.0f} us + RLS {estimator:.0f} us "
        "= {total:.0f} us (medians)".format(**tick),
        "hardware path against the lock-step emulator (SDK sync read + sync write over a pty), unpaced: "
        "{loop_rate_hz:.0f} ticks/s; per tick {tick_us:.0f} us = bus {bus_us:.0f} us + project {compute_us:.0f} us "
        "(medians of {ticks})".format(**loop),
    ])


def realtime_pairs(pairs=20, objects=("tomato", "lemon", "mango", "orange", "potato", "sponge_ball"), busy=True):
    """``emulate`` (real time) + ``run`` pairs, as a user runs them, optionally while another process
    keeps one core busy; each pair's outcome: its error, or the line it stopped with.

    Returns:
        dict: counts (within 2 %, beyond 2 %, stopped late, stopped at a safety limit, other) and per
        pair the object, error % or stop line, late ticks and the largest lateness, ms.
    """
    import json
    import subprocess
    import sys

    command = [sys.executable, "-m", "drake_leap"]
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if busy else None
    outcomes = []
    try:
        for k in range(pairs):
            name = objects[k % len(objects)]
            emulator = subprocess.Popen([*command, "emulate", "--object", name], stdout=subprocess.PIPE,
                                        stderr=subprocess.DEVNULL, text=True)
            try:
                port = emulator.stdout.readline().strip()
                out = subprocess.run([*command, "run", "--port", port, "--object", name, "--json"],
                                     capture_output=True, text=True, timeout=120)
            finally:
                emulator.terminate()
                emulator.wait(timeout=10)
            summary = json.loads(out.stdout.splitlines()[0]) if out.stdout.strip() else {}
            outcomes.append({"object": name, "error_percent": summary.get("error_percent"),
                             "late_ticks": summary.get("late_ticks"), "max_lateness_ms": summary.get("max_lateness_ms"),
                             "stopped": out.stderr.strip() or None})
    finally:
        if burner is not None:
            burner.kill()
            burner.wait()

    def kind(o):
        if o["stopped"] is None:
            return "within_2_percent" if abs(o["error_percent"]) <= 2.0 else "beyond_2_percent"
        return "late" if "late" in o["stopped"] else "safety_limit" if "limit" in o["stopped"] else "other"

    counts = {key: 0 for key in ("within_2_percent", "beyond_2_percent", "late", "safety_limit", "other")}
    for o in outcomes:
        counts[kind(o)] += 1
    return {"pairs": pairs, "busy_core": busy, "counts": counts, "outcomes": outcomes}
