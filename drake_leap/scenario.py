"""The scenario: what to press, how, with which gains, as one typed dataclass (YAML through Drake's
``yaml_load_typed``). It is data: the factory (``station.make_diagram``) builds a diagram from it, and
sweeps send it to workers."""

from dataclasses import dataclass, field, fields, replace
from typing import Optional

import numpy as np
from pydrake.common.yaml import yaml_load_typed

from drake_leap.systems.estimator import EstimatorSettings
from drake_leap.systems.hands import make_hand, with_effects
from drake_leap.systems.object_models import ObjectModel, make_model
from drake_leap.systems.finger_model import FingerGeometry, hand_pose, make_finger_plant, planar_jacobian, squeeze_axis
from drake_leap.systems.observer import axis_coefficients
from drake_leap.systems.press_governor import GovernorSettings
from drake_leap.systems.spring_object import RETARDATION_TIME_S, SpringObject, lookup_object
from drake_leap.systems.trajectory import protocol_end_time
from drake_leap.limits import check_custom_stiffness, validate_scenario
from drake_leap.typed_yaml import check_field_types, read_yaml_mapping

DEFAULT_DIAMETER_MM = 50.0
# The XL330's Coulomb friction at its published upper end (BAM: 0.013-0.021 N·m): a press alone cannot tell it from the object.
XL330_COULOMB_FRICTION_NM = 0.025
PRESS_FORCE_SHARE = 0.75
METHODS = ("project", "paper")
# Real motors stick and slip at low joint speeds, seen as force: a 100 Hz loop and a 2 s press keep them sliding.
REAL_MOTOR_LOOP, REAL_MOTOR_PRESS = {"rate_hz": 100.0, "kp": 3000.0, "kd": 150.0}, {"duration_s": 2.0, "hold_s": 0.5}
REAL_MOTOR_SETTINGS = {**REAL_MOTOR_LOOP, **REAL_MOTOR_PRESS}
# The paper's loop and press: the ideal hand's, the paper's method's and an uncalibrated hardware run's defaults.
PAPER_LOOP, PAPER_PRESS = {"rate_hz": 50.0, "kp": 900.0, "kd": 60.0}, {"duration_s": 4.0, "hold_s": 1.0}
PAPER_SETTINGS = {**PAPER_LOOP, **PAPER_PRESS}
# The plant's step by grasp: the planar finger's stick-slip needs 2 ms; the pinch's estimates are the
# same at 4 ms (its intervals some 10 % wider) and twice as fast (docs/pinch.md).
PLANT_STEP_S = {"planar": 2e-3, "pinch": 4e-3}
# Cycles of the protocols that have them: rising's steps are a fifth of the depth (1 mm of 5).
PROTOCOL_CYCLES = {"press_release": 2, "rising": 5}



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
        duration_s: time of the cubic press, s; then held for ``hold_s``. None: the hand's default
            (``REAL_MOTOR_PRESS`` on real motors, else ``PAPER_PRESS``), as for the loop below.
        rate_hz: control, observer and estimator rate, Hz. With ``kp`` and ``kd``, the loop: None takes
            the hand's default, ``REAL_MOTOR_LOOP`` on real motors (``on_real_motors``) unless any of
            the three is given, else ``PAPER_LOOP``. This is the one place these defaults are decided.
        forgetting: RLS forgetting factor λ, in (0, 1].
        observer_gain: K_O, 1/s, from 1/duration to the rate; None is half the rate (K_O·h = 0.5).
        kp, kd: gains of the feedback-linearised loop, 1/s² and 1/s.
        compensation: subtract the observed external torque in the controller (eq. 9).
        contact_configuration_rad: joint angles at first contact; their sum is held during the press.
        hand_rpy_deg: palm orientation in the world; None presses straight down along gravity.
        plant_time_step_s: the simulated plant's discrete step, s (None: the grasp's, ``PLANT_STEP_S``).
        actuation_delay_ms: how late the motors act on a tick's command, ms, for the observer and the controller's prediction (None: the finger block's own).
        max_force_n: the run stops (status ``stopped``) if the observed pressing force exceeds this, N.
        press_force_n: the press ends (held) once the observed pressing force reaches this, N (None:
            ``PRESS_FORCE_SHARE`` of max_force_n, leaving room for the force the observer has not yet seen).
        precision_percent: the 95 % interval's half-width, % of the estimate, below which it is ``converged``.
        stop_at_precision: end the press (hold briefly, release) as soon as that precision is reached.
        deformation_resolution_mm: how well the deformation's origin is known, mm, for the interval (0 in
            simulation; on a hand, half an encoder count through the fingertip's Jacobian).
        joint_friction_bound_nm: stuck gearbox friction per joint the interval allows for, N·m. None: 0
            on the ideal hand; on a realistic hand or real motors the XL330's published 0.025 N·m.
        max_deformation_mm: ... or the measured deformation exceeds this (None: depth + 2 mm), mm.
        hand: "ideal" (the model itself) or "realistic" (real motors drawn from ``seed``; their truth stays in the finger block).
        seed: which realistic hand (each seed a different draw of motors and links).
        motor: "xl330" (LEAP Hand Lite, XL330-M288-T) or "xc330" (full LEAP Hand, XC330-M288-T).
        protocol: "press" (to depth, hold), "press_release" (then release part way and press back) or "rising"
            (cycles to depths rising to ``depth_mm``); None: press for the paper's method and the ideal hand, else press_release
            (rising when stopping at the precision).
        cycles: of press_release or rising (``protocol_moves``); None: the protocol's (``PROTOCOL_CYCLES``, ``press_cycles``).
        method: "project" (calibrated friction and torque map; on press_release the cycle estimate) or
            "paper" (press only, λ = 0.5, linear torque constant, no friction model: as published).
        calibration: a calibration YAML (``drake-leap calibrate``) for the observer, or None.
        object_model: the simulated object's model (``object_models.MODELS``), its parameters from the
            catalogue for the object's stiffness, but those in ``object_parameters`` (name → value, SI
            units in the name, as ``object_models.PARAMETERS``).
        estimate_model: the model the estimate is for (a model name, or ``auto``: fit them all and
            choose by the information criterion); ``spring`` is the paper's online RLS.
        hand_effects: changes of the simulated hand's truth for studies (``hands.HAND_EFFECTS``: a hand
            that drifted since its calibration); read only by the simulated finger block and the emulator.
        grasp: "planar" (the paper's finger and a force law: Table II's) or "pinch" (docs/pinch.md).
        friction_coefficient: the pinch's μ of the object against both pads (None: ``pinch.grasp.FRICTION``).
    """

    object: Optional[str] = "mango"
    stiffness_n_per_mm: Optional[float] = None
    diameter_mm: Optional[float] = None
    retardation_time_s: float = RETARDATION_TIME_S
    depth_mm: float = 5.0
    duration_s: Optional[float] = None
    hold_s: Optional[float] = None
    rate_hz: Optional[float] = None
    forgetting: float = 0.5
    observer_gain: Optional[float] = None
    kp: Optional[float] = None
    kd: Optional[float] = None
    compensation: bool = True
    contact_configuration_rad: list[float] = field(default_factory=lambda: [0.4, 0.5, 0.4])
    hand_rpy_deg: Optional[list[float]] = None  # (Drake 1.51 cannot fill Optional[List[float]])
    plant_time_step_s: Optional[float] = None
    actuation_delay_ms: Optional[float] = None
    max_force_n: float = 2.0
    press_force_n: Optional[float] = None
    precision_percent: float = 2.0
    stop_at_precision: bool = False
    deformation_resolution_mm: float = 0.0
    joint_friction_bound_nm: Optional[float] = None
    max_deformation_mm: Optional[float] = None
    hand: str = "ideal"
    seed: int = 0
    motor: str = "xl330"
    protocol: Optional[str] = None
    cycles: Optional[int] = None
    method: str = "project"
    calibration: Optional[str] = None
    object_model: str = "spring"
    object_parameters: dict[str, float] = field(default_factory=dict)
    estimate_model: str = "spring"
    hand_effects: dict[str, float] = field(default_factory=dict)
    grasp: str = "planar"
    friction_coefficient: Optional[float] = None

    def with_changes(self, **changes) -> "Scenario":
        """``dataclasses.replace``, but what was left to the hand's default stays so (``replace`` reads
        each field, so it carries the default of the hand it copies from as if it had been given)."""
        return Scenario(**{**self.as_given(), **changes})

    def as_given(self) -> dict:
        """The fields as given (None where left to the hand's default): what re-creates this scenario."""
        return {f.name: self.__dict__[f.name] for f in fields(self)}

    def default_of(self, name, real_motors=None):
        """The value a loop, press or plant-step setting left unset (None) takes on this scenario's hand
        and grasp (``real_motors``: the loop and press as on real motors or not, whatever the hand)."""
        if name == "plant_time_step_s":
            return PLANT_STEP_S.get(self.grasp, PLANT_STEP_S["planar"])  # an unknown grasp is validate()'s to refuse
        real = self.on_real_motors if real_motors is None else real_motors
        if name in REAL_MOTOR_LOOP:
            given = any(self.__dict__.get(key) is not None for key in REAL_MOTOR_LOOP)  # the loop: all or none
            return (REAL_MOTOR_LOOP if real and not given else PAPER_LOOP)[name]
        return (REAL_MOTOR_PRESS if real else PAPER_PRESS)[name]

    period = property(lambda self: 1.0 / self.rate_hz)

    @property
    def observer_gain_per_s(self):
        return 0.5 * self.rate_hz if self.observer_gain is None else self.observer_gain

    @property
    def deformation_limit_mm(self):
        return self.depth_mm + 2.0 if self.max_deformation_mm is None else self.max_deformation_mm

    @property
    def on_real_motors(self):
        """The project's method on a realistic or calibrated hand: press_release, REAL_MOTOR_SETTINGS."""
        return self.method != "paper" and (self.hand == "realistic" or self.calibration is not None)

    @property
    def press_protocol(self):
        """The protocol run: press for the paper's method, else the given one, else on real motors press_release (rising to stop at the precision)."""
        if self.method == "paper" or self.protocol is not None:
            return "press" if self.method == "paper" else self.protocol
        return ("rising" if self.stop_at_precision else "press_release") if self.on_real_motors else "press"

    @property
    def press_cycles(self):  # a property, not a field's default: ``replace`` would fix it to the protocol it copies from
        return PROTOCOL_CYCLES.get(self.press_protocol, 1) if self.cycles is None else self.cycles

    @property
    def press_force_limit_n(self):
        return PRESS_FORCE_SHARE * self.max_force_n if self.press_force_n is None else self.press_force_n

    def governor_settings(self):  # the settle after a precision stop: long enough for consistency.hold_relaxation
        precision = self.precision_percent / 100.0 if self.stop_at_precision else None
        return GovernorSettings(self.press_force_limit_n, precision, settle=5.0 / self.observer_gain_per_s + 0.2)

    @property
    def end_time(self):
        return protocol_end_time(self.press_protocol, self.duration_s, self.hold_s, self.press_cycles)

    @property
    def hand_label(self):
        """What a calibration of this simulated hand is labelled with."""
        return f"simulated {self.hand} hand, seed {self.seed}" if self.hand == "realistic" else f"simulated {self.hand} hand"

    def hand_parameters(self):
        """The simulated hand's truth (for the simulated finger block and the emulator only)."""
        return with_effects(make_hand(self.hand, self.seed, self.motor), self.hand_effects)

    def target(self) -> Optional[SpringObject]:
        """The object pressed (name, true stiffness, diameter); None if neither is given (a real hand's may be unknown)."""
        if self.stiffness_n_per_mm is not None:
            k = check_custom_stiffness(self.stiffness_n_per_mm)
            diameter = DEFAULT_DIAMETER_MM if self.diameter_mm is None else self.diameter_mm
            return SpringObject("custom", float(k), diameter, retardation_time_s=self.retardation_time_s)
        if self.object is None:
            return None
        obj = lookup_object(self.object)
        diameter = obj.diameter_mm if self.diameter_mm is None else self.diameter_mm
        return SpringObject(obj.name, obj.stiffness_n_per_mm, diameter, obj.paper_estimate_n_per_mm, self.retardation_time_s)

    def true_model(self) -> Optional[ObjectModel]:
        """The simulated object's model (catalogue for its stiffness, with ``object_parameters``), or None."""
        target = self.target()
        if target is None:
            return None
        return make_model(self.object_model, target.stiffness, self.object_parameters, soft_foam=target.name == "sponge_ball")

    def validate(self, require_object=True):
        """Checks every value before anything is built; raises ValueError naming the first bad one.

        Args:
            require_object: the finger is simulated (simulation, the emulator): the object must be
                known, and the plant steps are counted.
        """
        validate_scenario(self, require_object, METHODS)

    def estimator_settings(self):
        """The RLS's settings (the paper's method: λ = 0.5 as published)."""
        forgetting = 0.5 if self.method == "paper" else self.forgetting
        return EstimatorSettings(forgetting, self.observer_gain_per_s, self.period,
                                 deformation_resolution=self.deformation_resolution_mm * 1e-3,
                                 unmodelled_force=friction_force_bound_n(self))

    def hand_pose(self):
        return hand_pose(squeeze_axis(self.contact_configuration_rad), self.hand_rpy_deg)

    def geometry(self):
        return FingerGeometry.from_plant(make_finger_plant(self.hand_pose()))


def _hand_default(name):
    """A Scenario field read as its value, or, left None, as ``Scenario.default_of`` decides; stored as given
    (so a scenario keeps saying what it was told, and takes the defaults of the hand it is on)."""
    def get(self):
        value = self.__dict__.get(name)
        return self.default_of(name) if value is None else value

    def set(self, value):
        self.__dict__[name] = value

    return property(get, set, doc=f"{name}, or the hand's default if left None")


for _name in (*PAPER_SETTINGS, "plant_time_step_s"):
    setattr(Scenario, _name, _hand_default(_name))


def stuck_friction_bound_nm(s: Scenario):
    """Stuck friction allowed for per joint, N·m: ``joint_friction_bound_nm``, else 0 (ideal) or the XL330's."""
    default = 0.0 if s.hand == "ideal" else XL330_COULOMB_FRICTION_NM
    return default if s.joint_friction_bound_nm is None else s.joint_friction_bound_nm


def friction_force_bound_n(s: Scenario):
    """The pressing force that joint friction of ``joint_friction_bound_nm`` each can fake at the contact
    configuration, N: the bound times Σ|c| of the observer's mappings (pinv(Jᵀ)'s, the joints alike)."""
    q0 = np.asarray(s.contact_configuration_rad, float)
    J, n = planar_jacobian(q0, s.geometry()), squeeze_axis(q0)
    mappings = (n @ np.linalg.pinv(J.T), axis_coefficients(J, n, np.zeros(3)))
    return stuck_friction_bound_nm(s) * float(max(np.abs(c).sum() for c in mappings))


def real_motor_scenario(**overrides) -> Scenario:
    """A realistic hand's trial with the control loop for real motors (``REAL_MOTOR_SETTINGS``), whatever
    hand ``overrides`` name."""
    return replace(Scenario(hand="realistic", **REAL_MOTOR_SETTINGS), **overrides)


def as_calibrated(s: Scenario) -> Scenario:
    """``s`` with the loop and press a calibrated trial takes, where they were left to the hand's
    default: a calibration's presses are its trials' (on a hand, whatever its ``hand``)."""
    if s.method == "paper":
        return s
    unset = [name for name in REAL_MOTOR_SETTINGS if s.__dict__.get(name) is None]
    return s.with_changes(**{name: s.default_of(name, real_motors=True) for name in unset})


def hardware_scenario(**overrides) -> Scenario:
    """The hardware path's defaults: an 8 mm press and λ = 0.95, the object unknown, and the loop and
    press left to the hand's default: the real-motor loop once a calibration is given (real motors
    stick and slip at the paper's 50 Hz), else the paper's. The start pose, read through 4096-count
    encoders, puts the contact origin up to ~0.1 mm off: on the emulated hand the six objects came
    within 0.86-1.73 % at the paper's 5 mm and λ = 0.5, within 0.70 % at 8 mm and 0.95 (the paper's
    own experiment pressed 10 mm). The paper's settings stay one option away."""
    return Scenario(object=None, depth_mm=8.0, forgetting=0.95).with_changes(**overrides)


def load_scenario(filename, defaults: Scenario = None) -> Scenario:
    """A scenario from a YAML file (Drake's typed loader; missing keys keep ``defaults``; a file of
    nothing but comments keeps them all, as an empty hardware config does).

    Raises:
        ValueError: one line naming the file and the problem (missing, not text, not YAML, YAML tags,
            not a mapping, an unknown key or a value of the wrong type).
    """
    text, document = read_yaml_mapping(filename, "scenario file")
    defaults = defaults or Scenario()
    if not document:
        return defaults.with_changes()
    try:
        check_field_types(defaults.with_changes(**_as_loaded(document)))  # names the key; Drake's message would not
        return yaml_load_typed(schema=Scenario, data=text, defaults=defaults)
    except (RuntimeError, ValueError, TypeError) as e:
        raise ValueError(f"scenario file {filename}: {str(e).splitlines()[0]}") from None


def _as_loaded(document: dict):
    """The document's Scenario keys with numbers as Drake's loader reads them: PyYAML leaves ``1e-3``
    (no dot) a string, which Drake converts to a float where a number is expected."""
    def number(value):
        try:
            return float(value) if isinstance(value, str) else value
        except ValueError:
            return value

    out = {}
    for f in fields(Scenario):
        if f.name in document:
            value = document[f.name]
            if f.type not in (str, Optional[str]):
                if isinstance(value, dict):
                    value = {k: number(v) for k, v in value.items()}
                else:
                    value = [number(v) for v in value] if isinstance(value, list) else number(value)
            out[f.name] = value
    return out
