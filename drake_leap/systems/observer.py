"""Generalized-momentum disturbance observer: external joint torque and fingertip force.

With p = M(q) v the finger obeys ṗ = τ + Cᵀ(q,v) v − g(q) + τ_ext. The residual
r = K_O [p − p(0) − ∫(τ + Cᵀv − g + r) dt] is a first-order low-pass of τ_ext (ṙ = K_O(τ_ext − r)).
Discretised at the control period h, with the model terms integrated by the trapezoid rule (τ, as
measured at a tick, is the torque held over the tick just ended):

    r_k = (1 − K_O h) r_{k−1} + K_O [p_k − p_{k−1} − h τ_k − h (β_k + β_{k−1})/2],   β = Cᵀv − g.

The motors act on a command some time δ after the tick whose state it was computed from (``actuation_delay``:
the simulated motors one plant step, a real Dynamixel when the Goal Current packet arrives, after the
sensors were read), so over the tick just ended the torque was the one measured a tick earlier for δ
and τ_k for the rest: h τ_k above is then δ τ_{k−1} + (h − δ) τ_k, exactly. (Taking h τ_k makes the
residual lead the external torque by about δ, a bias the rate terms of an object model take up.)

The fingertip force is F = pinv(Jᵀ) r. For the object models' fits (``model_fits``), which predict
the lag of the force averaged over each tick, ``force_step`` lags in force space instead: the tick's
innovation of r through the tick's mean Jacobian J̄ = (J_k + J_{k−1})/2,

    F_k = (1 − K_O h) F_{k−1} + pinv(J̄ᵀ) (r_k − (1 − K_O h) r_{k−1}).

pinv(J_kᵀ) r_k mixes J at the tick with torques of the lag's past ticks: as the finger turns over the
press that biases the force by about the observer's time constant times J's rate (a Kelvin–Voigt
c −1.4 % → −0.2 %; the two agree when J stands still, as in the hold). The port keeps pinv(J_kᵀ) r_k
(what the governor and the online estimators read), the fits take ``lagged_tip_force`` of the log.
The seed paper's eq. (12) writes C q̇ and eq. (14) J⁻¹; these
are the correct forms.

On real motors each joint's r also holds what the calibration cannot predict, and it differs by joint:
a sliding joint's torque is known to the calibration's uncertainty, a stuck one's only to its friction
band (``torque_model.joint_torque_spread``), which r keeps for its lag after the joint breaks free
(the band through the same lag). With three joints and one unknown, the force of an object pressing
along the squeeze axis n, ``pressing_force`` is the weighted least squares of r = −Jᵀn F over the
joints, each by 1/spread²: the sliding joints tell it (on the realistic hands the MCP is stuck for
a third to a half of a press; pinv(Jᵀ)'s equal weights let its band reach the force). It takes the
object's force along n, as the spring model does: a sideways force at the pad (its friction) reaches
it, about 0.13-0.34 N per N at the default pose, where pinv(Jᵀ) fits it apart (docs/decisions.md says why both
components are not fitted).

    @system
    name: MomentumObserver
    input_ports:
    - state
    - torque_measured
    - reading_interval (optional)
    output_ports:
    - external_torque
    - tip_force
    - external_torque_uncertainty
    - pressing_force
    - pressing_force_bound
"""

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_leap.systems.finger_model import FingerDynamics
from drake_leap.systems.torque_model import TorqueModel, joint_torque, joint_torque_spread, stuck_band


def measured_tick(interval, gain):
    """A measured tick's length as the observer integrates over it, s: within (0, 1/K_O], so that the
    residual's lag 1 − K_O·h stays non-negative however late a tick was (the estimators' lag alike)."""
    return float(min(max(interval, 1e-4), 1.0 / gain))


def observer_step(r, momentum, momentum_prev, torque, beta, beta_prev, gain, period):
    """One update of the momentum residual r (external joint torque estimate), N·m."""
    a = gain * period
    return (1.0 - a) * r + gain * (momentum - momentum_prev - period * (torque + 0.5 * (beta + beta_prev)))


def tip_force(external_torque, jacobian):
    """Fingertip force in the finger plane from joint torques, N: F = pinv(Jᵀ) τ = (J Jᵀ)⁻¹ J τ (the 2×2
    system solved in closed form: at every tick, np.linalg.solve's overhead is most of the cost)."""
    (a, b), (c, d) = (jacobian @ jacobian.T).tolist()
    e, f = (jacobian @ external_torque).tolist()
    det = a * d - b * c
    if det == 0.0:
        raise ValueError("the fingertip Jacobian is singular (a straight finger): the joint torques tell no force")
    return np.array([(d * e - b * f) / det, (a * f - c * e) / det])


def axis_coefficients(jacobian, axis, spread):
    """c with ``axis_force`` = c·τ, N/(N·m): weighted least squares of τ = −Jᵀ·axis·F over the joints,
    each by 1/spread² (alike where none is known), c = w a/Σ w a², a = −Jᵀ·axis."""
    a = (-(np.asarray(jacobian).T @ axis)).tolist()
    spread = np.asarray(spread, float).tolist()
    w = [1.0 / max(s, 1e-12) ** 2 for s in spread] if all(s > 0 for s in spread) else [1.0] * len(a)
    wa = [wi * ai for wi, ai in zip(w, a)]
    total = sum([x * ai for x, ai in zip(wa, a)])
    return np.array([x / total for x in wa]) if total != 0 else np.full(len(a), np.nan)


def axis_force(external_torque, jacobian, axis, spread):
    """The force pressing along the unit ``axis`` (H) that best explains the external joint torques, N
    (``axis_coefficients``)."""
    return float(axis_coefficients(jacobian, axis, spread) @ external_torque)


# Breakaway over kinetic friction allowed for: no figure is published for the XL330 (the realistic hands
# assume 1.1-1.5), and calibration sees only the kinetic level.
BREAKAWAY_RATIO = 1.5


def stuck_bound(reading, v, model: TorqueModel, bound):
    """What friction a stuck joint may hold beyond ``joint_torque``'s middle of its band, at most, N·m
    (0 on sliding joints): ``BREAKAWAY_RATIO`` times the kinetic level ``bound`` or its calibrated
    Coulomb level if higher, and half the gap between its two gains on the reading."""
    return stuck_band(reading, v, model, BREAKAWAY_RATIO * np.maximum(bound, model.coulomb))


def through_lag(lagged, sample, gain, period):
    """One tick of the observer's first-order lag on a signal (as r follows the external torque)."""
    a = gain * period
    return (1.0 - a) * np.asarray(lagged) + a * np.asarray(sample)


def residual_spread(band, lagged_band, sd, noise, gain, period):
    """(spread of r from the external torque, its band now), N·m, per joint: the band of stuck friction
    through the observer's lag, with the calibration's standard deviation ``sd`` and the reading's white
    ``noise`` through it (its steady standard deviation, √(a/(2−a)), a = K_O·h)."""
    a, lagged = gain * period, through_lag(lagged_band, band, gain, period)
    return np.sqrt(lagged * lagged + sd * sd + noise * noise * a / (2.0 - a)), lagged


def force_step(force, r, r_prev, jacobian, jacobian_prev, gain, period):
    """One update of the fits' fingertip force (see the module docstring), N: the residual's innovation
    r − (1 − K_O h) r_prev through the tick's mean Jacobian, lagged as r is."""
    lag = 1.0 - gain * period
    return lag * np.asarray(force) + tip_force(r - lag * np.asarray(r_prev), 0.5 * (jacobian + jacobian_prev))


def lagged_tip_force(external_torque, jacobians, gain, period):
    """The fits' fingertip force at each tick, N (N, 2), from the residual r (N, 3) each tick's update
    computed and the Jacobian (N, 2, 3) it used (``force_step`` from rest)."""
    force, out = np.zeros(2), np.zeros((len(external_torque), 2))
    for k in range(1, len(external_torque)):
        force = force_step(force, external_torque[k], external_torque[k - 1], jacobians[k], jacobians[k - 1], gain, period)
        out[k] = force
    return out


def held_torque(torque, torque_prev, delay, period):
    """The torque that acted on average over the tick just ended, N·m: ``torque_prev`` (measured a tick
    earlier) for the first ``delay`` of it, ``torque`` for the rest."""
    return torque + (delay / period) * (np.asarray(torque_prev) - torque)


def check_actuation_delay(delay, period):
    """Refuses an actuation delay outside [0, h]: a command acts by the next tick (the observer's
    model; h itself: a whole tick late, as the simulated motors at a plant step of the period)."""
    if not (math.isfinite(delay) and 0.0 <= delay <= period * (1 + 1e-9)):
        raise ValueError(f"actuation delay must be in [0, {period * 1e3:g}] ms at this rate, got {delay * 1e3:g} ms")


def check_observer_gain(gain, period):
    """Refuses K_O outside (0, 1/h]: the residual's lag 1 − K_O·h must not be negative. (The filter
    alone is stable up to K_O·h < 2, but beyond 1 it alternates sign every tick, and with the
    compensation fed back the finger oscillates: at 50 Hz, 80 and 99.99 1/s end at the 2 N force
    limit; 60 still converges.)"""
    if not (gain > 0 and gain * period <= 1.0 + 1e-12):
        raise ValueError(f"observer gain must be in (0, {1.0 / period:g}] 1/s at this rate (at most the rate), got {gain:g}")


class MomentumObserver(LeafSystem):
    """Discrete momentum observer at the control rate, reading only the finger block's contract ports.

    Ports:
        state (input): [q, v], rad, rad/s (6).
        torque_measured (input): motor torques applied (as measured), N·m (3); with a
            ``torque_model`` (a calibration) turned into the torque on the joints
            (``torque_model.joint_torque``); each taken to act ``actuation_delay`` s after its tick
            (``held_torque``).
        reading_interval (input, optional): the time since the last tick's reading, s (1): on a hand
            the wall clock's (``HardwareFinger``), which a busy computer makes uneven; unconnected,
            every tick is the period (the simulated finger).
        external_torque (output): τ̂_ext, N·m (3).
        tip_force (output): force of the environment on the fingertip, in the finger plane (x, y of the
            hand frame), N (2).
        external_torque_uncertainty (output): how far each joint's τ̂_ext may be from the external torque,
            N·m (3): 0 without a calibration (``residual_spread``).
        pressing_force (output): with a ``squeeze_axis`` (unit, H), the fingertip force's component
            pressing along it, N (1): ``axis_force`` of τ̂_ext, the joints weighted by that uncertainty.
        pressing_force_bound (output): with it, how far stuck friction may have put that force off, at
            most, N (1): each joint's ``stuck_bound`` through the lag and the force's coefficients
            (``stuck_friction_bound``, N·m a joint: the kinetic level allowed for; 0 without a calibration).
    """

    def __init__(self, plant, *, gain, period, torque_model: TorqueModel = None, actuation_delay=0.0,
                 squeeze_axis=None, stuck_friction_bound=0.0):
        super().__init__()
        check_observer_gain(gain, period)
        check_actuation_delay(actuation_delay, period)
        self._delay, self._stuck_friction_bound = float(actuation_delay), float(stuck_friction_bound)
        self._torque_model = None if torque_model is None or torque_model.is_identity else torque_model
        self._dynamics = FingerDynamics(plant)
        self._gain, self._period = float(gain), float(period)
        self._state = self.DeclareVectorInputPort("state", 6)
        self._torque = self.DeclareVectorInputPort("torque_measured", 3)
        self._reading_interval = self.DeclareVectorInputPort("reading_interval", 1)
        self._r = self.DeclareDiscreteState(3)
        self._force = self.DeclareDiscreteState(2)
        self._memory = self.DeclareDiscreteState(9)  # momentum, β and the measured torque at the previous tick
        self._started = self.DeclareDiscreteState(1)  # 0 until the first tick has been remembered
        self._band = self.DeclareDiscreteState(3)  # stuck friction's band through the lag, N·m
        self._spread = self.DeclareDiscreteState(3)
        self.DeclareStateOutputPort("external_torque", self._r)
        self.DeclareStateOutputPort("tip_force", self._force)
        self.DeclareStateOutputPort("external_torque_uncertainty", self._spread)
        self._axis = None if squeeze_axis is None else np.asarray(squeeze_axis, float)
        if self._axis is not None:
            self._pressing = self.DeclareDiscreteState(1)
            self.DeclareStateOutputPort("pressing_force", self._pressing)
            self._stuck, self._pressing_bound = self.DeclareDiscreteState(3), self.DeclareDiscreteState(1)
            self.DeclareStateOutputPort("pressing_force_bound", self._pressing_bound)
        # Offset 0 like every other periodic event of the diagram (hold, loggers), so that all fire at
        # bit-identical times and see the same context; the first tick only remembers p, β and τ.
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def tick(self, context):
        """The tick just ended, s: the measured interval where one is connected (``measured_tick``), else
        the period."""
        if not self._reading_interval.HasValue(context):
            return self._period
        return measured_tick(self._reading_interval.Eval(context)[0], self._gain)

    def _update(self, context, state):
        x = self._state.Eval(context)
        h = self.tick(context)
        p, beta, J = self._dynamics.terms(x[:3], x[3:])
        measured = self._torque.Eval(context)
        started = context.get_discrete_state(self._started).GetAtIndex(0)
        state.get_mutable_vector(self._memory).SetFromVector(np.concatenate([p, beta, measured]))
        state.get_mutable_vector(self._started).SetAtIndex(0, min(started + 1.0, 2.0))
        if not started:
            return
        memory = context.get_discrete_state(self._memory).value()
        # Over the first tick the previous command is no one's: a simulated hand starts holding the first
        # command, a real one reads its standby current at start-up. The delay counts from the second.
        mixed = self._delay and started > 1
        reading = held_torque(measured, memory[6:], min(self._delay, h), h) if mixed else measured
        torque, spread = reading, np.zeros(3)
        if self._torque_model is not None:
            model = self._torque_model
            torque = joint_torque(reading, x[3:], model)
            sd, band = joint_torque_spread(reading, x[3:], model)
            spread, lagged = residual_spread(band, context.get_discrete_state(self._band).value(), sd,
                                             model.gain_at_rest * np.asarray(model.noise), self._gain, h)
            state.get_mutable_vector(self._band).SetFromVector(lagged)
        r = observer_step(context.get_discrete_state(self._r).value(), p, memory[:3], torque, beta, memory[3:6],
                          self._gain, h)
        state.get_mutable_vector(self._r).SetFromVector(r)
        state.get_mutable_vector(self._force).SetFromVector(tip_force(r, J))
        state.get_mutable_vector(self._spread).SetFromVector(spread)
        if self._axis is not None:
            c = axis_coefficients(J, self._axis, spread)
            state.get_mutable_vector(self._pressing).SetAtIndex(0, float(c @ r))
            if self._torque_model is not None:  # stuck friction through the lag, as r holds it
                stuck = through_lag(context.get_discrete_state(self._stuck).value(), stuck_bound(
                    reading, x[3:], self._torque_model, self._stuck_friction_bound), self._gain, h)
                state.get_mutable_vector(self._stuck).SetFromVector(stuck)
                state.get_mutable_vector(self._pressing_bound).SetAtIndex(0, float(np.abs(c) @ stuck))
