"""The emulated hand's physics: the project's own Drake finger-and-object simulation behind the
emulator's motors, so that the hardware path can be run end to end on a laptop with no hand.

The pressing motors' Goal Current (torque on, current control) times the config's torque constant is
the command the simulated finger block's motors receive (the block converts it back to the same
current: its motor model, ideal or realistic, is the emulated motors' physics); Present Current is
what those motors report. Held motors follow their Goal Position (an ideal position loop). Present
registers are written at the real motors' resolution: 4096 counts/rev, 0.229 rpm, 1 mA. The motors
report the model number of the scenario's motor type (XL330-M288-T 1200, XC330-M288-T 1240).
"""

from dataclasses import replace

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_leap.emulator.chain import MotorChainEmulator
from drake_leap.emulator.fault_schedule import FaultSchedule
from drake_leap.systems.simulated_finger import make_simulated_finger, prime_hold
from drake_leap.hardware import (
    MODE_CURRENT, HardwareConfig, current_to_torque, model_to_counts, model_to_velocity,
)
from drake_leap.hardware.units import ADDR_CURRENT_LIMIT, MOTOR_MODELS
from drake_leap.scenario import Scenario


class FingerPhysics:
    """``physics(motors, dt)`` for ``MotorChainEmulator``: steps the simulated finger block by ``dt``.

    Attributes:
        target: the object held (its true stiffness, for reports).
        finger, simulator: the simulated finger block and its simulator (truth ports for tests).
    """

    def __init__(self, scenario: Scenario, config: HardwareConfig, period, free_space=False):
        """``free_space``: the hand holds nothing and the thumb is out of the way (for calibration)."""
        scenario.validate()
        self.target = scenario.target()
        self._config = config
        q0 = np.asarray(scenario.contact_configuration_rad, float)
        hand = scenario.hand_parameters()
        if hand.motors[0].nominal_torque_constant != config.torque_constant_nm_per_a:
            raise ValueError(f"the emulated {scenario.motor} motors' nominal torque constant is "
                             f"{hand.motors[0].nominal_torque_constant:g} N·m/A; the config says {config.torque_constant_nm_per_a:g}")
        self._motor_type = MOTOR_MODELS[scenario.motor]
        self._make = lambda step: make_simulated_finger(
            X_WH=scenario.hand_pose(), contact_configuration=q0, stiffness=0.0 if free_space else self.target.stiffness,
            diameter=None if free_space else self.target.diameter_mm * 1e-3, period=step,
            time_step=scenario.plant_time_step_s, retardation_time=self.target.retardation_time_s,
            object_model=None if free_space else scenario.true_model(), hand=hand)
        self._q0 = q0
        self.period = None
        self._build(period)
        self._reset()

    def set_period(self, period):
        """A lock-step client's control ``period``, s, told between runs: the finger block is built
        for it (its motors hold each command for one period) now, inside the rate write the client
        waits on, never in a tick it would time out on; the run that ended is seen out first."""
        self._build(period)
        if not self._ticks:
            self._reset()

    def _build(self, period):
        if period != self.period:
            self.finger, self.plant = self._make(period)
            self._actuation, self.period = self.finger.GetInputPort("actuation"), period

    def _reset(self):
        self.simulator = Simulator(self.finger)
        self._context = self.simulator.get_mutable_context()
        self._actuation.FixValue(self._context, np.zeros(3))
        self._ticks = 0
        self._run_period = self.period

    @property
    def run_ticks(self):
        """Ticks of the run in progress (0 between runs: each run starts in contact again)."""
        return self._ticks

    def initialize(self, motors):
        """Writes the model number, Current Limit and the present registers of the contact
        configuration (call before the bus opens)."""
        model_number, _, limit = self._motor_type
        for motor in motors.values():
            motor.set(0, 2, model_number)
            motor.set(ADDR_CURRENT_LIMIT, 2, limit)
        self._write_present(motors, np.concatenate([self._q0, np.zeros(3)]), np.zeros(3, int))

    def _write_present(self, motors, x, currents_ma):
        c = self._config
        for i, motor_id in enumerate(c.pressing_ids):
            motor = motors[motor_id]
            motor.present_position = model_to_counts(x[i], c.signs[i], c.zero_offsets_rad[i])
            motor.present_velocity = model_to_velocity(x[3 + i], c.signs[i])
            motor.present_current = int(currents_ma[i])

    def __call__(self, motors, dt):
        c = self._config
        # Emulated time starts when the pressing motors take over: the hand is set up in contact (the
        # start-up's own Goal Current writes would otherwise let the finger fall). After a run (torque
        # off, or a rate taken with no torque-off step seen since) the hand is set up again, so each
        # run starts in contact.
        driving = all(motors[i].torque_enabled for i in c.pressing_ids)
        if self._ticks and (not driving or self._run_period != self.period):
            self._reset()
            self.initialize(motors)
        if not driving:
            return
        currents = np.zeros(3, int)
        for i, motor_id in enumerate(c.pressing_ids):
            motor = motors[motor_id]
            if motor.driving and motor.operating_mode == MODE_CURRENT:
                currents[i] = motor.goal_current  # the emulator refuses one beyond the Current Limit
        torques = [current_to_torque(currents[i], c.signs[i], c.torque_constant_nm_per_a) for i in range(3)]
        self._actuation.FixValue(self._context, torques)
        if self._ticks == 0:
            prime_hold(self.finger, self._context)  # the motors apply the first command at once
        # Whole ticks, computed as Drake computes its periodic event times: a boundary that drifted
        # past the motors' hold event would apply each command a tick late.
        self._ticks += 1
        self.simulator.AdvanceTo(self._ticks * dt)
        x = self.finger.GetOutputPort("state").Eval(self._context)
        reported = self.finger.GetOutputPort("torque_measured").Eval(self._context)
        self._write_present(motors, x, [round(1e3 * t / (s * c.torque_constant_nm_per_a)) for t, s in zip(reported, c.signs)])
        for motor_id in c.held_ids:
            motor = motors[motor_id]
            if motor.driving:
                motor.present_position = motor.goal_position
                motor.present_velocity = 0

    def true_deformation(self):
        """The object's true deformation now, m."""
        return float(self.finger.GetOutputPort("true_deformation").Eval(self._context)[0])


class ReferencePlaced:
    """Physics for a calibration through the bus: the hand in free space for its first ``free_runs``
    runs (the sweeps, the free-space press), then holding the reference object for every later run
    (the reference press), as when the object is put between the fingers once those are done.
    ``target``: the reference object."""

    def __init__(self, free: FingerPhysics, held: FingerPhysics, pressing_ids, free_runs=2):
        self._free, self._held, self._now, self._ids = free, held, free, list(pressing_ids)
        self.target = held.target
        self._left = int(free_runs)

    @property
    def run_ticks(self):
        return self._now.run_ticks

    def initialize(self, motors):
        self._now.initialize(motors)

    def set_period(self, period):
        self._free.set_period(period)
        self._held.set_period(period)

    def __call__(self, motors, dt):
        ended = self._free.run_ticks and not all(motors[i].torque_enabled for i in self._ids)
        if self._now is self._free and ended:  # a run in free space is over
            self._left -= 1
            if self._left <= 0:
                self._now = self._held  # the free-space runs are over: the reference is placed
                self._held.initialize(motors)
                return
        self._now(motors, dt)


def make_emulated_hand(scenario: Scenario, config: HardwareConfig, lockstep=True, faults=(), free_space=False,
                       then_reference_n_per_mm=None, usb_latency_ms=0.0, usb_jitter_ms=0.0):
    """The emulated hand ``drake-leap emulate`` serves: the chain of the config's motors on a pty, its
    physics this module's finger, and ``faults`` (``fault_schedule.Fault``) on their schedule.

    Lock-step, the physics advances one control period per goal-current write: the scenario's, which
    the motors tell at ``ADDR_EMULATOR_RATE`` (mHz; a spare item, reserved on a real XL330), until a
    client sets its own there between runs (``MotorChainEmulator.take_rate``: the calibration's sweeps
    run faster than its presses). In real time the physics follows the wall clock at the plant's step,
    whatever the client's rate, and tells none (0).

    ``free_space``: the hand holds nothing, the thumb out of the way (to calibrate through the bus);
    with ``then_reference_n_per_mm``, only for the first two runs (the sweeps, the free-space press):
    then it holds a reference object of that stiffness (a custom spring, the default diameter) for the
    reference press (``ReferencePlaced``). A scenario with ``grasp: pinch`` emulates the pinch instead,
    all 16 motors (``pinch_hand.PinchPhysics``). ``usb_latency_ms``, ``usb_jitter_ms``: each reply delivered
    as through a USB adapter with that latency timer, plus random jitter (``Faults.set_usb_adapter``).

    Returns:
        (MotorChainEmulator, FingerPhysics or ReferencePlaced, FaultSchedule), not yet started.
    """
    for fault in faults:
        if fault.kind in ("silent", "overload") and fault.argument not in config.all_ids:
            raise ValueError(f"--fault {fault.kind}:{fault.argument}: no motor {fault.argument} on the bus {config.all_ids}")
    step = scenario.period if lockstep else scenario.plant_time_step_s
    if scenario.grasp == "pinch":
        if free_space or then_reference_n_per_mm is not None:
            raise ValueError("--free-space and --then-reference set up the planar finger's calibration: not with --grasp pinch")
        from drake_leap.emulator.pinch_hand import PinchPhysics

        physics = PinchPhysics(scenario, config)
    else:
        physics = FingerPhysics(scenario, config, step, free_space=free_space)
    if then_reference_n_per_mm is not None:
        reference = replace(scenario, object=None, stiffness_n_per_mm=then_reference_n_per_mm, diameter_mm=None)
        physics = ReferencePlaced(physics, FingerPhysics(reference, config, step), config.pressing_ids)
    schedule = FaultSchedule(physics, faults)
    schedule.emulator = MotorChainEmulator(config.all_ids, physics=schedule, lockstep=lockstep, period=step)
    if usb_latency_ms or usb_jitter_ms:
        schedule.emulator.set_usb_adapter(usb_latency_ms, usb_jitter_ms, seed=scenario.seed)
    physics.initialize(schedule.emulator.motors)
    return schedule.emulator, physics, schedule
