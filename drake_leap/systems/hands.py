"""Named hands: the motors and links of the hand a simulated finger block (or the emulator) is.

``ideal`` is the model itself (ideal torque sources, exact sensing): the paper's simulation.
``realistic`` is a LEAP hand of real motors: the XL330's published identification (BAM, ICRA 2025)
as the nominal, and each motor drawn around it from a seed, as motors of one batch differ. The drawn
parameters are the hand's truth: only the simulated finger block and the emulator's hand receive a
``HandParameters``; nothing in the estimation chain, the calibration or the command line reads it.
"""

from dataclasses import dataclass, replace

import numpy as np

from drake_leap.systems.motor import MotorParameters

HANDS = ("ideal", "realistic")
# Reflected rotor inertia of an XL330 at its output: BAM's identification gives 1.7-2.1e-3 kg·m².
NOMINAL_ARMATURE = 1.8e-3
GEAR_RATIO = 288.4
# Per-draw ranges of the realistic hand (uniform). Coulomb, viscous and load-dependent friction bracket
# BAM's two XL330 models (m1: Coulomb 0.013-0.021 N·m, viscous 0.004-0.008; m6: ≈ 0.28 × |τ_m|).
RANGES = {
    "coulomb": (0.005, 0.025),          # N·m
    "load": (0.1, 0.3),                 # of |motor torque|
    "viscous": (0.002, 0.01),           # N·m·s/rad
    "armature": (1.2e-3, 2.4e-3),       # kg·m²
    "torque_constant": (-0.10, 0.10),   # relative to nominal
    "link_mass": (-0.10, 0.10),         # relative to nominal
    "current_noise_ma": (2.0, 5.0),     # σ, mA
    # Assumptions (no published figure): breakaway above the kinetic level, back-driven friction
    # relative to driving, and the standby part of the reported current.
    "stiction_ratio": (1.1, 1.5),
    "backdrive_ratio": (0.5, 1.0),
    "current_offset_ma": (0.0, 17.0),
}


@dataclass(frozen=True)
class MotorType:
    """A Dynamixel model of the LEAP hands.

    Attributes:
        name, model_number: as the motor reports them (Model Number register).
        torque_constant: nominal k_t, N·m/A (stall torque / stall current at 5 V).
        current_limit_ma: the Current Limit register's maximum, mA.
        stall_torque: N·m at 5 V (the model's effort limit).
    """

    name: str
    model_number: int
    torque_constant: float
    current_limit_ma: float
    stall_torque: float


# LEAP Hand Lite: XL330-M288-T (0.52 N·m / 1.47 A). Full LEAP Hand: XC330-M288-T (metal gears,
# coreless; stall about 0.93 N·m; its k_t here is stall torque over the Current Limit, an estimate).
MOTOR_TYPES = {
    "xl330": MotorType("XL330-M288-T", 1200, 0.354, 1750.0, 0.52),
    "xc330": MotorType("XC330-M288-T", 1240, 0.93 / 2.352, 2352.0, 0.93),
}


@dataclass(frozen=True)
class HandParameters:
    """The physics of one hand's pressing finger.

    Attributes:
        name: "ideal" or "realistic".
        seed: the draw (realistic) or 0.
        motor_type: key of ``MOTOR_TYPES``.
        motors: one MotorParameters per pressing joint (MCP, PIP, DIP).
        link_mass_scales: true mass (and inertia) of each segment over the URDF's (3,).
        sensor_resolution: read joints through 4096-count encoders and 0.229 rpm velocity steps.
    """

    name: str
    seed: int
    motor_type: str
    motors: tuple
    link_mass_scales: tuple = (1.0, 1.0, 1.0)
    sensor_resolution: bool = False

    @property
    def armature(self):
        return np.array([m.armature for m in self.motors])


def ideal_hand(motor_type="xl330", current_limit_ma=None) -> HandParameters:
    """The model's own hand: exact torque sources at the nominal constant, saturated at the stall
    torque (or ``current_limit_ma``), exact sensing, nominal armature and masses."""
    t = MOTOR_TYPES[motor_type]
    limit = t.stall_torque / t.torque_constant * 1e3 if current_limit_ma is None else current_limit_ma
    motor = MotorParameters(torque_constant=t.torque_constant, nominal_torque_constant=t.torque_constant,
                            current_limit_ma=limit, armature=NOMINAL_ARMATURE)
    return HandParameters("ideal", 0, motor_type, (motor,) * 3)


def draw_motor(rng, t: MotorType, current_limit_ma):
    """One motor drawn around the nominal (``RANGES``)."""
    u = {key: rng.uniform(*r) for key, r in RANGES.items()}
    coulomb = u["coulomb"]
    return MotorParameters(
        torque_constant=t.torque_constant * (1.0 + u["torque_constant"]),
        nominal_torque_constant=t.torque_constant,
        current_limit_ma=current_limit_ma,
        coulomb=coulomb, stiction=coulomb * u["stiction_ratio"], stribeck_velocity=0.05,
        viscous=u["viscous"], load_drive=u["load"], load_backdrive=u["load"] * u["backdrive_ratio"],
        current_noise_ma=u["current_noise_ma"], current_offset_ma=u["current_offset_ma"], current_step_ma=1.0,
        armature=u["armature"],
    ), u["link_mass"]


def realistic_hand(seed, motor_type="xl330", current_limit_ma=None) -> HandParameters:
    """A hand of real motors, drawn from ``seed`` (the same seed, the same hand)."""
    t = MOTOR_TYPES[motor_type]
    rng = np.random.default_rng([8, int(seed)])
    limit = t.current_limit_ma if current_limit_ma is None else current_limit_ma
    motors, masses = zip(*(draw_motor(rng, t, limit) for _ in range(3)))
    return HandParameters("realistic", int(seed), motor_type, tuple(motors),
                          tuple(1.0 + m for m in masses), sensor_resolution=True)


def make_hand(name, seed=0, motor_type="xl330", current_limit_ma=None) -> HandParameters:
    """The named hand (``HANDS``); ValueError for another name."""
    if motor_type not in MOTOR_TYPES:
        raise ValueError(f"unknown motor '{motor_type}' (known: {', '.join(MOTOR_TYPES)})")
    if name == "ideal":
        return ideal_hand(motor_type, current_limit_ma)
    if name == "realistic":
        return realistic_hand(seed, motor_type, current_limit_ma)
    raise ValueError(f"unknown hand '{name}' (known: {', '.join(HANDS)})")


# Truth-side changes of a hand for studies (``Scenario.hand_effects``, ``--hand-effect KEY=VALUE``): a
# hand that has drifted since it was calibrated (a warm winding, a worn or warm gearbox). Their
# plausible ranges: the XL330's torque constant falls about 0.1 %/K (NdFeB) and a winding warms by
# tens of kelvin; gearbox friction varies by tens of percent with temperature and wear (assumptions).
HAND_EFFECTS = {"friction_scale": (0.25, 4.0), "torque_constant_scale": (0.8, 1.2)}
FRICTION_FIELDS = ("coulomb", "stiction", "viscous", "load_drive", "load_backdrive")


def check_hand_effects(effects):
    """Refuses, in one line naming it, an unknown effect or a value outside its range (``HAND_EFFECTS``)."""
    for key, value in effects.items():
        if key not in HAND_EFFECTS:
            raise ValueError(f"hand effect '{key}': unknown (known: {', '.join(HAND_EFFECTS)})")
        low, high = HAND_EFFECTS[key]
        if not (isinstance(value, (int, float)) and low <= value <= high):
            raise ValueError(f"hand effect {key}={value}: must be {low:g} to {high:g}")


def with_effects(hand: HandParameters, effects) -> HandParameters:
    """The hand with ``effects`` ({name: value}, ``HAND_EFFECTS``) applied to its motors' truth."""
    check_hand_effects(effects)
    friction = effects.get("friction_scale", 1.0)
    kt = effects.get("torque_constant_scale", 1.0)
    motors = tuple(replace(m, torque_constant=m.torque_constant * kt,
                           **{f: getattr(m, f) * friction for f in FRICTION_FIELDS}) for m in hand.motors)
    return replace(hand, motors=motors)


def without_friction(hand: HandParameters) -> HandParameters:
    """The same hand with its gearboxes frictionless (for tests and studies of one effect)."""
    motors = tuple(replace(m, coulomb=0.0, stiction=0.0, viscous=0.0, load_drive=0.0, load_backdrive=0.0) for m in hand.motors)
    return replace(hand, motors=motors)
