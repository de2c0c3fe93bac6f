"""The calibration file: what ``drake-leap calibrate`` identified, as a typed YAML (Drake's loader).

Per joint (MCP, PIP, DIP): the gains of the torque reading while the motor drives its joint and while
it is back-driven (they differ by the gearbox's load-dependent friction), the reading's offset, the
gearbox's Coulomb and viscous friction, each with its standard deviation; the segment
masses relative to the URDF; the fit's residual and the reading's noise. The observer gets them as a
plain ``TorqueModel`` and a model plant with those masses.

And the stiffness the hand shows with nothing to press: the cycle estimate of a press and release in
free space. What the gravity and gain model still gets wrong changes with the pose along the press,
and the estimator reads it as a stiffness added to every object's (measured on the realistic hands:
−1 to +2.4 N/m, which is 10 % of the sponge ball's). Subtracted from the cycle estimate of the same
press (``free_space_press_of``: depth, duration, rate, gains, observer gain, cycles and protocol; from a start pose
within ``POSE_TOLERANCE_RAD``), its half-width
taken into the interval (``calibration.interval.free_space_half_width``); for another press it is not subtracted
and the interval takes its size too.
"""

import math
import os
from dataclasses import asdict, dataclass, field, fields, replace
from typing import List, Optional

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_data, yaml_load_typed

from drake_leap.systems.finger_model import JOINTS
from drake_leap.systems.torque_model import TorqueModel
from drake_leap.systems.trajectory import PROTOCOLS
from drake_leap.typed_yaml import check_unique_keys, read_text_file, yaml_problem

PER_JOINT = ("gain_drive", "gain_drive_sd", "gain_backdrive", "gain_backdrive_sd", "offset_nm", "offset_sd",
             "coulomb_nm", "coulomb_sd", "viscous_nm_s_per_rad", "viscous_sd", "mass_scale", "mass_scale_sd",
             "residual_rms_nm", "noise_nm")
# A fit whose residual is this many times the reading's noise does not describe the joint.
MAX_RESIDUAL_OVER_NOISE = 4.0
# How far the palm may be turned from the calibration's pose, as gravity's direction in the hand frame.
POSE_TOLERANCE_DEG = 5.0
# How far a press may start from the free-space press's pose for its stiffness to apply, rad per joint.
POSE_TOLERANCE_RAD = 0.05
BY_CYCLE_KEYS = ("free_space_by_cycle", "free_space_half_width_by_cycle", "reference_by_cycle", "reference_uncertainty_by_cycle")
FREE_SPACE_KEYS = ("free_space_stiffness_n_per_m", "free_space_half_width", "free_space_press", "free_space_pose_rad",
                   "free_space_in_reference")


# What a hand may show as stiffness with nothing to press, N/m: the realistic hands show -2 to +2, the
# softest object allowed is 1 N/m; beyond 20 N/m a calibration would swamp the objects it is for.
MAX_FREE_SPACE_N_PER_M = 20.0
# And as friction beyond the model's, N: the realistic hands show ±0.03; the objects push back with 0.1-0.6.
MAX_FREE_SPACE_FRICTION_N = 0.5

def gravity_in_hand(scenario):
    """Gravity's direction in the hand frame of the scenario's palm pose (unit 3-vector, a list)."""
    return [float(g) for g in scenario.hand_pose().rotation().inverse().multiply([0.0, 0.0, -1.0])]


LOOP_OF_PRESS = slice(2, 5)  # free_space_press_of's rate, kp and kd


def free_space_press_of(scenario):
    """What must match for a press to take the free-space stiffness: [depth mm, duration s, rate Hz, kp,
    kd, observer gain 1/s, cycles, protocol (its index in ``PROTOCOLS``)] of a scenario (the holds are
    not in it: nothing is learnt in a hold)."""
    return [float(scenario.depth_mm), float(scenario.duration_s), float(scenario.rate_hz), float(scenario.kp),
            float(scenario.kd), float(scenario.observer_gain_per_s), float(scenario.press_cycles),
            float(PROTOCOLS.index(scenario.press_protocol))]


def _three():
    return field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class Calibration:
    """A calibration of one hand's pressing finger (keys as written by ``drake-leap calibrate``).

    Attributes:
        hand: what was calibrated ("simulated realistic hand, seed 3", or the port).
        motor: the motors' type ("xl330" or "xc330").
        joints: the joints, in order (must be the model's).
        gain_drive, gain_backdrive: torque on the joint per measured torque, sliding, while the motor
            drives the joint and while it is back-driven (``torque_model``).
        offset_nm: offset of the reading, N·m.
        coulomb_nm, viscous_nm_s_per_rad: the gearbox's kinetic friction.
        mass_scale: segment masses over the URDF's.
        residual_rms_nm, noise_nm: the fit's residual and the reading's noise, N·m.
        *_sd: standard deviations.
        reference_scale: factor a reference press applied to every true torque (1: none).
        reference_stiffness_n_per_mm: the reference object's stiffness, if pressed.
        reference_uncertainty: how far the reference press's estimate may have been off, relative (its
            95 % half-width from the fit's noise and stuck friction): the force scale's uncertainty.
        samples: samples used per joint; back_driven_samples: of them, those where the joint drove its
            motor (too few: the back-driven gain is the published ratio, not identified).
        free_space_stiffness_n_per_m: the cycle estimate of a press and release with nothing to press,
            N/m (module docstring; None: not measured); free_space_half_width its 95 % half-width, N/m.
        free_space_press: that press (``free_space_press_of``); free_space_pose_rad its start pose;
            free_space_in_reference: whether the reference press had it subtracted.
        free_space_friction_n: the friction level that press's fit found beyond the model's, N (the
            coefficient of the motion's sign; None: not recorded), free_space_friction_half_width_n its
            95 % half-width: what a check compares (friction that changed moves it).
        reference_friction_n, reference_friction_half_width_n: the same of the reference press, under
            its largest pressing force ``reference_peak_force_n``, N (None: not recorded): how the
            level grows with the load the gearboxes carry, for a trial's check.
        free_space_by_cycle, free_space_half_width_by_cycle: the free-space stiffness and its half-width
            from that press's cycles so far, at the end of each, N/m; reference_by_cycle: the reference
            press's estimate from its cycles so far over its whole estimate, both less those, and
            reference_uncertainty_by_cycle their relative half-widths (empty: not recorded). What an
            estimate taken at the end of a cycle needs (``at_cycle``): shallower, it is not the same.
        gravity_in_hand: gravity's direction in the hand frame in the calibration's pose (unit; empty:
            not recorded): the sweeps' fit is gravity's as that pose saw it (``check_for``).
        origin_fitted: whether its presses' cycle fits took the contact origin as unknown (an
            intercept, ``interval.origin_fitted``; False in a file from before it was recorded): a
            trial's fit must be the same model for the free-space stiffness and the scale to apply.
    """

    hand: str = ""
    motor: str = "xl330"
    joints: List[str] = field(default_factory=lambda: list(JOINTS))
    gain_drive: List[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])
    gain_drive_sd: List[float] = _three()
    gain_backdrive: List[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])
    gain_backdrive_sd: List[float] = _three()
    offset_nm: List[float] = _three()
    offset_sd: List[float] = _three()
    coulomb_nm: List[float] = _three()
    coulomb_sd: List[float] = _three()
    viscous_nm_s_per_rad: List[float] = _three()
    viscous_sd: List[float] = _three()
    mass_scale: List[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])
    mass_scale_sd: List[float] = _three()
    residual_rms_nm: List[float] = _three()
    noise_nm: List[float] = _three()
    samples: List[int] = field(default_factory=lambda: [0, 0, 0])
    back_driven_samples: List[int] = field(default_factory=lambda: [0, 0, 0])
    reference_scale: float = 1.0
    reference_stiffness_n_per_mm: Optional[float] = None
    reference_uncertainty: Optional[float] = None
    free_space_stiffness_n_per_m: Optional[float] = None
    free_space_half_width: float = 0.0
    free_space_press: List[float] = field(default_factory=lambda: [0.0] * 8)
    free_space_pose_rad: List[float] = _three()
    free_space_in_reference: bool = False
    free_space_friction_n: Optional[float] = None
    free_space_friction_half_width_n: Optional[float] = None
    reference_friction_n: Optional[float] = None
    reference_friction_half_width_n: Optional[float] = None
    reference_peak_force_n: Optional[float] = None
    free_space_by_cycle: List[float] = field(default_factory=list)
    free_space_half_width_by_cycle: List[float] = field(default_factory=list)
    reference_by_cycle: List[float] = field(default_factory=list)
    reference_uncertainty_by_cycle: List[float] = field(default_factory=list)
    gravity_in_hand: List[float] = field(default_factory=list)
    origin_fitted: bool = False

    def validate(self):
        """Raises ValueError naming the first problem (one line)."""
        if list(self.joints) != list(JOINTS):
            missing = [j for j in JOINTS if j not in self.joints]
            raise ValueError(f"joints {list(self.joints)} are not the finger's {list(JOINTS)}"
                             + (f" (missing {', '.join(missing)})" if missing else ""))
        for key in PER_JOINT:
            values = getattr(self, key)
            if len(values) != 3:
                raise ValueError(f"{key}: need 3 values (one per joint), got {len(values)}")
            bad = [j for j, v in zip(JOINTS, values) if not math.isfinite(v)]
            if bad:
                raise ValueError(f"{key}: not a number for joint {bad[0]}")
        for j, gd, gb, m in zip(JOINTS, self.gain_drive, self.gain_backdrive, self.mass_scale):
            if not all(0.5 < x < 2.0 for x in (gd, gb, m)):
                raise ValueError(f"joint {j}: gains {gd:.3f}/{gb:.3f} (drive/back-driven) or mass scale {m:.3f} "
                                 "is implausible (outside 0.5..2)")
        for j, r, n in zip(JOINTS, self.residual_rms_nm, self.noise_nm):
            if r > MAX_RESIDUAL_OVER_NOISE * max(n, 1e-4):
                raise ValueError(f"joint {j}: the fit does not describe it (residual {1e3 * r:.2f} mN·m, "
                                 f"{r / max(n, 1e-4):.1f}x the reading's noise {1e3 * n:.2f} mN·m)")
        if not (math.isfinite(self.reference_scale) and 0.5 < self.reference_scale < 2.0):
            raise ValueError(f"reference_scale {self.reference_scale} is implausible (outside 0.5..2)")
        if self.reference_uncertainty is not None and not (0.0 <= self.reference_uncertainty < 0.5):
            raise ValueError(f"reference_uncertainty {self.reference_uncertainty:.3g}: the reference press's estimate is "
                             "too uncertain to fix a scale (it needs ±50 % or better: press deeper, or a stiffer object)")
        if self.free_space_stiffness_n_per_m is not None:
            for key, n in (("free_space_press", 8), ("free_space_pose_rad", 3)):
                if len(getattr(self, key)) != n or not all(map(math.isfinite, getattr(self, key))):
                    raise ValueError(f"{key}: need {n} numbers, got {getattr(self, key)}")
            if not (math.isfinite(self.free_space_stiffness_n_per_m) and math.isfinite(self.free_space_half_width)
                    and self.free_space_half_width >= 0.0):
                raise ValueError(f"free-space stiffness {self.free_space_stiffness_n_per_m} ± {self.free_space_half_width} N/m "
                                 "is not a number with a half-width ≥ 0")
            friction = (self.free_space_friction_n, self.free_space_friction_half_width_n)
            if (friction[0] is None) != (friction[1] is None) or (
                    friction[0] is not None and not (all(map(math.isfinite, friction)) and friction[1] >= 0.0
                                                     and abs(friction[0]) < MAX_FREE_SPACE_FRICTION_N)):
                raise ValueError(f"free-space friction {friction[0]} ± {friction[1]} N is not a force within "
                                 f"±{MAX_FREE_SPACE_FRICTION_N:g} N with a half-width ≥ 0 (recalibrate)")
            if abs(self.free_space_stiffness_n_per_m) + self.free_space_half_width > MAX_FREE_SPACE_N_PER_M:
                raise ValueError(f"free_space_stiffness_n_per_m {self.free_space_stiffness_n_per_m:g} ± {self.free_space_half_width:g}"
                                 f" is implausible: a hand with nothing to press shows at most ±{MAX_FREE_SPACE_N_PER_M:g} N/m "
                                 "(recalibrate)")
        if self.gravity_in_hand and not (len(self.gravity_in_hand) == 3 and abs(np.linalg.norm(self.gravity_in_hand) - 1) < 1e-6):
            raise ValueError(f"gravity_in_hand: need a unit 3-vector, got {self.gravity_in_hand}")
        for key in BY_CYCLE_KEYS:  # nan: a cycle that gave no fit (``at_cycle`` has none there)
            if any(map(math.isinf, getattr(self, key))):
                raise ValueError(f"{key}: an infinite value in {getattr(self, key)}")
        loaded = (self.reference_friction_n, self.reference_friction_half_width_n, self.reference_peak_force_n)
        if any(x is not None for x in loaded) and not (all(x is not None and math.isfinite(x) for x in loaded)
                                                      and loaded[1] >= 0.0 and loaded[2] > 0.0):
            raise ValueError(f"reference press friction {loaded[0]} ± {loaded[1]} N under {loaded[2]} N is not a force "
                             "with a half-width ≥ 0 under a positive load (recalibrate)")

    def free_space_applies(self, scenario):
        """Whether the free-space stiffness was measured on the scenario's press (``free_space_press_of``),
        from its start pose (``contact_configuration_rad``, as read) within the tolerance; False if none was."""
        return self.free_space_stiffness_n_per_m is not None and (
            all(math.isclose(a, b, rel_tol=1e-9) for a, b in zip(self.free_space_press, free_space_press_of(scenario)))
            and all(abs(a - b) <= POSE_TOLERANCE_RAD for a, b in zip(self.free_space_pose_rad, scenario.contact_configuration_rad)))

    def at_cycle(self, cycle):
        """(the calibration as an estimate taken at the end of ``cycle`` (1, 2, ...) of its presses'
        protocol sees it, the factor the reference press's estimate then had over its whole one); None
        where that was not recorded, or the reference's estimate was not positive by then."""
        recorded = (self.free_space_by_cycle, self.free_space_half_width_by_cycle, self.reference_by_cycle,
                    self.reference_uncertainty_by_cycle)
        if not 1 <= cycle <= min(map(len, recorded)):
            return None
        a, h, ratio, u = (values[cycle - 1] for values in recorded)
        if not (all(map(math.isfinite, (a, h, ratio, u))) and ratio > 0 and 0 <= u < 0.5):  # as reference_uncertainty
            return None
        return replace(self, free_space_stiffness_n_per_m=a, free_space_half_width=h, reference_uncertainty=u), ratio

    def torque_model(self, still_speed=0.0) -> TorqueModel:
        """The torque model, ``still_speed`` (rad/s) that of the hand's velocity reading (``TorqueModel``)."""
        return TorqueModel(tuple(self.gain_drive), tuple(self.gain_backdrive), tuple(self.offset_nm),
                           tuple(self.coulomb_nm), tuple(self.viscous_nm_s_per_rad), tuple(self.gain_drive_sd),
                           tuple(self.gain_backdrive_sd), tuple(self.coulomb_sd), tuple(self.noise_nm), float(still_speed))

    def check_for(self, hand_label, motor, gravity=None, origin_fitted=None):
        """Refuses a calibration of another hand or motor type, or (``gravity``: its direction in the
        hand frame of the trials' pose) of another palm pose, where the file recorded its own, or
        (``origin_fitted``: the trials' fit) whose presses were fitted as another model."""
        if gravity is not None and len(self.gravity_in_hand) == 3:
            angle = math.degrees(math.acos(max(-1.0, min(1.0, float(np.dot(self.gravity_in_hand, gravity))))))
            if angle > POSE_TOLERANCE_DEG:
                raise ValueError(f"calibration was made in another palm pose (gravity {angle:.0f}° from this one's, at most "
                                 f"{POSE_TOLERANCE_DEG:g}°): calibrate in the trials' pose (--hand-rpy-deg)")
        if motor != self.motor:
            raise ValueError(f"calibration is for {self.motor} motors, not {motor}")
        if hand_label is not None and self.hand and hand_label != self.hand:
            raise ValueError(f"calibration is of another hand ({self.hand}), not {hand_label}")
        if origin_fitted is not None and self.free_space_stiffness_n_per_m is not None and origin_fitted != self.origin_fitted:
            raise ValueError("calibration's presses were fitted " + ("with" if self.origin_fitted else "without")
                             + " the contact origin as unknown, and this hand's are fitted "
                             + ("with" if origin_fitted else "without") + " (a file from before the origin was fitted, or "
                             "another deformation_resolution_mm): calibrate again")


def load_calibration(path) -> Calibration:
    """A calibration from YAML, validated; ValueError "calibration PATH: ..." on any problem."""
    path = os.fspath(path)
    text = read_text_file(path, "calibration")
    try:
        check_unique_keys(text)
        document = yaml_load_data(text)
    except yaml.YAMLError as e:
        raise ValueError(f"calibration {path}: not valid YAML: {yaml_problem(e)}") from None
    if not isinstance(document, dict):
        raise ValueError(f"calibration {path}: its top level is not a mapping of keys")
    # Every key is needed but the optional ones (the dumper leaves out a None), those a file from before
    # the free-space press lacks (it then has none), its cycles' records (none: ``at_cycle`` has none) and the
    # fit's model (without the origin: ``check_for`` refuses it where the trials fit it).
    missing = [f.name for f in fields(Calibration)
               if f.name not in document and f.default is not None
               and f.name not in FREE_SPACE_KEYS + BY_CYCLE_KEYS + ("gravity_in_hand", "origin_fitted")]
    if "free_space_stiffness_n_per_m" in document:  # then all that goes with it
        missing += [key for key in FREE_SPACE_KEYS if key not in document]
    if missing:
        raise ValueError(f"calibration {path}: missing {', '.join(missing)}")
    try:
        calibration = yaml_load_typed(schema=Calibration, data=text, defaults=Calibration(), allow_schema_with_no_yaml=True)
    except (RuntimeError, ValueError, TypeError) as e:
        raise ValueError(f"calibration {path}: {(str(e) or type(e).__name__).splitlines()[0]}") from None
    # Written before the cycles were recorded, it pressed one; before the protocol was, press_release.
    older = [1.0, float(PROTOCOLS.index("press_release"))]
    if len(calibration.free_space_press) in (6, 7):
        calibration.free_space_press = [*calibration.free_space_press, *older[len(calibration.free_space_press) - 6:]]
    try:
        calibration.validate()
    except ValueError as e:
        raise ValueError(f"calibration {path}: {e}") from None
    return calibration


def save_calibration(calibration: Calibration, path):
    """Writes the calibration YAML (Drake's typed dumper)."""
    calibration.validate()
    with open(os.fspath(path), "w") as f:
        f.write("# drake_leap calibration (drake-leap calibrate); N·m, N·m·s/rad; *_sd: standard deviations\n")
        f.write(yaml_dump_typed(calibration))


def as_dict(calibration: Calibration):
    return asdict(calibration)
