"""What estimation costs a control tick on real motors (``drake-leap bench --estimators``): the RLS,
the cycle estimator beside it, and, stopping at the precision, the cycle checkpoint on an ordinary
tick and at a cycle's end, where it fits the cycles so far."""

import statistics
import time
from dataclasses import replace

import numpy as np

from drake_leap.scenario import real_motor_scenario
from drake_leap.station import make_diagram, make_simulator
from drake_leap.trials import simulate


def _median_us(fn, repeats):
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return 1e6 * statistics.median(samples)


def estimator_tick_cost(ticks=300, seed=1, calibration_path=None):
    """Medians, µs, on a realistic hand calibrated on the rising press (``calibration_path``, else one
    made here, seed ``seed``), pressing the mango with ``--precision 2``, mid-press: each estimator's
    update, and the checkpoint's fit at the end of the last cycle (every sample of the press)."""
    import tempfile

    from drake_leap.calibration.file import save_calibration
    from drake_leap.calibration.interval import estimate_at_cycle
    from drake_leap.calibration.routine import calibrate

    with tempfile.TemporaryDirectory() as folder:
        if calibration_path is None:
            hand = real_motor_scenario(seed=seed, object=None, protocol="rising")
            calibration_path = f"{folder}/cal.yaml"
            save_calibration(calibrate(hand, reference_stiffness_n_per_mm=0.05)[0], calibration_path)
        scenario = real_motor_scenario(seed=seed, object="mango", calibration=calibration_path, stop_at_precision=True,
                                       precision_percent=0.01)  # so that it never ends early: every cycle is fitted
        station = make_diagram(scenario)
        simulator = make_simulator(station)
        simulator.AdvanceTo(0.4 * scenario.end_time)
        root = simulator.get_mutable_context()
        blocks = {"rls": "stiffness_estimator", "cycle": "cycle_estimator", "checkpoint": "cycle_checkpoint"}
        systems = {name: station.diagram.GetSubsystemByName(block) for name, block in blocks.items()}
        contexts = {name: system.GetMyContextFromRoot(root) for name, system in systems.items()}
        samples_us, t0 = {name: [] for name in blocks}, root.get_time()
        for i in range(ticks):
            root.SetTime(t0 + 1e-9 * (i + 1))  # a new moment each time, so no cached update is reused
            for name, system in systems.items():
                start = time.perf_counter()
                system.EvalUniquePeriodicDiscreteUpdate(contexts[name])
                samples_us[name].append(1e6 * (time.perf_counter() - start))
        cost = {name: statistics.median(values) for name, values in samples_us.items()}
        _, logs, done = simulate(replace(scenario, calibration=calibration_path))
        samples = logs["cycle_sample"]
        cost["checkpoint_at_cycle_end"] = _median_us(
            lambda: estimate_at_cycle(scenario.press_cycles, samples, done.scenario, done.calibration), max(ticks // 10, 5))
    ends = scenario.press_cycles
    per_tick = cost["rls"] + cost["cycle"] + cost["checkpoint"] + ends * cost["checkpoint_at_cycle_end"] / (scenario.end_time / scenario.period)
    return cost | {"estimation_per_tick": per_tick, "over_rls": per_tick / cost["rls"], "ticks": ticks,
                   "learnt_samples": int(np.sum(samples[:, 3] > 0.5))}


def estimator_cost_text(c):
    """``estimator_tick_cost`` as two lines."""
    return (f"estimation per control tick on a calibrated realistic hand, stopping at the precision (medians of {c['ticks']}): "
            f"RLS {c['rls']:.0f} us + cycle estimator {c['cycle']:.0f} us + cycle checkpoint {c['checkpoint']:.0f} us\n"
            f"the checkpoint's fit at a cycle's end ({c['learnt_samples']} samples): {c['checkpoint_at_cycle_end']:.0f} us; "
            f"averaged over the press's ticks, estimation costs {c['estimation_per_tick']:.0f} us a tick, "
            f"{c['over_rls']:.2f}x the RLS alone")
