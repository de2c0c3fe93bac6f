"""Feedback linearisation with external-torque compensation (the paper's eq. 8-9), at the control rate.

τ_c = M(q)(q̈_d + Kp e + Kd ė) + C(q,q̇)q̇ + G(q) − c·τ̂_ext, saturated at the motors' effort limit. Drake's
InverseDynamicsController computes the first three terms on the robot-only plant; c is 1 with
compensation and 0 without. It acts on the state predicted for when the command reaches the motors
(``StatePrediction``): a slow bus's reply is that old. The command is a function of its inputs; the
finger block samples it once per control tick and holds it (as motors hold their last goal current),
so the gains are checked against that period.

    @system
    name: controller
    input_ports:
    - state
    - desired_state
    - desired_acceleration
    - external_torque
    output_ports:
    - actuation
"""

import numpy as np
from pydrake.systems.analysis import DiscreteTimeApproximation, SimulatorConfig
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, Gain, Saturation

from drake_leap.systems.lifetime import weak_method


def check_gains(kp, kd, period):
    """Refuses gains whose linearised loop (a double integrator under PD through a zero-order hold of
    period h) is unstable: by Jury's test it needs kp > 0, kd·h < 2 and kp·h < 2·kd."""
    h = period
    if not (kp > 0 and kd > 0):
        raise ValueError(f"controller gains must be positive, got kp {kp:g}, kd {kd:g}")
    if kd * h >= 2.0 or kp * h >= 2.0 * kd:
        raise ValueError(f"controller gains kp {kp:g}, kd {kd:g} are unstable at {1 / h:g} Hz "
                         f"(need kd < {2 / h:g} and kp < 2·kd/h = {2 * kd / h:g})")


def predicted_state(x, held_acceleration, delay):
    """[q, v] ``delay`` s after the reading ``x``, the joints accelerating at ``held_acceleration`` (rad/s²)
    meanwhile: q + v·δ + a·δ²/2, v + a·δ."""
    n = len(held_acceleration)
    q, v, a = x[:n], x[n:], held_acceleration
    return np.concatenate([q + delay * v + 0.5 * delay * delay * a, v + delay * a])


class StatePrediction(LeafSystem):
    """The joints' state when this tick's command acts: its command reaches the motors ``delay`` s after
    the reading, and until then they hold the previous tick's, which under feedback linearisation gives
    the acceleration that tick commanded (kept here as the state). A Smith predictor for a known delay:
    the loop then sees no delay, and keeps its margin (docs/hardware.md).

    Ports:
        state (input): measured [q, v], rad, rad/s.
        desired_state (input): [q_d, v_d], rad, rad/s.
        desired_acceleration (input): q̈_d, rad/s².
        predicted_state (output): [q, v] at the command's time, rad, rad/s.
    """

    def __init__(self, n, *, kp, kd, delay, period):
        super().__init__()
        self._n, self._kp, self._kd, self._delay = n, kp, kd, float(delay)
        self._state = self.DeclareVectorInputPort("state", 2 * n)
        self._desired = self.DeclareVectorInputPort("desired_state", 2 * n)
        self._acceleration = self.DeclareVectorInputPort("desired_acceleration", n)
        self._held = self.DeclareDiscreteState(n)
        self._predicted = self.DeclareVectorOutputPort("predicted_state", 2 * n, weak_method(self._predict))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._command)

    def _predict(self, context, output):
        held = context.get_discrete_state(self._held).get_value()
        output.SetFromVector(predicted_state(self._state.Eval(context), held, self._delay))

    def _command(self, context, discrete_state):
        # The prediction the controller acted on this tick (the output port's cached value).
        n, x, xd = self._n, self._predicted.Eval(context), self._desired.Eval(context)
        a = self._acceleration.Eval(context) + self._kp * (xd[:n] - x[:n]) + self._kd * (xd[n:] - x[n:])
        discrete_state.get_mutable_vector(self._held).SetFromVector(a)


def make_controller(plant, *, kp, kd, compensation, effort, period, delay):
    """The controller diagram.

    Args:
        plant: finalized robot-only plant (num_positions == num_actuators).
        kp, kd: joint gains of the linearised loop, 1/s² and 1/s.
        compensation: subtract the observer's external torque (eq. 9).
        effort: torque limits, N·m (3,).
        period: control period at which the finger block samples the command, s (for the gain check, and
            the period of the PID's discrete integral).
        delay: how long after a tick's reading its command acts, s (the finger block's actuation delay):
            the linearisation is evaluated at the state predicted for then (``StatePrediction``).

    Ports:
        state (input): measured [q, v], rad, rad/s.
        desired_state (input): [q_d, v_d], rad, rad/s.
        desired_acceleration (input): q̈_d, rad/s².
        external_torque (input): observer's τ̂_ext, N·m.
        actuation (output): commanded joint torques, N·m.
    """
    check_gains(kp, kd, period)
    n = plant.num_positions()
    builder = DiagramBuilder()
    # Ki = 0, but the PID's integral is a continuous state all the same: made discrete at the control
    # period (the command is sampled there anyway), so the simulator integrates nothing and evaluates
    # the controller's inputs only at the ticks, not at every plant step. Same commands to the bit.
    continuous = InverseDynamicsController(plant, kp * np.ones(n), np.zeros(n), kd * np.ones(n), has_reference_acceleration=True)
    idc = builder.AddNamedSystem("inverse_dynamics", DiscreteTimeApproximation(
        continuous, period, SimulatorConfig(integration_scheme="explicit_euler", max_step_size=period, use_error_control=False)))
    compensate = builder.AddNamedSystem("compensation", Gain(-1.0 if compensation else 0.0, n))
    adder = builder.AddSystem(Adder(2, n))
    saturation = builder.AddNamedSystem("torque_limit", Saturation(-np.asarray(effort), np.asarray(effort)))
    builder.Connect(idc.GetOutputPort(continuous.get_output_port_control().get_name()), adder.get_input_port(0))
    builder.Connect(compensate.get_output_port(), adder.get_input_port(1))
    builder.Connect(adder.get_output_port(), saturation.get_input_port())
    idc_state = idc.GetInputPort(continuous.get_input_port_estimated_state().get_name())
    idc_desired = idc.GetInputPort(continuous.get_input_port_desired_state().get_name())
    idc_acceleration = idc.GetInputPort(continuous.get_input_port_desired_acceleration().get_name())
    predict = builder.AddNamedSystem("state_prediction", StatePrediction(n, kp=kp, kd=kd, delay=delay, period=period))
    builder.Connect(predict.GetOutputPort("predicted_state"), idc_state)
    builder.ExportInput(predict.GetInputPort("state"), "state")
    for name, port in (("desired_state", idc_desired), ("desired_acceleration", idc_acceleration)):
        builder.ExportInput(port, name)
        builder.ConnectInput(name, predict.GetInputPort(name))  # the same diagram input feeds the prediction
    builder.ExportInput(compensate.get_input_port(), "external_torque")
    builder.ExportOutput(saturation.get_output_port(), "actuation")
    diagram = builder.Build()
    diagram.set_name("controller")
    return diagram

