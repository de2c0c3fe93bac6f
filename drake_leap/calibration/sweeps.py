"""The self-calibration's free-space sweeps: each joint up and down at constant speed through several
poses, under the project's controller without compensation, at a rate of their own (``SweepSettings``),
on the simulated hand or on the bus. ``calibration`` fits what they record."""

from dataclasses import dataclass, replace

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput
from pydrake.trajectories import PiecewisePolynomial

from drake_leap.scenario import Scenario
from drake_leap.station import simulated_finger
from drake_leap.systems.controller import make_controller
from drake_leap.systems.finger_model import FingerGeometry, make_finger_plant
from drake_leap.systems.simulated_finger import start_pose
from drake_leap.systems.trajectory import make_joint_trajectory


@dataclass(frozen=True)
class SweepSettings:
    """The free-space sweeps: per joint (low, high) in rad and a speed in rad/s; total time, s;
    the blend at each turn, s; how long after a turn the samples are still skipped, s; the control
    rate they run and are read at, Hz (faster than the presses': the gains' uncertainty shrinks as
    1/√(readings), and the bus reads position, velocity and current of three motors at up to ~500 Hz)."""

    ranges: tuple = ((0.1, 1.1), (0.1, 1.3), (0.0, 1.0))
    speeds: tuple = (0.25, 0.3, 0.35)
    duration: float = 15.5
    blend: float = 0.2
    settle: float = 0.3
    rate_hz: float = 250.0

    def check(self):
        """Refuses sweeps too short for every joint to go over its range both ways (nothing to fit
        the back-driven side from) or longer than ``MAX_SWEEP_S``, or a rate outside ``SWEEP_RATES_HZ``,
        in one line."""
        shortest = max(2.0 * (high - low) / speed for (low, high), speed in zip(self.ranges, self.speeds))
        if not shortest <= self.duration <= MAX_SWEEP_S:  # NaN fails it too
            raise ValueError(f"sweeps of {self.duration:g} s: the calibration's sweeps (--sweeps) must be {shortest:g} to "
                             f"{MAX_SWEEP_S:g} s (at least every joint over its range both ways)")
        low, high = SWEEP_RATES_HZ
        if not low <= self.rate_hz <= high:
            raise ValueError(f"sweeps at {self.rate_hz:g} Hz: the calibration's sweeps (--sweeps-rate) must run at "
                             f"{low:g} to {high:g} Hz (the rate the bus reads three motors at)")
        return self


MAX_SWEEP_S = 600.0  # ten minutes of hand time: the gains' uncertainty shrinks as 1/√time, slowly
SWEEP_RATES_HZ = (10.0, 500.0)


def triangle(t, start, low, high, speed):
    """A joint going up and down between low and high at ``speed``, starting at ``start`` going up
    (piecewise linear: its corners are blended by ``sweep_reference``)."""
    span = high - low
    phase = (np.clip(start, low, high) - low) + speed * np.asarray(t)
    u = np.mod(phase, 2 * span)
    return low + np.where(u <= span, u, 2 * span - u)


def sweep_reference(q_start, settings: SweepSettings, period):
    """The sweeps at the control ticks: times (N,), q, v, a (3, N), and the mask (3, N) of samples at
    constant speed away from the turns. Corners are blended by a moving average of ``blend`` s (so
    the blends are parabolas and the rest exactly constant speed); the start ramps in from q_start."""
    fine = 1e-3
    t = np.arange(-settings.blend, settings.duration + settings.blend + fine, fine)
    raw = np.array([triangle(np.maximum(t, 0.0), q, lo, hi, w)
                    for q, (lo, hi), w in zip(q_start, settings.ranges, settings.speeds)])
    width = int(round(settings.blend / fine))
    kernel = np.ones(width) / width
    q = np.array([np.convolve(row, kernel, mode="same") for row in raw])
    v = np.gradient(q, fine, axis=1)
    a = np.gradient(v, fine, axis=1)
    ticks = np.arange(0.0, settings.duration + period / 2, period)
    index = np.clip(np.round((ticks - t[0]) / fine).astype(int), 0, len(t) - 1)
    steady = np.abs(np.abs(v) - np.array(settings.speeds)[:, None]) < 1e-6
    # Skip what follows a turn by ``settle`` s, and the first blend.
    skip = int(round(settings.settle / fine))
    ok = steady.copy()
    for lag in range(1, skip + 1):
        ok[:, lag:] &= steady[:, :-lag]
    ok &= t[None, :] > settings.blend + settings.settle
    return ticks, q[:, index], v[:, index], a[:, index], ok[:, index]


def run_sweeps(scenario: Scenario, finger=None, settings=SweepSettings(), realtime=False):
    """Drives a finger block (default: the scenario's simulated hand in free space; a given one must
    tick at the sweeps' rate) through the sweeps, at their own rate (``settings.rate_hz``) with the
    scenario's gains.

    Returns:
        dict: time (N,), state (N, 6), torque (N, 3), desired velocity (N, 3), mask (N, 3).
    """
    scenario = replace(scenario, rate_hz=settings.rate_hz)
    h = scenario.period
    if finger is None:
        finger = simulated_finger(scenario, None)
        # The sweeps start from the pose as read (through a realistic hand's encoders), as on a hand.
        scenario = replace(scenario, contact_configuration_rad=start_pose(finger))
    q0 = np.asarray(scenario.contact_configuration_rad, float)
    times, q, v, a, mask = sweep_reference(q0, settings, h)
    plant = make_finger_plant(scenario.hand_pose())
    builder = DiagramBuilder()
    finger = builder.AddSystem(finger)
    trajectory = builder.AddSystem(make_joint_trajectory(
        PiecewisePolynomial.CubicHermite(times, q, v), PiecewisePolynomial.FirstOrderHold(times, a), "sweeps"))
    # No state prediction: with it 1 of 40 realistic hands' sweeps fitted an implausible MCP (docs/decisions.md).
    controller = builder.AddSystem(make_controller(plant, kp=scenario.kp, kd=scenario.kd, compensation=False,
                                                   effort=FingerGeometry.from_plant(plant).effort, period=h, delay=0.0))
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    builder.Connect(trajectory.GetOutputPort("desired_state"), controller.GetInputPort("desired_state"))
    builder.Connect(trajectory.GetOutputPort("desired_acceleration"), controller.GetInputPort("desired_acceleration"))
    builder.Connect(finger.GetOutputPort("state"), controller.GetInputPort("state"))
    builder.Connect(zero.get_output_port(), controller.GetInputPort("external_torque"))
    builder.Connect(controller.GetOutputPort("actuation"), finger.GetInputPort("actuation"))
    logs = {name: LogVectorOutput(finger.GetOutputPort(name), builder, h) for name in ("state", "torque_measured")}
    diagram = builder.Build()
    simulator = Simulator(diagram)
    if realtime:
        simulator.set_target_realtime_rate(1.0)
    simulator.AdvanceTo(settings.duration)
    context = simulator.get_context()
    found = {k: log.FindLog(context) for k, log in logs.items()}
    lag = getattr(finger, "sensor_lag_ticks", 0)
    # The ticks before the end: a hand's block never reads the last one (it would come a tick later).
    n = min(min(f.num_samples() for f in found.values()) - lag, int(round(settings.duration / h)))
    return {"time": found["state"].sample_times()[:n], "state": found["state"].data().T[lag:lag + n],
            "torque": found["torque_measured"].data().T[lag:lag + n], "desired_velocity": v.T[:n], "mask": mask.T[:n],
            "start_pose": [float(x) for x in q0]}


def sweeps_on_hand(scenario, config, settings):
    """The sweeps on the hand on ``config``'s bus, at their rate: (data, the scenario at the pose read).
    Paced, a loop late by more than ``max_lateness_periods`` for three ticks in a row (a bus that cannot
    keep the rate) stops (``LateLoop``) saying which option lowers it (a run absorbs late ticks instead:
    its stops are the hardware finger's command-age and sustained-rate checks)."""
    from drake_leap.hardware import DynamixelBus, HardwareFinger, LateLoop

    period = 1.0 / settings.rate_hz
    with DynamixelBus(config, rate_hz=settings.rate_hz) as bus:
        state, _ = bus.read_state()
        scenario = replace(scenario, contact_configuration_rad=[float(q) for q in state[:3]], motor=config.motor)
        finger = HardwareFinger(bus, period, max_lateness_s=config.max_lateness_periods * period if bus.paced else None)
        try:
            data = run_sweeps(scenario, finger=finger, settings=settings, realtime=bus.paced)
        except LateLoop as e:
            raise LateLoop(f"{e}; the sweeps run at {settings.rate_hz:g} Hz: give calibrate --sweeps-rate a rate "
                           "this bus keeps") from None
    return data, scenario
