"""The emulated pinch: the simulated pinch block (``systems.pinch_grasp``: the full hand, a free
object in Drake's contact, each joint's position loop) behind the emulator's 16 motors, so that
``run --grasp pinch`` can be run end to end through the real SDK with no hand.

Each motor's Goal Position is its loop's goal (the motors' current-based position control); the
present registers are the simulated hand's, at the real motors' resolution: positions in 4096
counts/rev, velocities in 0.229 rpm, each motor's current (its loop's torque, within the config's cap,
which the client writes as its Goal Current, over the config's torque constant) in mA. Angles are the LEAP API's (model angle = raw angle − π).
"""

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_leap.hardware import counts_to_model, model_to_counts, model_to_velocity
from drake_leap.hardware.hand import LEAP_ZERO_RAD, MOTORS, check_hand_config, current_caps
from drake_leap.hardware.units import ADDR_CURRENT_LIMIT, MOTOR_MODELS
from drake_leap.pinch.grasp import grasp_from_scenario, pad_forces, simulated_pinch_hand, still_held
from drake_leap.systems.leap_hand import by_motor_id
from drake_leap.systems.pinch_grasp import fastest_slip


class PinchPhysics:
    """``physics(motors, dt)`` for ``MotorChainEmulator``: steps the simulated pinch block by ``dt``
    once every motor drives (torque on); a run ends when they stop, and the next starts from the
    grasp's first pose, the object placed again.

    Attributes:
        target: the object held (its true stiffness, for reports).
        grasp: the pinch it emulates (``pinch.grasp.Grasp``).
        hand, simulator: the simulated pinch block and its simulator (truth ports for tests).
        truth: Drake's truth of the last run, for judging what the client concluded (nothing
            estimates from it), in ``pinch.grasp.simulate_pinch``'s keys: whether the object is held
            between both pads, how far it moved from release and its contacts slid (mm, summed at
            each tick as ``systems.pinch_grasp.SlipMeter`` does); None before a run's release.
    """

    def __init__(self, scenario, config):
        scenario.validate()
        check_hand_config(config)
        self.target = scenario.target()
        self.grasp = grasp_from_scenario(scenario, self.target)
        self._config, self._motor_type = config, MOTOR_MODELS[config.motor]
        caps = current_caps(config)  # the motors' own: their position loops' current within its cap
        self.hand, self._plant, _, plan = simulated_pinch_hand(
            self.grasp, torque_limits=[1e-3 * caps[i] * config.torque_constant_nm_per_a for i in MOTORS])
        self._P = by_motor_id(self._plant)
        self._start = plan.value(0.0)[:, 0]  # by motor ID
        self._command = self.hand.GetInputPort("position_command")
        self.truth = None
        self._reset()

    def _reset(self):
        self.simulator = Simulator(self.hand)
        self._context = self.simulator.get_mutable_context()
        self._command.FixValue(self._context, self._start)
        self._ticks, self._time = 0, 0.0
        self._at_release, self._slid = None, 0.0

    @property
    def run_ticks(self):
        """Ticks of the run in progress (0 between runs)."""
        return self._ticks

    def initialize(self, motors):
        """The model number, Current Limit and the present registers of the grasp's first pose."""
        model_number, _, limit = self._motor_type
        for motor in motors.values():
            motor.set(0, 2, model_number)
            motor.set(ADDR_CURRENT_LIMIT, 2, limit)
        self._write_present(motors, self._start, np.zeros(16), np.zeros(16))

    def _write_present(self, motors, q_by_id, v_by_id, torque_by_id):
        kt = self._config.torque_constant_nm_per_a
        for i in MOTORS:
            motor = motors[i]
            motor.present_position = model_to_counts(q_by_id[i], 1.0, LEAP_ZERO_RAD)
            motor.present_velocity = model_to_velocity(v_by_id[i], 1.0)
            motor.present_current = int(round(1e3 * torque_by_id[i] / kt))

    def __call__(self, motors, dt):
        driving = all(motors[i].driving for i in MOTORS)
        if self._ticks and not driving:  # the run is over: the next one starts with the grasp again
            self._reset()
            self.initialize(motors)
        if not driving:
            return
        goal = [counts_to_model(motors[i].goal_position, 1.0, LEAP_ZERO_RAD) for i in MOTORS]
        self._command.FixValue(self._context, np.asarray(goal, float))
        self._ticks += 1
        self._time += dt
        self.simulator.AdvanceTo(self._time)
        self._follow_truth(dt)
        x = self.hand.GetOutputPort("state").Eval(self._context)
        torque = self.hand.GetOutputPort("torque_measured").Eval(self._context)
        self._write_present(motors, self._P @ x[:16], self._P @ x[16:], torque)

    def _follow_truth(self, dt):
        if self._time < self.grasp.release_s:
            return
        if self._at_release is None:
            self._at_release = self.object_state()[4:7]
        results = self.hand.GetOutputPort("contact_results").Eval(self._context)
        self._slid += fastest_slip(results) * dt
        moved = float(np.linalg.norm(self.object_state()[4:7] - self._at_release))
        held = still_held(self.grasp, moved, pad_forces(self._plant, results))
        self.truth = {"truth_held": held, "truth_moved_mm": 1e3 * moved, "truth_slid_mm": 1e3 * self._slid}

    def object_state(self):
        """The object's state now (Drake's truth: [quaternion, position (m), ω, v])."""
        return self.hand.GetOutputPort("object_state").Eval(self._context).copy()
