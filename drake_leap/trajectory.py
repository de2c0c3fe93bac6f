"""The squeeze: a cubic task-space press along the squeeze axis, then a hold, in joint space by closed-form IK.

    @system
    name: SqueezeTrajectory
    output_ports:
    - desired_state
    - desired_acceleration
"""

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_leap.finger import FingerGeometry, forward_kinematics, inverse_kinematics, link_angles, planar_jacobian, squeeze_axis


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


class SqueezeTrajectory(LeafSystem):
    """Desired joint state and acceleration for the squeeze, from the contact configuration.

    Ports:
        desired_state (output): [q_d, v_d], rad and rad/s (6).
        desired_acceleration (output): a_d, rad/s² (3).
    """

    def __init__(self, *, contact_configuration, depth, duration, geometry: FingerGeometry):
        super().__init__()
        q0 = np.asarray(contact_configuration, float)
        check_reachable(q0, depth, geometry)
        self._tip0, self._n, self._pitch = forward_kinematics(q0, geometry), squeeze_axis(q0), float(np.sum(q0))
        self._depth, self._duration, self._geometry = depth, duration, geometry
        self.DeclareVectorOutputPort("desired_state", 6, lambda c, out: out.SetFromVector(np.concatenate(self.reference(c.get_time())[:2])))
        self.DeclareVectorOutputPort("desired_acceleration", 3, lambda c, out: out.SetFromVector(self.reference(c.get_time())[2]))

    def reference(self, t):
        """(q_d, v_d, a_d) at time t."""
        s, sd, sdd = cubic(t, self._depth, self._duration)
        return joint_reference(self._tip0 + s * self._n, sd * self._n, sdd * self._n, self._pitch, self._geometry)
