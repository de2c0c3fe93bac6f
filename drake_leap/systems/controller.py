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


def contact_loop_radius(stiffness, mass, *, kp, kd, observer_gain, period, plant_step, compensation=True):
    """Spectral radius of the sampled loop of the finger pressing a spring (below 1: stable).

    Linearised along the squeeze axis, the loop is one degree of freedom (exactly so: the spring adds a
    rank-one term whose eigenvalue is K/m, m the fingertip's effective mass): m ẍ = u − K x, stepped
    as the discrete plant steps (semi-implicit Euler at ``plant_step``, the spring force taken at the
    step's start). Each tick the controller commands u_k = m(−kp x_k − kd v_k) − c r_{k−1} (the
    observer's estimate of the tick before; c = 1 with compensation), which reaches the plant one plant
    step late; the observer updates r_k = (1 − K_O h) r_{k−1} + K_O (m v_k − m v_{k−1} − h u_{k−1}).
    Checked against full simulations (default gains, 5 mm press): unstable above 0.208 N/mm at 50 Hz,
    0.401 at 100 Hz, 1.45 at 500 Hz; simulated, 0.2 / 0.4 / 1.5 N/mm came out right and 0.4 / 0.6 /
    2 N/mm wrong by +314 / +30 / +68 %.

    Args:
        stiffness: K, N/m. mass: effective mass of the fingertip along the squeeze axis, kg.
        kp, kd: controller gains, 1/s², 1/s. observer_gain: K_O, 1/s. period: control period h, s.
        plant_step: the plant's discrete step, s. compensation: the observed torque is fed back.
    """
    K, m, h, hp, c = float(stiffness), float(mass), float(period), float(plant_step), float(compensation)
    steps = max(1, round(h / hp))
    # Columns: the images of the basis states [x_k, v_k, v_{k-1}, r_{k-1}, u_{k-1}] over one tick.
    x, v, v_prev, r_prev, u_prev = np.eye(5)
    u = m * (-kp * x - kd * v) - c * r_prev
    r = (1.0 - observer_gain * h) * r_prev + observer_gain * (m * (v - v_prev) - h * u_prev)
    x_next, v_next = x.copy(), v.copy()
    with np.errstate(all="ignore"):  # an unstable loop may overflow: that is its answer
        for i in range(steps):
            v_next = v_next + hp / m * ((u_prev if i == 0 else u) - K * x_next)
            x_next = x_next + hp * v_next
        tick = np.vstack([x_next, v_next, v, r, u])
    if not np.all(np.isfinite(tick)):
        return float("inf")
    return float(np.max(np.abs(np.linalg.eigvals(tick))))


def stable_stiffness_limit(mass, **loop):
    """The stiffness, N/m, above which ``contact_loop_radius`` reaches 1 (same keyword arguments but
    the stiffness), to 1 %; inf if none below 1e7 N/m (10,000 N/mm)."""
    grid = np.geomspace(1.0, 1e7, 141)
    unstable = [k for k in grid if not contact_loop_radius(k, mass, **loop) < 1.0]
    if not unstable:
        return float("inf")
    high = unstable[0]
    low = high / grid[1] * grid[0]
    while high / low > 1.01:
        mid = np.sqrt(low * high)
        low, high = (mid, high) if contact_loop_radius(mid, mass, **loop) < 1.0 else (low, mid)
    return float(low)


def make_controller(plant, *, kp, kd, compensation, effort, period):
    """The controller diagram.

    Args:
        plant: finalized robot-only plant (num_positions == num_actuators).
        kp, kd: joint gains of the linearised loop, 1/s² and 1/s.
        compensation: subtract the observer's external torque (eq. 9).
        effort: torque limits, N·m (3,).
        period: control period at which the finger block samples the command, s (for the gain check).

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
    idc = builder.AddNamedSystem(
        "inverse_dynamics",
        InverseDynamicsController(plant, kp * np.ones(n), np.zeros(n), kd * np.ones(n), has_reference_acceleration=True),
    )
    compensate = builder.AddNamedSystem("compensation", Gain(-1.0 if compensation else 0.0, n))
    adder = builder.AddSystem(Adder(2, n))
    saturation = builder.AddNamedSystem("torque_limit", Saturation(-np.asarray(effort), np.asarray(effort)))
    builder.Connect(idc.get_output_port_control(), adder.get_input_port(0))
    builder.Connect(compensate.get_output_port(), adder.get_input_port(1))
    builder.Connect(adder.get_output_port(), saturation.get_input_port())
    builder.ExportInput(idc.get_input_port_estimated_state(), "state")
    builder.ExportInput(idc.get_input_port_desired_state(), "desired_state")
    builder.ExportInput(idc.get_input_port_desired_acceleration(), "desired_acceleration")
    builder.ExportInput(compensate.get_input_port(), "external_torque")
    builder.ExportOutput(saturation.get_output_port(), "actuation")
    diagram = builder.Build()
    diagram.set_name("controller")
    return diagram

