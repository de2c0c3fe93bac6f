"""Measurements for ``drake-leap bench``: medians, since these machines are shared and noisy."""

import statistics
import time
from dataclasses import replace

import numpy as np

from drake_leap.scenario import Scenario, make_diagram, make_simulator, simulate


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
        dict: loop rate (ticks/s), and medians per tick of the bus time (the SDK's sync read and sync
        write, the emulator's replies included) and of the project's own compute (the rest), µs.
    """
    import subprocess
    import sys

    from drake_leap.hardware import DynamixelBus, HardwareConfig, HardwareFinger
    from drake_leap.scenario import run_station, safety_monitor

    scenario = replace(scenario or Scenario(), rate_hz=rate_hz, duration_s=seconds, hold_s=0.0, object=None)
    emulator = subprocess.Popen([sys.executable, "-m", "drake_leap", "emulate", "--object", "mango", "--lockstep",
                                 "--rate", str(rate_hz)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        config = HardwareConfig(port=emulator.stdout.readline().strip())
        with DynamixelBus(config) as bus:
            bus.open()
            bus_times, tick_starts = [], []
            for name in ("read_state", "write_torques"):
                method = getattr(bus, name)

                def timed(*args, _method=method, _name=name):
                    start = time.perf_counter()
                    if _name == "read_state":
                        tick_starts.append(start)
                    try:
                        return _method(*args)
                    finally:
                        bus_times.append(time.perf_counter() - start)
                setattr(bus, name, timed)
            state, _ = bus.read_state()
            scenario = replace(scenario, contact_configuration_rad=[float(q) for q in state[:3]])
            station = make_diagram(scenario, finger=HardwareFinger(bus, scenario.period))
            simulator = make_simulator(station)
            simulator.set_monitor(safety_monitor(station))
            run_station(station, simulator)
    finally:
        emulator.terminate()
        emulator.wait(timeout=10)
    ticks = np.diff(tick_starts[1:])  # the first read is the start-up's
    per_tick_bus = np.array(bus_times[1:len(ticks) * 2 + 1]).reshape(-1, 2).sum(axis=1)
    tick = statistics.median(ticks)
    bus_time = statistics.median(per_tick_bus)
    return {"loop_rate_hz": float(1.0 / tick), "tick_us": float(1e6 * tick), "bus_us": float(1e6 * bus_time),
            "compute_us": float(1e6 * (tick - bus_time)), "ticks": int(len(ticks))}
