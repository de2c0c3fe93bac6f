"""What the hand's own measurements make of a pinch (docs/pinch.md): the force squeezing the object,
from one momentum observer over the whole hand, and the pads' separation; whether the object stayed,
or moved in the grasp; and its stiffness, with a 95 % interval and a status. Nothing here reads the
simulation's truth: only the logged joint angles, velocities and torques (``pinch.run_grasp``'s logs),
and the plan's timing (the grasp's ``release_s``, ``press_start_s``, ``press_s``).
"""

from typing import NamedTuple

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from drake_leap.systems.cycle_estimator import Z95, hac_fit
from drake_leap.systems.estimator import lag_step
from drake_leap.systems.finger_model import momentum_terms
from drake_leap.systems.leap_hand import FINGERS, PAD_FRAMES, PAD_RADIUS_M, pad_points
from drake_leap.systems.observer import measured_tick, observer_step

OBSERVER_GAIN_PER_S = 50.0
SETTLED_S = 5.0 / OBSERVER_GAIN_PER_S  # five of the observer's time constants: its lag has settled
# A direction of a pad's force its joints see at under this share of the best seen one is not
# estimated (taken as zero): in the pinch the index's abduction axis passes near its pad, so the
# force across the finger's plane barely loads a joint, and passes through unobservable as it presses.
WEAKEST_TRUSTED = 0.1


class Squeeze(NamedTuple):
    """``squeeze_from_both_sides``' answer, per logged tick."""

    force: np.ndarray  # the force squeezing the object, N, one row per contact normal
    separation: np.ndarray  # the pads' separation, m
    per_torque: np.ndarray  # how the first normal's force moves with each joint's torque at rest, N/(N·m), by generalized velocity


def squeeze_from_both_sides(plant, logs, tilts=((0.0, 0.0),), gain=OBSERVER_GAIN_PER_S, period=None):
    """The force squeezing the object (N, one row per contact normal in ``tilts``), the pads'
    separation (m), through the observer's lag, and how the first row moves with each joint's torque
    at rest (``Squeeze``), per logged tick, from what the hand measures alone:
    one momentum observer over all 16 joints of the hand-only ``plant`` (the joint torques as
    applied), each finger's pad force from its own joints' residual (least squares of r_f = J_fᵀ F at
    the pad's contact point), the mean of both along the line between the pads, across gravity. The
    contact point is where the pad's normal meets its surface: along the line between the pads, or
    tilted from it by (up, side), tangents of the angles, up against gravity and aside of that line (``tilts``: the
    object's centre off the line moves both contacts so). The logged ``torque`` is by actuator (motor
    ID); the observer's is by generalized velocity (each finger's MCP before its abduction). ``period``:
    the observer's tick, s (None: each tick's measured ``interval`` in the logs where a hand logged
    one, else the logs' own spacing), so that a late tick adds noise and no bias."""
    context, q, v = plant.CreateDefaultContext(), logs["state"][:, :16], logs["state"][:, 16:]
    period = tick_lengths(logs, gain) if period is None else np.full(len(logs["time"]), float(period))
    torque = logs["torque"] @ plant.MakeActuationMatrix().T  # the motors' torques (by motor) as generalized forces
    columns = {f: [plant.GetJointByName(str(i)).velocity_start() for i in FINGERS[f]] for f in PAD_FRAMES}
    frames = {f: plant.GetFrameByName(name) for f, name in PAD_FRAMES.items()}
    n = len(q)
    r, line = np.zeros((n, 16)), np.zeros((n, 3))
    spatial = {f: np.zeros((n, 6, len(columns[f]))) for f in frames}  # each pad's spatial Jacobian at its centre
    p_prev, beta_prev = momentum_terms(plant, context, q[0], v[0])
    for k in range(n):  # what needs the plant, tick by tick; the rest at once, below
        p, beta = momentum_terms(plant, context, q[k], v[k])
        if k > 0:  # the torque held over the tick just ended is the one computed at its start
            r[k] = observer_step(r[k - 1], p, p_prev, torque[k - 1], beta, beta_prev, gain, period[k])
        line[k] = frames["thumb"].CalcPoseInWorld(context).translation() - frames["index"].CalcPoseInWorld(context).translation()
        for f in frames:
            spatial[f][k] = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, frames[f], np.zeros(3),
                                                              plant.world_frame(), plant.world_frame())[:, columns[f]]
        p_prev, beta_prev = p, beta
    distance = np.linalg.norm(line, axis=1)
    up = -plant.gravity_field().gravity_vector() / np.linalg.norm(plant.gravity_field().gravity_vector())
    # Across gravity only: the friction carrying the object's weight is along it, and would leak
    # into a pad line that tilts as the index closes.
    across = line - np.outer(line @ up, up)
    axis = across / np.linalg.norm(across, axis=1, keepdims=True)
    side = np.cross(axis, up)
    weights = np.zeros((len(tilts), n, 16))  # the squeeze as a linear map of the residual, per tick
    for row, (tilt_up, tilt_side) in enumerate(tilts):
        for finger, sign in (("index", -1.0), ("thumb", 1.0)):
            # At the pad's contact point, where the force acts: the friction carrying the weight
            # there has a moment about the pad's centre that its Jacobian would take for force.
            normal = -sign * line / distance[:, None] + tilt_up * up + tilt_side * side
            offset = PAD_RADIUS_M * normal / np.linalg.norm(normal, axis=1, keepdims=True)
            angular, linear = spatial[finger][:, :3], spatial[finger][:, 3:]
            J = linear + np.cross(angular, offset[:, :, None], axis=1)  # v = v_o + ω × p: the columns' ω × p
            # The object's force on the pad, least squares (rcond as lstsq's: weak directions not estimated).
            to_force = np.linalg.pinv(np.swapaxes(J, 1, 2), rcond=WEAKEST_TRUSTED)
            weights[row][:, columns[finger]] += 0.5 * sign * np.einsum("ki,kij->kj", axis, to_force)
    # At rest the residual is −(τ + β): the squeeze moves by −weights per N·m of a joint's torque.
    return Squeeze(np.einsum("tkj,kj->tk", weights, r), lagged_separation(distance, gain, period), -weights[0])


def lagged_separation(distance, gain, period):
    """The pads' separation, m, through the observer's lag (so that it lines up with the force);
    ``period``: each tick's length, s (the one ending at it)."""
    separation = np.empty_like(distance)
    separation[0] = distance[0]
    for k in range(1, len(distance)):
        separation[k] = lag_step(separation[k - 1], distance[k], distance[k - 1], gain, period[k])
    return separation


def tick_lengths(logs, gain):
    """Each tick's length, s, the one ending at it: the hand's measured ``interval`` where the logs
    have one (``systems.observer.measured_tick``: within (0, 1/K_O]), else the logs' own spacing."""
    intervals = logs.get("interval")
    if intervals is None or not np.all(np.isfinite(intervals)):
        return np.full(len(logs["time"]), float(np.median(np.diff(logs["time"]))))
    return np.array([measured_tick(i, gain) for i in np.asarray(intervals, float)])


DROP_SHARE = 0.25  # of the grip at release: a held object's squeeze never falls that far (the press adds)


def measured_outcome(grasp, force, times):
    """Whether the object stayed, from what the hand measures (``squeeze_from_both_sides``' force):
    {"status": "held"} or {"status": "stopped", "stop_reason": ...} once, after the placing hand let
    go and the observer settled (5/K_O), the squeeze fell below ``DROP_SHARE`` of the grip it had then
    and stayed there for as long (a heavy object's bounce in the press dips it for a tick or two)."""
    grip = float(np.interp(grasp.release_s, times, force))
    low = (times >= grasp.release_s + SETTLED_S) & (force < DROP_SHARE * grip)
    span = max(int(round(SETTLED_S / np.median(np.diff(times)))), 1)
    stays = np.convolve(low.astype(int), np.ones(span, int), "valid") == span  # low for ``span`` ticks from each
    late = np.flatnonzero(stays)
    if grip <= 0.0 or late.size:
        at = float(times[late[0]]) if late.size else grasp.release_s
        return {"status": "stopped", "stop_reason": f"the object slipped out of the grasp and fell: the pads' squeeze went from {grip:.3f} N at release "
                                                    f"to under {DROP_SHARE:.0%} of it at t = {at:.2f} s"}
    return {"status": "held"}


NUMBERED = ("converged", "not_converged")  # the statuses that give a number
PRECISION = 0.02  # a pinch estimate is ``converged`` once its interval's half-width is within 2 % of it
# How far the object's centre may sit off the line between the pads, as the tangent of the angle
# it tilts each contact's normal by (an assumption; docs/pinch.md): it moves the contact points, and
# with them the moment of the friction that carries the weight.
CONTACT_TILT = 0.2
TILTS = ((0.0, 0.0), (CONTACT_TILT, 0.0), (0.0, CONTACT_TILT))  # the line, tilted up, tilted aside
# The stiffest the pinch is taken to measure, N/m (docs/pinch.md): from 0.15 to 1.5 N/mm at 40 and
# 60 mm its intervals held the truth, the error growing with K (to +4.3 % at 40 mm); a 40 mm object
# of 2 N/mm read +10 %, one of 5 N/mm −56 %, a rigid one −96 %, each outside its interval (the pads'
# approach stops growing with K: 0.85 mm at 2 and at 5 N/mm). Beyond it a pinch says
# ``stiffer_than_measurable``, with a lower bound.
MEASURABLE_N_PER_M = 1000.0


def branch_fit(t, force, separation, grasp):
    """(K N/m, its HAC standard error, K of the press alone, K of the release alone): the squeeze
    ``force`` on the pads' approach (x = − separation) over both branches of the press at constant
    speed, each once the lag has settled after its turn, F = K x + f sgn ẋ + c."""
    start, half = grasp.press_start_s, grasp.press_s
    press = (t > start + SETTLED_S) & (t < start + half)
    release = (t > start + half + SETTLED_S) & (t < start + 2 * half)
    rows = press | release
    samples = np.column_stack([-separation[rows], np.where(press[rows], 1.0, -1.0), force[rows], np.ones(rows.sum())])
    fit = hac_fit(samples, origin=True)
    alone = [np.linalg.lstsq(np.column_stack([-separation[m], np.ones(m.sum())]), force[m], rcond=None)[0][0]
             for m in (press, release)]
    return float(fit.coefficients[0]), float(np.sqrt(fit.covariance[0, 0])), *alone


SLIP_DRIFT = 0.02  # of the press's swing in the squeeze: more than that while the pads hold still is the object moving


def hold_drift(grasp, t, force):
    """(how far the squeeze moved over the hold after the press, N, from when the observer has
    settled after the release to the end; how far the press moved it, N): the pads hold still then,
    so a held object's squeeze stays; one sliding or rolling in the grasp changes it."""
    swing = np.interp(grasp.press_start_s + grasp.press_s, t, force) - np.interp(grasp.press_start_s, t, force)
    hold = final_hold(grasp, t)
    return float(force[hold][-1] - force[hold][0]), float(swing)


def final_hold(grasp, t):
    """The ticks of the hold after the press, once the observer has settled after the release."""
    return t >= grasp.press_start_s + 2 * grasp.press_s + SETTLED_S


def reading_step(readings):
    """The readings' resolution as they show it: the smallest step between two distinct values of any
    column (the hand's motors alike; 0 where none changed). A motor reports whole counts (an
    encoder's 2π/4096 rad, 1 mA of current), so its readings' steps are a count's; a simulation's
    are as fine as its arithmetic. NaNs are left out."""
    readings = np.asarray(readings, float)
    columns = (readings[:, None] if readings.ndim == 1 else readings).T
    gaps = [g[g > 0.0] for g in (np.diff(np.unique(column)) for column in columns)]
    gaps = np.concatenate(gaps) if gaps else np.zeros(0)
    return float(gaps.min()) if gaps.size else 0.0


def resolution_drift(plant, per_torque, logs, hold, gain=OBSERVER_GAIN_PER_S):
    """How far the squeeze can seem to move over the ``hold`` (a mask of the logs' ticks) with the
    object still, N, through ``per_torque`` (``Squeeze.per_torque``: the squeeze's weights per tick,
    by generalized velocity; those at the hold's end), each end of the hold rounded apart: one step of every motor's torque reading
    (``reading_step`` of the logged ``torque``), and, if any joint's velocity reading is not zero over
    the hold, one velocity step at every joint (the residual moves by K_O·M·Δv at a step of the
    momentum). The encoders' counts add next to nothing: a count moves gravity's torque on a link
    by some 1e-5 N·m, against a current count's 3.5e-4 (what one moves, the loop's current shows)."""
    last = np.flatnonzero(hold)[-1]
    weights = per_torque[last]
    bound = float(np.sum(np.abs(weights)) * reading_step(logs["torque"]))
    v = logs["state"][hold, 16:]
    if np.any(v != 0.0):
        context = plant.CreateDefaultContext()
        plant.SetPositions(context, logs["state"][last, :16])
        bound += gain * float(np.sum(np.abs(weights @ plant.CalcMassMatrix(context)))) * reading_step(v)
    return bound


def separation_per_joint(plant, q):
    """How the pads' separation moves with each joint at ``q`` (the plant's order), m/rad."""
    context = plant.CreateDefaultContext()
    index, thumb = pad_points(plant, context, q)
    line = (thumb - index) / np.linalg.norm(thumb - index)
    J = {f: plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kQDot, plant.GetFrameByName(name), np.zeros(3),
                                                   plant.world_frame(), plant.world_frame()) for f, name in PAD_FRAMES.items()}
    return line @ (J["thumb"] - J["index"])


def approach_rounding(plant, logs, grasp):
    """The standard deviation of the pads' measured approach over the press from the encoders'
    rounding, m: each joint's reading rounded to ``reading_step`` at the press's two ends, apart
    (uniform within half a count at each: a count's variance over 6 for the difference), through
    ``separation_per_joint`` at the press's deepest point. A joint that moves under a count over the
    press (the thumb, yielding) is read as still, and its part of the approach is missed."""
    q, t = logs["state"][:, :16], logs["time"]
    deepest = int(np.argmin(np.abs(t - (grasp.press_start_s + grasp.press_s))))
    return reading_step(q) * float(np.linalg.norm(separation_per_joint(plant, q[deepest]))) / np.sqrt(6.0)


def no_estimate(status, **why):
    """A pinch's estimate that gives no number: its ``status`` and why (``note`` or ``stop_reason``)."""
    return {"stiffness_n_per_m": None, "interval_n_per_m": [None, None], "half_width_percent": None, "status": status, **why}


def pinch_stiffness(grasp, t, force, separation, precision=PRECISION, resolution=0.0, approach_sd=0.0):
    """The object's stiffness from the press (``branch_fit`` of the squeeze per contact normal of
    ``TILTS``: ``squeeze_from_both_sides``' rows, at times ``t``). Returns {"stiffness_n_per_m",
    "interval_n_per_m", "half_width_percent", "status", "note"}. The 95 % interval is the fit's
    prewhitened HAC standard error, with the encoders' rounding of the approach (``approach_sd``, m:
    ``approach_rounding``, over the press's measured approach) in quadrature, plus two bounds: half
    the difference between the slopes the press and the release show alone (a spring has one), and
    how far the contacts' normals tilted by ``CONTACT_TILT`` move K. ``converged`` when the
    half-width is within ``precision``; ``slipped`` (no estimate) when the squeeze moved while the
    pads held still by more than ``SLIP_DRIFT`` of the press's swing and the readings' ``resolution``
    (N, ``resolution_drift``) together; a slope that is not positive, or a press that moved neither
    the pads nor the squeeze, is ``does_not_fit``; an estimate beyond ``MEASURABLE_N_PER_M`` is
    ``stiffer_than_measurable``, its interval [a lower bound, None]."""
    drift, swing = hold_drift(grasp, t, force[0])
    start, end = (np.interp(grasp.press_start_s + x, t, separation) for x in (0.0, grasp.press_s))
    if swing == 0.0 or start == end:
        return no_estimate("does_not_fit", note="the press moved neither the pads' separation nor the squeeze as read: "
                                                "press deeper, or check that both pads touch the object")
    k, se, press, release = branch_fit(t, force[0], separation, grasp)
    if not k > 0.0:
        return no_estimate("does_not_fit", note=f"the squeeze fell as the pads closed (slope {k:.3g} N/m): not a spring; "
                                                "check that both pads touch the object, and that it did not slide between them")
    if abs(drift) > SLIP_DRIFT * abs(swing) + resolution:
        return no_estimate("slipped", note=f"the squeeze moved by {100 * drift / swing:+.0f} % of the press's swing while the pads held "
                                           f"still (more than {100 * SLIP_DRIFT:.0f} % and the readings' resolution, "
                                           f"{100 * resolution / abs(swing):.0f} %): the object moved in the grasp; grip it more firmly, "
                                           "or where it is less slippery")
    geometry = sum(abs(branch_fit(t, tilted, separation, grasp)[0] - k) for tilted in force[1:])
    rounding = k * approach_sd / abs(start - end)
    half_width = Z95 * np.hypot(se, rounding) + 0.5 * abs(press - release) + geometry  # two independent random parts
    half_width = float(half_width)
    share = half_width / k
    if k > MEASURABLE_N_PER_M:
        low = float(min(k - half_width, MEASURABLE_N_PER_M))
        return no_estimate("stiffer_than_measurable", interval_n_per_m=[low, None],
                           note=f"K ≥ {1e-3 * low:.3f} N/mm: stiffer than the pinch was found to measure "
                                f"({1e-3 * MEASURABLE_N_PER_M:g} N/mm; beyond, its estimates left their intervals)")
    return {"stiffness_n_per_m": k, "interval_n_per_m": [max(k - half_width, 0.0), k + half_width],
            "half_width_percent": 100.0 * share, "status": "converged" if share <= precision else "not_converged",
            "note": None}


def hand_estimate(grasp, plant, logs, precision=PRECISION):
    """What the hand's own logs (``time``, ``state``, ``torque``) of a pinch make of it, through the
    hand-only ``plant``: (the squeeze per contact normal of ``TILTS``, N; the pads' separation, m;
    the estimate: ``pinch_stiffness``'s if the object stayed, else ``measured_outcome``'s ``stopped``,
    or ``stopped`` where the logs end before the final hold does: a run stopped early)."""
    t = logs["time"]
    ends = no_estimate("stopped", stop_reason=f"the log ends at t = {t[-1]:.2f} s, before the pinch's hold ended at "
                                              f"{grasp.end_s:.2f} s: too short to estimate from") if len(t) else None
    if len(t) < 2 or t[-1] < grasp.release_s + SETTLED_S:  # a run stopped early: its log is kept, and says where it ended
        return np.zeros((len(TILTS), len(t))), np.zeros(len(t)), ends
    force, separation, per_torque = squeeze_from_both_sides(plant, logs, TILTS)
    outcome = measured_outcome(grasp, force[0], t)
    if outcome["status"] != "held":
        return force, separation, no_estimate(**outcome)
    if t[-1] < grasp.end_s - 1.5 * float(np.median(np.diff(t))):
        return force, separation, ends
    resolution = resolution_drift(plant, per_torque, logs, final_hold(grasp, t))
    return force, separation, pinch_stiffness(grasp, t, force, separation, precision, resolution,
                                              approach_rounding(plant, logs, grasp))
