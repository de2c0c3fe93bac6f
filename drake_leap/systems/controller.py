"""Feedback linearisation with external-torque compensation (the paper's eq. 8-9), at the control rate.

τ_c = M(q)(q̈_d + Kp e + Kd ė) + C(q,q̇)q̇ + G(q) − c·τ̂_ext, saturated at the motors' effort limit. Drake's
InverseDynamicsController computes the first three terms on the robot-only plant; c is 1 with
compensation and 0 without. The command is a function of its inputs; the finger block samples it once
per control tick and holds it (as motors hold their last goal current), so the gains are checked
against that period.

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
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, Gain, Saturation


def check_gains(kp, kd, period):
    """Refuses gains whose linearised loop (a double integrator under PD through a zero-order hold of
    period h) is unstable: by Jury's test it needs kp > 0, kd·h < 2 and kp·h < 2·kd."""
    h = period
    if not (kp > 0 and kd > 0):
        raise ValueError(f"controller gains must be positive, got kp {kp:g}, kd {kd:g}")
    if kd * h >= 2.0 or kp * h >= 2.0 * kd:
        raise ValueError(f"controller gains kp {kp:g}, kd {kd:g} are unstable at {1 / h:g} Hz "
                         f"(need kd < {2 / h:g} and kp < 2·kd/h = {2 * kd / h:g})")


def make_controller(plant, *, kp, kd, compensation, effort, period):
    """The controller diagram.

    Args:
        plant: finalized robot-only plant (num_positions == num_actuators).
        kp, kd: joint gains of the linearised loop, 1/s² and 1/s.
        compensation: subtract the observer's external torque (eq. 9).
        effort: torque limits, N·m (3,).
        period: control period at which the finger block samples the command, s (for the gain check, and
            the period of the PID's discrete integral).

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
    builder.ExportInput(idc.GetInputPort(continuous.get_input_port_estimated_state().get_name()), "state")
    builder.ExportInput(idc.GetInputPort(continuous.get_input_port_desired_state().get_name()), "desired_state")
    builder.ExportInput(idc.GetInputPort(continuous.get_input_port_desired_acceleration().get_name()), "desired_acceleration")
    builder.ExportInput(compensate.get_input_port(), "external_torque")
    builder.ExportOutput(saturation.get_output_port(), "actuation")
    diagram = builder.Build()
    diagram.set_name("controller")
    return diagram

