"""Measurements for ``drake-leap bench``: medians, since these machines are shared and noisy."""

import statistics
import time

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
