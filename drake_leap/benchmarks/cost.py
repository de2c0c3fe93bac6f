"""Measurements for ``drake-leap bench``: medians, since these machines are shared and noisy."""

import os
import statistics
import tempfile
import time
from dataclasses import replace

import numpy as np

from drake_leap.scenario import Scenario, real_motor_scenario
from drake_leap.station import make_diagram, make_simulator
from drake_leap.trials import simulate


def trial_real_time_factor(repeats, scenario=None):
    """Simulated seconds per wall second of one whole trial (building the diagram included)."""
    scenario = scenario or Scenario()
    walls = [simulate(scenario)[0]["wall_time_s"] for _ in range(repeats)]
    wall = statistics.median(walls)
    return {"median": scenario.end_time / wall, "wall_median_s": wall}


def bare_plant_cost(repeats=5, time_step=0.01, seconds=5.0):
    """The yardstick: the finger plant alone (palm welded, SAP, no Python system) under a constant
    torque, ``seconds`` simulated at ``time_step``: wall time per step, µs, and per simulated second, s
    (medians of ``repeats``). What Drake alone costs for the physics a trial simulates."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from drake_leap.systems.finger_model import add_finger, hand_pose, squeeze_axis
    from drake_leap.systems.simulated_finger import add_plant

    walls = []
    for _ in range(repeats):
        builder = DiagramBuilder()
        plant, _ = add_plant(builder, time_step, drawable=False)
        finger = add_finger(plant, hand_pose(squeeze_axis(Scenario().contact_configuration_rad)))
        plant.Finalize()
        torque = builder.AddSystem(ConstantVectorSource([0.02, 0.01, 0.005]))
        builder.Connect(torque.get_output_port(), plant.get_actuation_input_port(finger))
        simulator = Simulator(builder.Build())
        simulator.Initialize()
        start = time.perf_counter()
        simulator.AdvanceTo(seconds)
        walls.append(time.perf_counter() - start)
    wall = statistics.median(walls)
    return {"time_step_s": time_step, "step_us": 1e6 * wall * time_step / seconds,
            "per_simulated_second_s": wall / seconds, "wall_s": wall, "simulated_s": seconds}


def realistic_trial_cost(repeats, seed=1, objects=("mango", "potato", "sponge_ball")):
    """Wall time of a realistic-hand trial (hand ``seed``, calibrated in free space, the project's press
    and release) against the ideal hand's trial (press only) of the same object, both with the
    real-motor loop as in ``bench --realistic``, interleaved in this process, ``repeats`` of each
    through ``objects``: real-time factors and the wall ratio per simulated second (medians), with the
    load average. The machine is shared, so the ratio is the figure that carries over."""
    from drake_leap.calibration.routine import calibrate
    from drake_leap.calibration.file import save_calibration

    base = real_motor_scenario(hand="ideal")
    hand = replace(base, hand="realistic", seed=seed)
    calibration, _, _ = calibrate(replace(hand, object=None))
    walls = {"realistic": [], "ideal": []}
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "calibration.yaml")
        save_calibration(calibration, path)
        for k in range(repeats):
            name = objects[k % len(objects)]
            for key, scenario in (("realistic", replace(hand, object=name, calibration=path)), ("ideal", replace(base, object=name))):
                walls[key].append(simulate(scenario)[0]["wall_time_s"] / scenario.end_time)
    real, ideal = statistics.median(walls["realistic"]), statistics.median(walls["ideal"])
    return {"realistic_real_time_factor": 1.0 / real, "ideal_real_time_factor": 1.0 / ideal,
            "realistic_over_ideal_wall": real / ideal, "trials": repeats, "load_average": os.getloadavg()[0]}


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


def idle_trial(scenario, keep_log=False):
    """A trial that does nothing: through a sweep, it measures the engine's own cost per trial."""
    return {}, None


def _worker_rss_mb():
    import psutil

    return psutil.Process().memory_info().rss / 2**20


def _worker_cpu_s():
    import psutil

    times = psutil.Process().cpu_times()
    return times.user + times.system


def sweep_figures(repeats=3, trials=40, idle_trials=200, memory_trials=100):
    """The sweep engine's figures on this machine (``drake-leap bench --sweep``).

    Returns:
        dict: medians over ``repeats`` of the wall time of the same ``trials`` paper-setting trials on a
        warm local cluster of 1 and of 2 workers (run in turn, so that a load from elsewhere touches
        both), and their ratio, with the cores' worth of CPU the workers got (a shared machine may give
        2 workers less than 2 cores); the load average before and after; each cluster's start-up (workers importing pydrake included); the
        engine's cost per idle trial (1 worker, rows written to Parquet); Table II in this process and
        on 2 workers (start-up included); a fresh worker's RSS over ``memory_trials`` trials.
    """
    import contextlib
    import tempfile
    from pathlib import Path

    from drake_leap.analysis.experiments import run_table
    from drake_leap.analysis.spec import expand
    from drake_leap.analysis.sweep import dask_client, run_sweep

    grid = {"object": ["lemon", "mango", "orange", "potato", "tomato"],
            "forgetting": [0.3, 0.5, 0.7, 0.8, 0.9, 0.95, 0.99, 1.0]}
    scenarios = (expand({"grid": grid}) * (trials // 40 + 1))[:trials]
    out, clients, walls, cores = {"trials": trials, "repeats": repeats}, {}, {1: [], 2: []}, {1: [], 2: []}
    out["load_average_before"] = os.getloadavg()[0]  # the machine is shared: what else was running
    with contextlib.ExitStack() as stack:
        for n in (1, 2):
            start = time.perf_counter()
            clients[n] = stack.enter_context(dask_client(n))
            run_sweep(scenarios[:n], client=clients[n])  # each worker imports and builds once
            out[f"startup_{n}_workers_s"] = time.perf_counter() - start
        for _ in range(repeats):
            for n in (1, 2):
                cpu, start = sum(clients[n].run(_worker_cpu_s).values()), time.perf_counter()
                run_sweep(scenarios, client=clients[n])
                walls[n].append(time.perf_counter() - start)
                cores[n].append((sum(clients[n].run(_worker_cpu_s).values()) - cpu) / walls[n][-1])
        with tempfile.TemporaryDirectory() as d:
            start = time.perf_counter()
            run_sweep([Scenario()] * idle_trials, Path(d) / "idle.parquet", client=clients[1], trial_fn=idle_trial)
            out["engine_ms_per_trial"] = 1e3 * (time.perf_counter() - start) / idle_trials
    for n in (1, 2):  # cores: the workers' CPU time over the wall time, what they were given of the machine
        out[f"wall_{n}_workers_s"], out[f"cores_{n}_workers"] = statistics.median(walls[n]), statistics.median(cores[n])
    out["speedup_2_workers"] = out["wall_1_workers_s"] / out["wall_2_workers_s"]
    out["load_average_after"] = os.getloadavg()[0]
    with dask_client(1) as client:
        run_sweep(scenarios[:1], client=client)
        rss = [next(iter(client.run(_worker_rss_mb).values()))]
        for start in range(0, memory_trials, 10):
            run_sweep(scenarios[start % trials:][:10], client=client)
            rss.append(next(iter(client.run(_worker_rss_mb).values())))
    out["worker_rss_mb"] = {"after_first": rss[0], "after_10": rss[1], "after_all": rss[-1], "trials": memory_trials,
                            "per_trial_after_10": (rss[-1] - rss[1]) / (memory_trials - 10)}
    for workers in (0, 2):
        start = time.perf_counter()
        run_table(workers=workers)
        out[f"table_{'in_process' if workers == 0 else '2_workers'}_s"] = time.perf_counter() - start
    return out


def sweep_text(r):
    """``sweep_figures`` as the lines ``drake-leap bench --sweep`` prints."""
    m = r["worker_rss_mb"]
    return "\n".join([
        f"{r['trials']} paper-setting trials on a warm local cluster: 1 worker {r['wall_1_workers_s']:.2f} s, "
        f"2 workers {r['wall_2_workers_s']:.2f} s: {r['speedup_2_workers']:.2f}x (medians of {r['repeats']}; "
        f"load average {r['load_average_before']:.1f} before, {r['load_average_after']:.1f} after; the workers "
        f"had {r['cores_1_workers']:.2f} and {r['cores_2_workers']:.2f} cores' worth of CPU)",
        f"local cluster start-up (workers importing pydrake): 1 worker {r['startup_1_workers_s']:.2f} s, "
        f"2 workers {r['startup_2_workers_s']:.2f} s",
        f"engine cost per idle trial (1 worker, rows written to Parquet): {r['engine_ms_per_trial']:.1f} ms",
        f"Table II: in this process {r['table_in_process_s']:.2f} s, on 2 workers {r['table_2_workers_s']:.2f} s "
        "(start-up included)",
        f"a worker's RSS: {m['after_first']:.0f} MB after its first trial, {m['after_10']:.0f} MB after 10, "
        f"{m['after_all']:.0f} MB after {m['trials']} ({1024 * m['per_trial_after_10']:.0f} kB a trial after the 10th)",
    ])


def measure_all(repeats):
    """Everything ``drake-leap bench`` reports, as a JSON-ready dict (medians of ``repeats``)."""
    import subprocess
    import sys

    rtf = trial_real_time_factor(repeats)
    plant = bare_plant_cost(repeats, seconds=Scenario().end_time)
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "drake_leap", "table", "--json"], check=True, stdout=subprocess.DEVNULL)
        walls.append(time.perf_counter() - start)
    return {
        "trial_real_time_factor": rtf["median"],
        "trial_wall_time_s": rtf["wall_median_s"],
        "bare_plant": plant,
        "trial_over_bare_plant": rtf["wall_median_s"] / plant["wall_s"],
        "table_wall_time_s": statistics.median(walls),
        "control_tick_cost_us": control_tick_cost(),
        "realistic_trial": realistic_trial_cost(repeats),
        "hardware_loop": hardware_loop(seconds=2.0, rate_hz=200.0),
        "repeats": repeats,
    }


def report_text(result):
    """``measure_all``'s result as the six lines ``drake-leap bench`` prints (``sweep_figures``'s as five)."""
    if "speedup_2_workers" in result:
        return sweep_text(result)
    r, tick, loop, real = result, result["control_tick_cost_us"], result["hardware_loop"], result["realistic_trial"]
    return "\n".join([
        f"one 5 s trial (mango): {r['trial_real_time_factor']:.1f}x real time "
        f"(median wall {r['trial_wall_time_s']:.3f} s of {r['repeats']})",
        "the bare finger plant (SAP, {time_step_s:g} s step, no Python system): {step_us:.0f} us a step, "
        "{per_simulated_second_s:.4f} s per simulated second; the trial costs {ratio:.1f}x its {simulated_s:g} s".format(
            ratio=r["trial_over_bare_plant"], **r["bare_plant"]),
        f"whole table, imports included: {r['table_wall_time_s']:.2f} s (median of {r['repeats']})",
        "per control tick: controller {controller:.0f} us + observer {observer:.0f} us + RLS {estimator:.0f} us "
        "= {total:.0f} us (medians)".format(**tick),
        "hardware path against the lock-step emulator (SDK sync read + sync write over a pty), unpaced: "
        "{loop_rate_hz:.0f} ticks/s; per tick {tick_us:.0f} us = bus {bus_us:.0f} us + project {compute_us:.0f} us "
        "(medians of {ticks})".format(**loop),
        "realistic-hand trial (seed 1, calibrated, press and release, the real-motor loop): {realistic_real_time_factor:.1f}x real time, "
        "ideal hand's {ideal_real_time_factor:.1f}x, wall ratio {realistic_over_ideal_wall:.2f} "
        "(medians of {trials} interleaved; load average {load_average:.1f})".format(**real),
    ])


def object_model_cost(repeats=5, scenario=None):
    """Per object model: the median wall time of one simulated trial (estimated as the paper's spring,
    so that only the simulation differs), its ratio to the spring's, the plant step it ran at, and the
    median time of the matching model fit over the trial's ticks."""
    from drake_leap.systems.model_fits import fit
    from drake_leap.systems.model_selection import make_series
    from drake_leap.systems.object_models import MODELS

    scenario = scenario or Scenario()
    out = {}
    for model in MODELS:
        s = replace(scenario, object_model=model, estimate_model="spring")
        walls, fits = [], []
        for _ in range(repeats):
            summary, logs, station = simulate(s)
            walls.append(summary["wall_time_s"])
            settings = s.estimator_settings()
            series = make_series(logs["deformation"][:, 0], -(logs["tip_force"] @ station.squeeze_axis), settings.period,
                                 settings.observer_gain, settings.min_deformation)
            start = time.perf_counter()
            fit(model, series)
            fits.append(time.perf_counter() - start)
        plant = station.finger.GetSubsystemByName("plant")
        out[model] = {"trial_wall_s": statistics.median(walls), "plant_step_s": plant.time_step(),
                      "fit_wall_s": statistics.median(fits)}
    for model in MODELS:
        out[model]["ratio_to_spring"] = out[model]["trial_wall_s"] / out["spring"]["trial_wall_s"]
    return out
