"""The scenario: what to press, how, with which gains, as one typed dataclass (YAML through Drake's
``yaml_load_typed``). It is data: the factory (``station.make_diagram``) builds a diagram from it, and
sweeps send it to workers."""

import math
import os
from dataclasses import dataclass, field, replace
from typing import Optional

from pydrake.common.yaml import yaml_load_typed

from drake_leap.systems.controller import check_gains
from drake_leap.systems.estimator import EstimatorSettings, check_forgetting
from drake_leap.systems.hands import HANDS, MOTOR_TYPES, make_hand
from drake_leap.systems.finger_model import FingerGeometry, hand_pose, make_finger_plant, squeeze_axis
from drake_leap.systems.observer import check_observer_gain
from drake_leap.systems.press_governor import GovernorSettings
from drake_leap.systems.spring_object import RETARDATION_TIME_S, SpringObject, lookup_object
from drake_leap.systems.trajectory import PROTOCOLS, check_reachable, protocol_end_time

DEFAULT_DIAMETER_MM = 50.0
PRESS_FORCE_SHARE = 0.75
METHODS = ("project", "paper")


@dataclass
class Scenario:
    """One squeeze-and-estimate trial. Lengths in mm and stiffness in N/mm, as the paper reports them.

    Attributes:
        object: a Table I object (lemon, mango, orange, potato, tomato, sponge_ball).
        stiffness_n_per_mm: a custom object's stiffness; overrides ``object`` (reported as "custom").
        diameter_mm: a custom object's diameter (default 50 mm).
        retardation_time_s: the object's Kelvin–Voigt damping over its stiffness, s (see spring_object:
            0 is a lossless spring, which a sampled controller destabilises on stiff objects).
        depth_mm: commanded deformation, mm.
        duration_s: time of the cubic press, s; then held for ``hold_s``.
        rate_hz: control, observer and estimator rate, Hz.
        forgetting: RLS forgetting factor λ, in (0, 1].
        observer_gain: K_O, 1/s, below 2·rate; None is half the rate (K_O·h = 0.5: 25 1/s at 50 Hz).
        kp, kd: gains of the feedback-linearised loop, 1/s² and 1/s.
        compensation: subtract the observed external torque in the controller (eq. 9).
        contact_configuration_rad: joint angles at first contact; their sum is held during the press.
        hand_rpy_deg: palm orientation in the world; None presses straight down along gravity.
        plant_time_step_s: the simulated plant's discrete step, s.
        max_force_n: the run stops (status ``stopped``) if the observed pressing force exceeds this, N.
        press_force_n: the press ends (held) once the observed pressing force reaches this, N (None:
            ``PRESS_FORCE_SHARE`` of max_force_n, leaving room for the force the observer has not yet seen).
        precision_percent: half-width of the 95 % interval, % of the estimate, below which an estimate
            is ``converged``.
        stop_at_precision: end the press (hold briefly, release) as soon as that precision is reached.
        deformation_resolution_mm: how well the deformation's origin is known, mm, for the interval (0 in
            simulation; on a hand, half an encoder count through the fingertip's Jacobian).
        max_deformation_mm: ... or the measured deformation exceeds this (None: depth + 2 mm), mm.
        hand: the simulated hand, "ideal" (the model itself) or "realistic" (real motors, drawn from
            ``seed``); its true parameters stay inside the simulated finger block.
        seed: which realistic hand (each seed a different draw of motors and links).
        motor: "xl330" (LEAP Hand Lite, XL330-M288-T) or "xc330" (full LEAP Hand, XC330-M288-T).
        protocol: "press" (press to depth, hold) or "press_release" (press, hold, release part way,
            hold); None is the method's default (press for the paper's method and the ideal hand).
        method: "project" (this package's estimate: calibrated friction and torque map, and on the
            press-and-release protocol the cycle estimate) or "paper" (press only, λ = 0.5, linear
            torque constant, no friction model: the paper's method as published).
        calibration: a calibration YAML (``drake-leap calibrate``) for the observer, or None.
    """

    object: Optional[str] = "mango"
    stiffness_n_per_mm: Optional[float] = None
    diameter_mm: Optional[float] = None
    retardation_time_s: float = RETARDATION_TIME_S
    depth_mm: float = 5.0
    duration_s: float = 4.0
    hold_s: float = 1.0
    rate_hz: float = 50.0
    forgetting: float = 0.5
    observer_gain: Optional[float] = None
    kp: float = 900.0
    kd: float = 60.0
    compensation: bool = True
    contact_configuration_rad: list[float] = field(default_factory=lambda: [0.4, 0.5, 0.4])
    hand_rpy_deg: Optional[list[float]] = None  # (Drake 1.51 cannot fill Optional[List[float]])
    plant_time_step_s: float = 2e-3
    max_force_n: float = 2.0
    press_force_n: Optional[float] = None
    precision_percent: float = 2.0
    stop_at_precision: bool = False
    deformation_resolution_mm: float = 0.0
    max_deformation_mm: Optional[float] = None
    hand: str = "ideal"
    seed: int = 0
    motor: str = "xl330"
    protocol: Optional[str] = None
    method: str = "project"
    calibration: Optional[str] = None

    @property
    def period(self):
        return 1.0 / self.rate_hz

    @property
    def observer_gain_per_s(self):
        return 0.5 * self.rate_hz if self.observer_gain is None else self.observer_gain

    @property
    def deformation_limit_mm(self):
        return self.depth_mm + 2.0 if self.max_deformation_mm is None else self.max_deformation_mm

    @property
    def press_protocol(self):
        """The protocol run: the given one, else press_release on real motors (a realistic hand, or a
        calibrated one) with the project's method, and press otherwise."""
        if self.method == "paper":
            return "press"
        if self.protocol is not None:
            return self.protocol
        return "press_release" if self.hand == "realistic" or self.calibration is not None else "press"

    @property
    def press_force_limit_n(self):
        return PRESS_FORCE_SHARE * self.max_force_n if self.press_force_n is None else self.press_force_n

    def governor_settings(self):
        return GovernorSettings(self.press_force_limit_n, self.precision_percent / 100.0 if self.stop_at_precision else None)

    @property
    def end_time(self):
        return protocol_end_time(self.press_protocol, self.duration_s, self.hold_s)

    @property
    def hand_label(self):
        """What a calibration of this simulated hand is labelled with."""
        return f"simulated {self.hand} hand, seed {self.seed}" if self.hand == "realistic" else f"simulated {self.hand} hand"

    def hand_parameters(self):
        """The simulated hand's truth (for the simulated finger block and the emulator only)."""
        return make_hand(self.hand, self.seed, self.motor)

    def target(self) -> Optional[SpringObject]:
        """The object pressed (its name, true stiffness and diameter); None if neither is given (on a
        real hand the object may be unknown)."""
        if self.stiffness_n_per_mm is not None:
            k = self.stiffness_n_per_mm
            if not (isinstance(k, (int, float)) and math.isfinite(k) and k > 0):
                raise ValueError(f"stiffness must be a positive number of N/mm, got {k}")
            return SpringObject("custom", float(k), self.diameter_mm or DEFAULT_DIAMETER_MM,
                                retardation_time_s=self.retardation_time_s)
        if self.object is None:
            return None
        obj = lookup_object(self.object)
        return SpringObject(obj.name, obj.stiffness_n_per_mm, self.diameter_mm or obj.diameter_mm, obj.paper_estimate_n_per_mm,
                            self.retardation_time_s)

    def validate(self, require_object=True):
        """Raises ValueError naming the first bad value; returns the target (None if not required and
        not given)."""
        def positive(name, value):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive, got {value:g}")

        target = self.target()
        if target is None and require_object:
            raise ValueError("give an object or a stiffness")
        positive("rate", self.rate_hz)
        positive("duration", self.duration_s)
        positive("depth", self.depth_mm)
        positive("plant time step", self.plant_time_step_s)
        positive("force limit", self.max_force_n)
        positive("press force", self.press_force_limit_n)
        if self.press_force_limit_n > self.max_force_n:
            raise ValueError(f"press force {self.press_force_limit_n:g} N is above the force limit {self.max_force_n:g} N")
        if not (isinstance(self.precision_percent, (int, float)) and math.isfinite(self.precision_percent)
                and 0 < self.precision_percent < 100):
            raise ValueError(f"precision must be a percentage in (0, 100), got {self.precision_percent}")
        positive("deformation limit", self.deformation_limit_mm)
        if not (math.isfinite(self.deformation_resolution_mm) and self.deformation_resolution_mm >= 0):
            raise ValueError(f"deformation resolution must be zero or positive, got {self.deformation_resolution_mm:g}")
        if not (math.isfinite(self.retardation_time_s) and self.retardation_time_s >= 0):
            raise ValueError(f"retardation time must be zero or positive, got {self.retardation_time_s:g}")
        if not (math.isfinite(self.hold_s) and self.hold_s >= 0):
            raise ValueError(f"hold must be zero or positive, got {self.hold_s:g}")
        check_forgetting(self.forgetting)
        check_observer_gain(self.observer_gain_per_s, self.period)
        check_gains(self.kp, self.kd, self.period)
        if target is not None:
            positive("diameter", target.diameter_mm)
        if target is not None and self.depth_mm >= target.diameter_mm:
            raise ValueError(f"depth {self.depth_mm:g} mm is not less than the object's diameter {target.diameter_mm:g} mm")
        if len(self.contact_configuration_rad) != 3:
            raise ValueError("contact configuration needs 3 joint angles")
        check_reachable(self.contact_configuration_rad, self.depth_mm * 1e-3, self.geometry())
        self.validate_hand()
        return target

    def validate_hand(self):
        if self.hand not in HANDS:
            raise ValueError(f"unknown hand '{self.hand}' (known: {', '.join(HANDS)})")
        if self.motor not in MOTOR_TYPES:
            raise ValueError(f"unknown motor '{self.motor}' (known: {', '.join(MOTOR_TYPES)})")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError(f"seed must be a whole number >= 0, got {self.seed}")
        if self.protocol is not None and self.protocol not in PROTOCOLS:
            raise ValueError(f"unknown protocol '{self.protocol}' (known: {', '.join(PROTOCOLS)})")
        if self.method not in METHODS:
            raise ValueError(f"unknown method '{self.method}' (known: {', '.join(METHODS)})")
        if self.calibration is not None and not os.path.isfile(self.calibration):
            raise ValueError(f"calibration {self.calibration}: no such file")

    def estimator_settings(self):
        """The RLS's settings (the paper's method: λ = 0.5 as published)."""
        forgetting = 0.5 if self.method == "paper" else self.forgetting
        return EstimatorSettings(forgetting, self.observer_gain_per_s, self.period,
                                 deformation_resolution=self.deformation_resolution_mm * 1e-3)

    def hand_pose(self):
        return hand_pose(squeeze_axis(self.contact_configuration_rad), self.hand_rpy_deg)

    def geometry(self):
        return FingerGeometry.from_plant(make_finger_plant(self.hand_pose()))


def hardware_scenario(**overrides) -> Scenario:
    """The hardware path's defaults: an 8 mm press and λ = 0.95, with the object unknown.

    Why: the start pose, read through 4096-count encoders, puts the contact origin up to ~0.1 mm off,
    which biases K by about that over the deformation; velocity and current resolution add noise. On
    the emulated hand (real resolution), at the paper's 5 mm and λ = 0.5 the six objects came within
    0.86-1.73 %; at 8 mm and λ = 0.95 within 0.70 % (worst lemon). 8 mm is within the paper's own
    experiment (10 mm). The paper's settings stay one option away (--depth 5 --forgetting 0.5).
    """
    return replace(Scenario(object=None, depth_mm=8.0, forgetting=0.95), **overrides)


def load_scenario(filename, defaults: Scenario = None) -> Scenario:
    """A scenario from a YAML file (Drake's typed loader; missing keys keep ``defaults``)."""
    try:
        return yaml_load_typed(schema=Scenario, filename=str(filename), defaults=defaults or Scenario())
    except OSError as e:
        raise ValueError(f"scenario file {filename}: {e.strerror}") from None
    except (RuntimeError, ValueError, TypeError) as e:
        raise ValueError(f"scenario file {filename}: {str(e).splitlines()[0]}") from None
