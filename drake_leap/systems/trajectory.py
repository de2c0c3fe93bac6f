"""The squeeze: a cubic task-space press along the squeeze axis, then a hold, in joint space by closed-form IK.

    @system
    name: squeeze_trajectory
    output_ports:
    - desired_state
    - desired_acceleration
"""

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_leap.systems.finger_model import (
    FingerGeometry, forward_kinematics, inverse_kinematics, link_angles, planar_jacobian, squeeze_axis,
)


def cubic(t, depth, duration):
    """Cubic displacement with zero velocity at both ends, then held: (s, ṡ, s̈) in m, m/s, m/s²."""
    tau = min(max(t / duration, 0.0), 1.0)
    s = depth * (3 * tau**2 - 2 * tau**3)
    if not 0.0 <= t < duration:
        return s, 0.0, 0.0
    return s, depth * (6 * tau - 6 * tau**2) / duration, depth * (6 - 12 * tau) / duration**2


def joint_reference(tip, tip_velocity, tip_acceleration, pitch, geometry: FingerGeometry):
    """Joint position, velocity and acceleration that move the tip as given with q1+q2+q3 = pitch.

    Velocity and acceleration solve [J; 1 1 1] q̇ = [ṗ; 0] and [J; 1 1 1] q̈ = [p̈ − J̇q̇; 0].
    """
    q = inverse_kinematics(tip, pitch, geometry)
    A = np.vstack([planar_jacobian(q, geometry), np.ones(3)])
    v = np.linalg.solve(A, np.append(tip_velocity, 0.0))
    theta, omega = link_angles(q), link_angles(v)
    Jdot_v = -(geometry.lengths * omega**2) @ np.column_stack([np.cos(theta), np.sin(theta)])
    a = np.linalg.solve(A, np.append(np.asarray(tip_acceleration) - Jdot_v, 0.0))
    return q, v, a


def check_reachable(contact_configuration, depth, geometry: FingerGeometry, samples=51):
    """Raises ValueError if pressing ``depth`` m from the contact configuration leaves the workspace."""
    q0 = np.asarray(contact_configuration, float)
    tip0, n = forward_kinematics(q0, geometry), squeeze_axis(q0)
    for s in np.linspace(0.0, depth, samples):
        try:
            inverse_kinematics(tip0 + s * n, np.sum(q0), geometry)
        except ValueError as e:
            raise ValueError(f"depth {depth * 1e3:g} mm is beyond the finger's reach: {e}") from None


def squeeze_trajectory(*, contact_configuration, depth, duration, hold, geometry: FingerGeometry, knot_period):
    """Joint-space squeeze as Drake trajectories: (q(t) as a cubic Hermite through exact IK knots,
    q̈_d(t) as a first-order hold through the exact accelerations). Knots fall on the control ticks."""
    q0 = np.asarray(contact_configuration, float)
    check_reachable(q0, depth, geometry)
    tip0, n, pitch = forward_kinematics(q0, geometry), squeeze_axis(q0), float(np.sum(q0))
    times = np.arange(0.0, duration + hold + knot_period, knot_period)
    q, v, a = np.array(
        [joint_reference(tip0 + s * n, sd * n, sdd * n, pitch, geometry) for s, sd, sdd in (cubic(t, depth, duration) for t in times)]
    ).transpose(1, 2, 0)
    return PiecewisePolynomial.CubicHermite(times, q, v), PiecewisePolynomial.FirstOrderHold(times, a)


def make_squeeze_trajectory(**kwargs):
    """The trajectory block: Drake TrajectorySources (C++: cheap to evaluate at every integrator step).

    Args: as ``squeeze_trajectory``.

    Ports:
        desired_state (output): [q_d, v_d], rad and rad/s (6).
        desired_acceleration (output): q̈_d, rad/s² (3).
    """
    positions, accelerations = squeeze_trajectory(**kwargs)
    builder = DiagramBuilder()
    state = builder.AddNamedSystem("desired_state", TrajectorySource(positions, output_derivative_order=1))
    acceleration = builder.AddNamedSystem("desired_acceleration", TrajectorySource(accelerations))
    builder.ExportOutput(state.get_output_port(), "desired_state")
    builder.ExportOutput(acceleration.get_output_port(), "desired_acceleration")
    diagram = builder.Build()
    diagram.set_name("squeeze_trajectory")
    return diagram
