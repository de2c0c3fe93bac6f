"""The squeeze: cubic task-space moves along the squeeze axis and holds, in joint space by closed-form IK.

Protocols (``protocol_moves``): ``press`` (press to depth over the duration, then hold),
``press_release`` (press, hold, release to ``RELEASE_FRACTION`` of the depth over half the duration,
hold again; with more cycles, each presses back to depth over half the duration, holds, releases and
holds again) and ``rising`` (press and release cycles to depths rising to the depth). On a real
gearbox the friction stuck in a hold is unknown but takes opposite signs after pressing and after
releasing; the cycle estimator uses both branches. Every cycle after the first covers the same
deformations pressing and releasing, so the branches weigh alike; and the moves are what it learns from.

    @system
    name: squeeze_trajectory
    output_ports:
    - desired_state
    - desired_acceleration
    - desired_squeeze_speed
"""

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import PassThrough, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_leap.systems.finger_model import (
    FingerGeometry, forward_kinematics, inverse_kinematics, link_angles, planar_jacobian, squeeze_axis,
)


PROTOCOLS = ("press", "press_release", "rising")
PRESS_PORTS = ("desired_state", "desired_acceleration", "desired_squeeze_speed")  # what a press source outputs
RELEASE_FRACTION = 0.5


def protocol_moves(protocol, depth, duration, cycles=1):
    """The protocol as moves, each followed by a hold: [(from, to, time)], m, m, s.

    ``press``: to depth over the duration. ``press_release``: that, then releases to
    ``RELEASE_FRACTION`` of the depth and presses back, each over half the duration. ``rising``: cycles
    at depths rising in equal steps to the depth, each pressing to its depth and releasing to that
    fraction of it, at the press's mean speed (docs/decisions.md: what its cycles showed of an
    estimate at shallow depth)."""
    if protocol == "press":
        return [(0.0, depth, duration)]
    if protocol == "press_release":
        low = RELEASE_FRACTION * depth
        return [(0.0, depth, duration)] + [(depth, low, 0.5 * duration) if i % 2 == 0 else (low, depth, 0.5 * duration)
                                           for i in range(2 * cycles - 1)]
    moves, start = [], 0.0
    for i in range(1, cycles + 1):
        top = depth * i / cycles
        moves += [(start, top, duration * (top - start) / depth),
                  (top, RELEASE_FRACTION * top, duration * (1.0 - RELEASE_FRACTION) * top / depth)]
        start = RELEASE_FRACTION * top
    return moves


def protocol_end_time(protocol, duration, hold, cycles=1):
    """Length of the protocol, s (``cycles``: of press_release and rising; the times do not depend on the depth)."""
    return sum(time + hold for _, _, time in protocol_moves(protocol, 1.0, duration, cycles))


def cycle_end_times(protocol, duration, hold, cycles=1):
    """When each press-and-release cycle's last hold ends, s: the moments an estimate of the cycles so
    far can be taken with both branches alike (none for ``press``)."""
    if protocol == "press":
        return []
    ends = np.cumsum([time + hold for _, _, time in protocol_moves(protocol, 1.0, duration, cycles)])
    return [float(t) for t in ends[1::2]]


def squeeze_profile(t, protocol, depth, duration, hold, cycles=1):
    """Desired displacement along the squeeze axis for the protocol: (s, ṡ, s̈), m, m/s, m/s²."""
    start = 0.0
    moves = protocol_moves(protocol, depth, duration, cycles)
    for i, (a, b, time) in enumerate(moves):
        if t < start + time + hold or i == len(moves) - 1:
            s, sd, sdd = cubic(t - start, b - a, time)
            return a + s, sd, sdd
        start += time + hold
    raise AssertionError("unreachable")


def cubic(t, depth, duration):
    """Cubic displacement with zero velocity at both ends, then held: (s, ṡ, s̈) in m, m/s, m/s²."""
    tau = min(max(t / duration, 0.0), 1.0)
    s = depth * (3 * tau**2 - 2 * tau**3)
    if not 0.0 <= t < duration:
        return s, 0.0, 0.0
    return s, depth * (6 * tau - 6 * tau**2) / duration, depth * (6 - 12 * tau) / duration**2


def joint_reference(tip, tip_velocity, tip_acceleration, pitch, geometry: FingerGeometry):
    """Joint position, velocity and acceleration that move the tip as given with q1+q2+q3 = pitch, for
    one tip (2,) or many (N, 2) at once (the knots of a whole trajectory in one call).

    Velocity and acceleration solve [J; 1 1 1] q̇ = [ṗ; 0] and [J; 1 1 1] q̈ = [p̈ − J̇q̇; 0].
    """
    q = inverse_kinematics(tip, pitch, geometry)
    A = np.concatenate([planar_jacobian(q, geometry), np.ones(q.shape[:-1] + (1, 3))], axis=-2)

    def solve(top):  # [J; 1 1 1] x = [top; 0], knot by knot
        b = np.concatenate([top, np.zeros(top.shape[:-1] + (1,))], axis=-1)
        return np.linalg.solve(A, b[..., None])[..., 0]

    v = solve(np.asarray(tip_velocity, float))
    theta, omega = link_angles(q), link_angles(v)
    weighted = geometry.lengths * omega**2
    Jdot_v = -np.stack([np.sum(weighted * np.cos(theta), axis=-1), np.sum(weighted * np.sin(theta), axis=-1)], axis=-1)
    a = solve(np.asarray(tip_acceleration, float) - Jdot_v)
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


def squeeze_trajectory(*, contact_configuration, depth, duration, hold, geometry: FingerGeometry, knot_period,
                       protocol="press", cycles=1):
    """Joint-space squeeze as Drake trajectories: (q(t) as a cubic Hermite through exact IK knots,
    q̈_d(t) as a first-order hold through the exact accelerations, ṡ(t) the desired speed along the
    squeeze axis, m/s, as a first-order hold). Knots fall on the control ticks."""
    q0 = np.asarray(contact_configuration, float)
    check_reachable(q0, depth, geometry)
    tip0, n, pitch = forward_kinematics(q0, geometry), squeeze_axis(q0), float(np.sum(q0))
    times = np.arange(0.0, protocol_end_time(protocol, duration, hold, cycles) + knot_period, knot_period)
    s, sd, sdd = np.array([squeeze_profile(t, protocol, depth, duration, hold, cycles) for t in times]).T[..., None]
    q, v, a = (x.T for x in joint_reference(tip0 + s * n, sd * n, sdd * n, pitch, geometry))
    speed = sd.T
    return (PiecewisePolynomial.CubicHermite(times, q, v), PiecewisePolynomial.FirstOrderHold(times, a),
            PiecewisePolynomial.FirstOrderHold(times, speed))


def make_squeeze_trajectory(**kwargs):
    """The trajectory block: Drake TrajectorySources (C++: cheap to evaluate at every tick).

    Args: as ``squeeze_trajectory``.

    Ports:
        desired_state (output): [q_d, v_d], rad and rad/s (6).
        desired_acceleration (output): q̈_d, rad/s² (3).
        desired_squeeze_speed (output): ṡ_d, the desired speed along the squeeze axis, m/s (1):
            positive pressing, negative releasing, zero holding.
    """
    positions, accelerations, speed = squeeze_trajectory(**kwargs)
    return make_joint_trajectory(positions, accelerations, "squeeze_trajectory", {"desired_squeeze_speed": speed})


def make_joint_trajectory(positions, accelerations, name, extra=None):
    """A trajectory block from joint-space trajectories (``extra``: more outputs by name).

    Ports:
        desired_state (output): [q_d, v_d], rad and rad/s (6).
        desired_acceleration (output): q̈_d, rad/s² (3).
    """
    builder = DiagramBuilder()
    sources = {"desired_state": TrajectorySource(positions, output_derivative_order=1),
               "desired_acceleration": TrajectorySource(accelerations)} | dict(
                   (key, TrajectorySource(value)) for key, value in (extra or {}).items())
    for key, source in sources.items():
        builder.ExportOutput(builder.AddNamedSystem(key, source).get_output_port(), key)
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram


def press_pass_through(n):
    """The press ports (``PRESS_PORTS``: joint state 2n, acceleration n, squeeze speed 1) passed
    through, for a command source outside the diagram."""
    builder = DiagramBuilder()
    for name, size in zip(PRESS_PORTS, (2 * n, n, 1)):
        through = builder.AddNamedSystem(name, PassThrough(size))
        builder.ExportInput(through.get_input_port(), name)
        builder.ExportOutput(through.get_output_port(), name)
    diagram = builder.Build()
    diagram.set_name("press_input")
    return diagram
