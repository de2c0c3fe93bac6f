"""The press governor: between the squeeze trajectory and the controller, it ends the press early.

It passes the trajectory's desired state and acceleration through until the observed pressing force
reaches the press's force limit, or (when asked) the stiffness interval's half-width is within the
precision; then it latches and holds the finger where it measured it, at rest. After a precision stop
it holds briefly and releases: a cubic back to the contact configuration, so that the object is
deformed no more than needed. Holding where the finger is (not where the plan was) matters against a
stiff object: the plan has run ahead of the finger, and the controller's compensation would turn the
gap into a force growing without bound.

    @system
    name: PressGovernor
    input_ports:
    - planned_state
    - planned_acceleration
    - state
    - tip_force
    - stiffness
    - stiffness_interval
    output_ports:
    - desired_state
    - desired_acceleration
    - press_phase
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_leap.systems.estimator import relative_half_width
from drake_leap.systems.lifetime import weak_method
from drake_leap.systems.trajectory import cubic

PRESSING, FORCE_LIMIT, PRECISION = 0.0, 1.0, 2.0
PHASES = {PRESSING: "pressing", FORCE_LIMIT: "force_limit", PRECISION: "precision"}


@dataclass(frozen=True)
class GovernorSettings:
    """force_limit, N: the press ends once the observed pressing force reaches it; precision: relative
    half-width of the 95 % interval that ends it (None: never); settle, s: hold after a precision stop;
    release, s: time of the cubic back to the contact configuration."""

    force_limit: float
    precision: float | None = None
    settle: float = 0.2
    release: float = 0.5


def latch(phase, force, theta, low, high, settings: GovernorSettings):
    """The phase after a tick: stays once latched; the force limit first, then the precision."""
    if phase != PRESSING:
        return phase
    if force >= settings.force_limit:
        return FORCE_LIMIT
    if settings.precision is not None and relative_half_width(theta, low, high) <= settings.precision:
        return PRECISION
    return PRESSING


def held_reference(phase, t, t_latch, q_hold, q_contact, settings: GovernorSettings):
    """(q, v, a) desired after a latch: at rest where the finger was, then (precision) back to contact."""
    s, sd, sdd = (0.0, 0.0, 0.0)
    if phase == PRECISION:
        s, sd, sdd = cubic(t - t_latch - settings.settle, 1.0, settings.release)
    dq = np.asarray(q_contact) - np.asarray(q_hold)
    return q_hold + s * dq, sd * dq, sdd * dq


class PressGovernor(LeafSystem):
    """Discrete latch at the control rate (state: phase, latch time, joint angles held).

    Ports:
        planned_state (input): the trajectory's [q_d, v_d], rad, rad/s (6).
        planned_acceleration (input): the trajectory's q̈_d, rad/s² (3).
        state (input): measured [q, v], rad, rad/s (6).
        tip_force (input): observer's force of the object on the fingertip, finger plane of H, N (2).
        stiffness (input): estimate K̂, N/m (1).
        stiffness_interval (input): its 95 % interval [low, high], N/m (2).
        desired_state (output): [q_d, v_d] for the controller, rad, rad/s (6).
        desired_acceleration (output): q̈_d for the controller, rad/s² (3).
        press_phase (output): 0 pressing (as planned), 1 held at the force limit, 2 stopped at the
            precision (held, then released) (1).
    """

    def __init__(self, *, contact_configuration, squeeze_axis, settings: GovernorSettings, period):
        super().__init__()
        self._q0, self._n, self._settings = np.asarray(contact_configuration, float), np.asarray(squeeze_axis, float), settings
        self._planned_state = self.DeclareVectorInputPort("planned_state", 6)
        self._planned_acceleration = self.DeclareVectorInputPort("planned_acceleration", 3)
        self._state = self.DeclareVectorInputPort("state", 6)
        self._force = self.DeclareVectorInputPort("tip_force", 2)
        self._stiffness = self.DeclareVectorInputPort("stiffness", 1)
        self._interval = self.DeclareVectorInputPort("stiffness_interval", 2)
        self._latch = self.DeclareDiscreteState(5)  # phase, latch time, q held (3)
        self.DeclareVectorOutputPort("desired_state", 6, weak_method(self._calc_state),
                                     prerequisites_of_calc={self._planned_state.ticket(), self.xd_ticket(), self.time_ticket()})
        self.DeclareVectorOutputPort("desired_acceleration", 3, weak_method(self._calc_acceleration),
                                     prerequisites_of_calc={self._planned_acceleration.ticket(), self.xd_ticket(), self.time_ticket()})
        self.DeclareVectorOutputPort("press_phase", 1, weak_method(self._calc_phase), prerequisites_of_calc={self.xd_ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _calc_phase(self, context, output):
        output.SetAtIndex(0, context.get_discrete_state(self._latch).GetAtIndex(0))

    def _held(self, context):
        phase, t_latch, *q_hold = context.get_discrete_state(self._latch).value()
        if phase == PRESSING:
            return None
        return held_reference(phase, context.get_time(), t_latch, np.array(q_hold), self._q0, self._settings)

    def _calc_state(self, context, output):
        held = self._held(context)
        output.SetFromVector(self._planned_state.Eval(context) if held is None else np.concatenate(held[:2]))

    def _calc_acceleration(self, context, output):
        held = self._held(context)
        output.SetFromVector(self._planned_acceleration.Eval(context) if held is None else held[2])

    def _update(self, context, state):
        latch_state = context.get_discrete_state(self._latch).value()
        if latch_state[0] != PRESSING:
            return
        low, high = self._interval.Eval(context)
        phase = latch(PRESSING, -float(self._n @ self._force.Eval(context)), self._stiffness.Eval(context)[0], low, high, self._settings)
        if phase != PRESSING:
            q = self._state.Eval(context)[:3]
            state.get_mutable_vector(self._latch).SetFromVector(np.concatenate([[phase, context.get_time()], q]))
