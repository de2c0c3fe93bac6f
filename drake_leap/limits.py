"""The bounds of a trial and the checks of a scenario's values, run by ``Scenario.validate`` before
anything is built (docs/command_line.md, "Limits"). A leaf beside the scenario: it takes the scenario
as a value, and imports nothing above the blocks."""

import math
import os

import numpy as np

from drake_leap.systems.controller import check_gains
from drake_leap.systems.estimator import check_forgetting
from drake_leap.systems.finger_model import FingerGeometry, make_finger_plant, squeeze_axis
from drake_leap.systems.hands import HANDS, MOTOR_TYPES, check_hand_effects
from drake_leap.systems.model_selection import check_estimate_model
from drake_leap.systems.object_models import make_model
from drake_leap.systems.observer import check_actuation_delay, check_observer_gain
from drake_leap.systems.simulated_finger import contact_physics
from drake_leap.systems.spring_object import RIGID
from drake_leap.systems.trajectory import PROTOCOLS, check_reachable
from drake_leap.typed_yaml import check_field_types, short_repr

# Bounds of a trial, checked by Scenario.validate before anything is built (README, "Limits").
MAX_TICKS = 50_000  # control ticks in a trial: 1000 s at 50 Hz (a squeeze is 5 s), 100 s at 500 Hz
MAX_PLANT_STEPS = 500_000  # simulated plant steps: 1000 s at 2 ms, 71 s on the rigid object; about 2 min of wall time
MIN_PLANT_STEP_S = 1e-5  # 10 µs: finer than any object allowed needs (rigid: 142 µs at 50 Hz); only costs time
MIN_DEPTH_MM = 0.5  # ten times the estimator's 0.05 mm gate, above the encoders' ~0.1 mm at the fingertip
MIN_STIFFNESS_N_PER_MM = 1e-3  # softer, a 5 mm press pushes back with under 5 mN (one 1 mA step at the fingertip)
MAX_DIAMETER_MM = 150.0  # the hand is 0.15 m across: nothing larger fits between thumb and index
MAX_FORCE_LIMIT_N = 4.5  # the XL330's stall torque (0.52 N·m) holds at most 4.55 N along the squeeze axis
# The fingertip reaches 27 mm along the squeeze axis from the default contact pose: beyond 30 mm never trips.
MAX_DEFORMATION_LIMIT_MM = 30.0
MAX_SEED = 2**32 - 1  # numpy's seeds; a realistic hand is one draw of them


def validate_scenario(s, require_object, methods):
    """``Scenario.validate``: every check of this module, in order, before anything is built."""
    check_field_types(s)
    target = s.target()
    if target is None and require_object:
        raise ValueError("give an object or a stiffness")
    check_numbers(s, target)
    check_models(s, target)
    check_ticks(s)
    plant = make_finger_plant(s.hand_pose())
    check_reachable(s.contact_configuration_rad, s.depth_mm * 1e-3, FingerGeometry.from_plant(plant))
    if require_object:
        check_plant_steps(s, target, plant)
    check_hand(s, methods)  # the hand, motor, protocol, method and calibration, each by name
    check_grasp(s, target)


def check_custom_stiffness(k):
    """A custom object's stiffness, N/mm, if a number this simulator can press; ValueError otherwise."""
    if not (isinstance(k, (int, float)) and math.isfinite(k) and k > 0):
        raise ValueError(f"stiffness must be a positive number of N/mm, got {k}")
    if k < MIN_STIFFNESS_N_PER_MM:
        raise ValueError(f"stiffness {k:g} N/mm is below {MIN_STIFFNESS_N_PER_MM:g} N/mm: too soft for the finger to feel")
    if k > RIGID.stiffness_n_per_mm:
        raise ValueError(f"stiffness {k:g} N/mm is beyond the {RIGID.stiffness_n_per_mm:g} N/mm this simulator calls rigid (--object rigid)")
    return k


def check_hand(s, methods):
    """The hand, motor, protocol, method (one of ``methods``) and calibration, each by name; the paper's
    method with a calibration, which it would not use, is refused."""
    check_hand_effects(s.hand_effects)
    if not 0 <= s.seed <= MAX_SEED:
        raise ValueError(f"seed must be a whole number from 0 to {MAX_SEED}, got {short_repr(s.seed)}")
    if s.method == "paper" and s.calibration is not None:
        raise ValueError("method paper uses no calibration (it is the paper's, as published): give --method paper "
                         "or --calibration, not both")
    for name, value, known in (("hand", s.hand, HANDS), ("motor", s.motor, tuple(MOTOR_TYPES)),
                               ("protocol", s.protocol, (None,) + PROTOCOLS), ("method", s.method, methods)):
        if value not in known:
            raise ValueError(f"{name} must be one of {', '.join(k for k in known if k)}, got {short_repr(value)}")
    if s.calibration is not None and not os.path.isfile(s.calibration):
        raise ValueError(f"calibration must be a calibration file (drake-leap calibrate): no such file {s.calibration}")


def check_models(s, target):
    """The object model and its parameters (the catalogue's for the object, or for any stiffness when
    no object is named), and the estimate model's name."""
    check_estimate_model(s.estimate_model)
    if target is not None:
        s.true_model()
    elif s.object_model != "spring" or s.object_parameters:
        make_model(s.object_model, 1.0, s.object_parameters)


def check_numbers(s, target):
    """Signs, ranges and the list lengths; the values here are numbers (``check_field_types``)."""
    def positive(name, value, unit=""):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be positive, got {value:g}{unit}")

    positive("rate", s.rate_hz)
    positive("duration", s.duration_s)
    positive("depth", s.depth_mm)
    positive("plant time step", s.plant_time_step_s)
    if s.duration_s < s.period:  # the press is sampled at the ticks: a shorter one is a step
        raise ValueError(f"duration {s.duration_s:g} s is shorter than one control period "
                         f"({s.period:g} s at {s.rate_hz:g} Hz)")
    if not (math.isfinite(s.hold_s) and s.hold_s >= 0):
        raise ValueError(f"hold must be zero or positive, got {s.hold_s:g}")
    if s.press_cycles < 1:
        raise ValueError(f"cycles must be a whole number >= 1, got {s.press_cycles}")
    if s.depth_mm < MIN_DEPTH_MM:
        raise ValueError(f"depth {s.depth_mm:g} mm is below {MIN_DEPTH_MM:g} mm: too little to estimate "
                         "from (the estimator learns above 0.05 mm)")
    check_forgetting(s.forgetting)
    check_observer_gain(s.observer_gain_per_s, s.period)
    if s.actuation_delay_ms is not None:
        check_actuation_delay(s.actuation_delay_ms * 1e-3, s.period)
    if s.observer_gain_per_s * s.duration_s < 1.0:  # the observer's lag (1/K_O) longer than the press
        raise ValueError(f"observer gain {s.observer_gain_per_s:g} 1/s is too slow for a {s.duration_s:g} s press "
                         f"(at least {1 / s.duration_s:g} 1/s: its time constant within the press)")
    check_gains(s.kp, s.kd, s.period)
    positive("force limit", s.max_force_n)
    positive("press force", s.press_force_limit_n)
    if s.press_force_limit_n > s.max_force_n:
        raise ValueError(f"press force {s.press_force_limit_n:g} N is above the force limit {s.max_force_n:g} N")
    if not (math.isfinite(s.precision_percent) and 0 < s.precision_percent < 100):
        raise ValueError(f"precision must be a percentage in (0, 100), got {s.precision_percent:g}")
    for name, value in (("deformation resolution", s.deformation_resolution_mm), ("retardation time", s.retardation_time_s),
                        ("joint friction bound", 0.0 if s.joint_friction_bound_nm is None else s.joint_friction_bound_nm)):
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be zero or positive, got {value:g}")
    if s.max_force_n > MAX_FORCE_LIMIT_N:
        raise ValueError(f"force limit {s.max_force_n:g} N is beyond the {MAX_FORCE_LIMIT_N:g} N the finger's "
                         "motors can press (it would never trip)")
    positive("deformation limit", s.deformation_limit_mm)
    if s.max_deformation_mm is not None and s.max_deformation_mm > MAX_DEFORMATION_LIMIT_MM:
        raise ValueError(f"deformation limit {s.max_deformation_mm:g} mm is beyond the {MAX_DEFORMATION_LIMIT_MM:g} mm "
                         "the finger can reach (it would never trip)")
    if target is not None:
        positive("diameter", target.diameter_mm, " mm")
        if target.diameter_mm > MAX_DIAMETER_MM:
            raise ValueError(f"diameter {target.diameter_mm:g} mm is beyond the {MAX_DIAMETER_MM:g} mm the hand can hold")
        if s.depth_mm >= target.diameter_mm:
            raise ValueError(f"depth {s.depth_mm:g} mm is not less than the object's diameter {target.diameter_mm:g} mm")
    for name, values in (("contact_configuration_rad", s.contact_configuration_rad), ("hand_rpy_deg", s.hand_rpy_deg)):
        if values is not None and (len(values) != 3 or not all(map(math.isfinite, values))):
            raise ValueError(f"{name} needs 3 finite numbers, got {short_repr(list(values))}")
    if s.hand_rpy_deg is not None and not all(abs(a) <= 360.0 for a in s.hand_rpy_deg):
        raise ValueError(f"hand_rpy_deg: each angle must be within ±360 degrees, got {short_repr(list(s.hand_rpy_deg))}")
    if not all(abs(q) <= 2 * math.pi for q in s.contact_configuration_rad):
        raise ValueError(f"contact_configuration_rad: each angle must be within ±2π, got {short_repr(list(s.contact_configuration_rad))}")


GRASPS = ("planar", "pinch")
MAX_FRICTION = 2.0  # μ: rubber on rubber is about 1-2; beyond it nothing a hand holds
# The pinch's joint loops, pad patches and placing hand act explicitly over a plant step; up to 5 ms
# all stay stable and the estimates within 0.05 % of 1 ms steps' (docs/pinch.md).
MAX_PINCH_STEP_S = 5e-3
# What the pinch does not take yet (docs/pinch.md): each with the value that means "not given".
PINCH_UNSUPPORTED = {"hand": "ideal", "calibration": None, "method": "project", "object_model": "spring",
                     "estimate_model": "spring", "hand_rpy_deg": None, "stop_at_precision": False, "protocol": None,
                     "cycles": None, "hand_effects": {}, "rate_hz": None, "kp": None, "kd": None, "hold_s": None,
                     "observer_gain": None}


def check_grasp(s, target):
    """The grasp by name; the friction coefficient only for the pinch, positive and at most
    ``MAX_FRICTION``; the pinch refuses, in one line, what it does not take yet and an object it cannot
    close on (``pinch.grasp.grasp_from_scenario``)."""
    if s.grasp not in GRASPS:
        raise ValueError(f"grasp must be one of {', '.join(GRASPS)}, got {short_repr(s.grasp)}")
    mu = s.friction_coefficient
    if s.grasp == "planar":
        if mu is not None:
            raise ValueError("friction_coefficient is the pinch's (grasp: pinch): the planar finger's object is a force "
                             "law along the squeeze, with no friction")
        return
    if mu is not None and not (math.isfinite(mu) and 0.0 < mu <= MAX_FRICTION):
        raise ValueError(f"friction_coefficient must be in (0, {MAX_FRICTION:g}], got {mu:g}")
    if s.plant_time_step_s > MAX_PINCH_STEP_S:
        raise ValueError(f"the pinch's plant step must be at most {MAX_PINCH_STEP_S * 1e3:g} ms (its joint loops act explicitly "
                         f"over a step), got {s.plant_time_step_s * 1e3:g} ms")
    given = [name for name, unset in PINCH_UNSUPPORTED.items() if s.__dict__[name] != unset]  # as given, not defaulted
    if given:
        raise ValueError(f"grasp pinch runs the ideal hand, a spring object, palm down, with its own loop and press "
                         f"(docs/pinch.md): {given[0]} is not taken with it yet")
    from drake_leap.pinch.grasp import grasp_from_scenario

    grasp_from_scenario(s, target, check=True)  # on a hand (no target), the diameter alone


def check_ticks(s):
    """The trial's control ticks are bounded (checked before anything is built)."""
    ticks = s.end_time * s.rate_hz
    if ticks > MAX_TICKS:
        raise ValueError(f"the trial is {ticks:.3g} control ticks ({s.end_time:g} s at {s.rate_hz:g} Hz), more than the {MAX_TICKS:,} a trial may have")


def check_plant_steps(s, target, plant):
    """The simulated trial's plant steps are bounded, counted at the step the simulated finger will take
    (``plant_time_step_s`` or shorter: ``simulated_finger.contact_physics``)."""
    if s.plant_time_step_s < MIN_PLANT_STEP_S:
        raise ValueError(f"the plant step {s.plant_time_step_s:g} s is below the {MIN_PLANT_STEP_S:g} s floor")
    q0 = np.asarray(s.contact_configuration_rad, float)
    _, step = contact_physics(plant, q0, squeeze_axis(q0), target.stiffness, s.retardation_time_s, s.period,
                              s.plant_time_step_s, s.true_model())
    if s.end_time / step > MAX_PLANT_STEPS:
        raise ValueError(f"the trial is {s.end_time / step:.3g} plant steps ({s.end_time:g} s of {step * 1e6:.3g} µs), more than the {MAX_PLANT_STEPS:,} a trial may have")
