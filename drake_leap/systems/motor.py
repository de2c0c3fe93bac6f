"""The motors between the command and the plant: torque constant, current sensing, gearbox friction.

Each pressing joint is driven by a Dynamixel (XL330-M288-T or XC330-M288-T) in current control. The
host commands a torque τ_cmd; the motor receives the current i = τ_cmd / k_t,nom (1 mA steps, clamped
at its Current Limit) and holds it for a control period. At the output shaft it produces
τ_m = k_t · i with its own, unknown torque constant, and its 288:1 gearbox loses

    τ_f ∈ (F(v) + μ·|τ_m|) · Sgn(v) + b·v,    F(v) = F_c + (F_s − F_c) exp(−(v/v_s)²),

Coulomb friction with true stiction (Sgn is set-valued at v = 0: the joint stays stuck while the torque
on it is below the breakaway level F_s + μ|τ_m|), a Stribeck dip, viscous friction, and a
load-dependent part proportional to the motor torque, with μ different when the motor drives the
joint (τ_m·v > 0) and when it is back-driven. The motor reports Present Current: i plus a standby
offset plus noise, in 1 mA steps; ``torque_measured`` is that times k_t,nom, as on the real hand.

Friction is solved implicitly at the plant step (an explicit τ_f(v) at 2 ms is unstable at these
levels): with A = M + h·B, the next velocity is v⁺ = W − G τ_c where W = A⁻¹(M v + h τ_other) and
G = h A⁻¹, and the set-valued law is exactly the box-constrained QP min ½τᵀGτ − Wᵀτ, |τ_i| ≤ level_i
(its KKT conditions are "stuck inside the box, sliding on its faces"), solved exactly by trying
its active sets. M, the bias and gravity terms and the applied forces are the plant's own, at the step.

    @system
    name: Motors
    input_ports:
    - actuation
    - plant_state
    - applied_spatial_force
    output_ports:
    - joint_torque
    - torque_measured
"""

import functools
import itertools
import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.multibody.tree import BodyIndex, MultibodyForces
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_leap.systems.lifetime import weak_method


@dataclass(frozen=True)
class MotorParameters:
    """One motor at its output shaft (the joint). Torques N·m, velocities rad/s, currents mA.

    Attributes:
        torque_constant: true k_t, N·m/A.
        nominal_torque_constant: the k_t the host converts with (its config's), N·m/A.
        current_limit_ma: Current Limit, mA.
        coulomb, stiction: kinetic level F_c and breakaway level F_s ≥ F_c, N·m.
        stribeck_velocity: v_s, rad/s.
        viscous: b, N·m·s/rad.
        load_drive, load_backdrive: μ, friction per N·m of motor torque, driving and back-driven.
        current_noise_ma: σ of the reported current's noise, mA.
        current_offset_ma: offset of the reported current (standby), mA.
        current_step_ma: resolution of Goal and Present Current, mA (0: exact).
        armature: reflected rotor inertia, kg·m² (applied on the plant's joint actuator).
    """

    torque_constant: float
    nominal_torque_constant: float
    current_limit_ma: float
    coulomb: float = 0.0
    stiction: float = 0.0
    stribeck_velocity: float = 0.05
    viscous: float = 0.0
    load_drive: float = 0.0
    load_backdrive: float = 0.0
    current_noise_ma: float = 0.0
    current_offset_ma: float = 0.0
    current_step_ma: float = 0.0
    armature: float = 1.8e-3

    @property
    def has_friction(self):
        return max(self.coulomb, self.stiction, self.viscous, self.load_drive, self.load_backdrive) > 0


def quantize(value, step):
    """``value`` rounded to a multiple of ``step`` (``step`` 0: unchanged), half to even as numpy rounds."""
    if step <= 0:
        return value
    if isinstance(value, float):  # a plain float at every tick: Python's round costs a tenth of numpy's
        return float(round(value / step) * step)
    return np.round(np.asarray(value) / step) * step


def goal_current(torque_command, motor: MotorParameters):
    """The current the motor is asked for, mA: τ_cmd / k_t,nom, in its steps, clamped at the limit."""
    i = quantize(1e3 * torque_command / motor.nominal_torque_constant, motor.current_step_ma)
    return float(min(max(i, -motor.current_limit_ma), motor.current_limit_ma))


def reported_current(current_ma, motor: MotorParameters, noise):
    """Present Current, mA: the current plus the standby offset plus ``noise``·σ, in the motor's steps."""
    return float(quantize(current_ma + motor.current_offset_ma + motor.current_noise_ma * noise, motor.current_step_ma))


NOISE_BLOCK = 1024  # ticks of reading noise drawn at once


def reading_noise(seed, tick, n):
    """The standard normal draws of the reading's noise at a control tick, one per motor: a function of
    (seed, tick) alone, so a hand gives the same readings whatever ran before. Drawn a block of ticks
    at a time (a generator for every tick cost more than the rest of the motors' tick)."""
    return _noise_block(seed, tick // NOISE_BLOCK, n)[tick % NOISE_BLOCK].tolist()


@functools.lru_cache(maxsize=4)
def _noise_block(seed, block, n):
    # Three words of entropy: no block shares its stream with a hand's draw (hands.py seeds with two).
    block = np.random.default_rng([seed, block, n]).standard_normal((NOISE_BLOCK, n))
    block.flags.writeable = False  # shared by every caller of the cache
    return block


def friction_levels(v, motor_torque, free_velocity, motors):
    """Coulomb magnitude per joint at velocity v, N·m: the Stribeck curve plus the load-dependent part.

    Whether the motor drives or is back-driven is read from the velocity, or, for a joint at rest,
    from the velocity it would take without friction (``free_velocity``).
    """
    levels = []
    for vi, tau, free, m in zip(v, motor_torque, free_velocity, motors):
        direction = vi if vi != 0.0 else free
        mu = m.load_drive if tau * direction >= 0 else m.load_backdrive
        levels.append(m.coulomb + (m.stiction - m.coulomb) * math.exp(-(vi / m.stribeck_velocity) ** 2) + mu * abs(tau))
    return levels


def solve_columns(columns, b):
    """x with K x = b where K has the given ``columns`` (sequences of floats), as a list: 3×3 by
    Cramer's rule in plain floats (for the systems of every plant step numpy's call overhead costs more
    than the arithmetic), else numpy."""
    if len(b) != 3:
        return np.linalg.solve(np.array(columns, float).reshape(len(b), len(b)).T, np.array(b, float)).tolist()
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = columns
    bc = (b1 * c2 - b2 * c1, b2 * c0 - b0 * c2, b0 * c1 - b1 * c0)  # col1 × col2, and so on
    ca = (c1 * a2 - c2 * a1, c2 * a0 - c0 * a2, c0 * a1 - c1 * a0)
    ab = (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)
    x, y, z = b
    det = a0 * bc[0] + a1 * bc[1] + a2 * bc[2]
    return [(x * bc[0] + y * bc[1] + z * bc[2]) / det, (x * ca[0] + y * ca[1] + z * ca[2]) / det,
            (x * ab[0] + y * ab[1] + z * ab[2]) / det]


def coulomb_step(A, r, h, upper):
    """The Coulomb torques τ and the next velocity v⁺ of A v⁺ = r − h τ under the set-valued law: a
    joint stuck (v⁺_i = 0, |τ_i| ≤ upper_i) or sliding (τ_i = upper_i sgn v⁺_i). These are the KKT
    conditions of the box QP of the module docstring, whose solution is unique, so they are solved
    exactly by trying the active sets (each joint stuck, sliding forwards or backwards): first the one
    that the torque holding every joint, r/h, suggests (right at about 19 plant steps in 20), then
    those differing from it in one joint, then all 3ⁿ. ``A``, ``r`` as nested lists.

    Returns:
        (τ, v⁺) as lists; if rounding leaves no active set within 1e-12 N·m of the law, the closest.
    """
    n, hold = len(r), [ri / h for ri in r]  # the torques holding every joint
    guess = tuple([0 if -u <= t <= u else (1 if t > 0 else -1) for t, u in zip(hold, upper)])
    if not any(guess):  # every joint holds: that is the law's solution
        return hold, [0.0] * n
    columns, unit = list(zip(*A)), _unit_columns(n, h)
    scale = [columns[j][j] / h for j in range(n)]  # a velocity as the torque stopping it in a step
    tolerance, best = 1e-12 * (1.0 + max(upper)), None
    for case in _active_sets(guess):
        # Unknowns: τ_j of the stuck joints, v⁺_j of the sliding ones.
        y = solve_columns([columns[j] if c else unit[j] for j, c in enumerate(case)],
                          [ri - h * c * u for ri, c, u in zip(r, case, upper)])
        # How far the law is broken, N·m: torque beyond the box, or velocity against the friction.
        violation = max([-c * yj * k if c else abs(yj) - u for c, yj, u, k in zip(case, y, upper, scale)])
        if violation <= tolerance:
            break
        if best is None or violation < best[0]:
            best = (violation, case, y)
    else:
        _, case, y = best
    return [c * u if c else yj for c, yj, u in zip(case, y, upper)], [yj if c else 0.0 for c, yj in zip(case, y)]


@functools.lru_cache(maxsize=8)
def _unit_columns(n, h):
    """h·e_j, the column of a stuck joint's torque τ_j."""
    return tuple(tuple(h if i == j else 0.0 for i in range(n)) for j in range(n))


def _active_sets(guess):
    """The active sets to try (0 stuck, ±1 sliding that way): ``guess``, those differing from it in one
    joint, then all."""
    yield guess
    for j, g in enumerate(guess):
        for value in (0, 1, -1):
            if value != g:
                yield guess[:j] + (value,) + guess[j + 1:]
    yield from itertools.product((0, 1, -1), repeat=len(guess))


def box_qp(G, W, upper):
    """argmin ½τᵀGτ − Wᵀτ subject to |τ_i| ≤ upper_i (G symmetric positive definite): the Coulomb
    torques of the implicit friction step with W − Gτ the next velocity, solved as ``coulomb_step``
    with A = G⁻¹, r = G⁻¹W, h = 1."""
    A = np.linalg.inv(np.asarray(G, float))
    return np.array(coulomb_step(A.tolist(), (A @ np.asarray(W, float)).tolist(), 1.0, list(upper))[0])


def implicit_friction(M, v, tau_other, motor_torque, motors, h):
    """Friction torque of one backward-Euler step, N·m (what the gearbox takes from τ_m).

    Args:
        M: mass matrix at the step (armature included), kg·m².
        v: velocity at the step, rad/s.
        tau_other: every other generalized force at the step (motor, gravity, bias, applied), N·m.
        motor_torque: τ_m, N·m (for the load-dependent part).
        motors: a MotorParameters per joint.
        h: the plant's time step, s.

    Returns:
        (τ_f, v⁺): the friction torque and the velocity the step then reaches.
    """
    # Plain floats: numpy's call overhead would cost more than this 3×3 arithmetic, at every plant step.
    M, v = M.tolist(), v.tolist()
    b = [m.viscous for m in motors]
    A = [row[:] for row in M]
    for i, bi in enumerate(b):
        A[i][i] += h * bi
    r = [sum([m * vj for m, vj in zip(row, v)]) + h * t for row, t in zip(M, tau_other.tolist())]
    # The velocity without friction, A⁻¹r, is read only for a joint exactly at rest.
    free = solve_columns(list(zip(*A)), r) if 0.0 in v else v
    tau_c, v_next = coulomb_step(A, r, h, friction_levels(v, motor_torque.tolist(), free, motors))
    return np.array([t + bi * vn for t, bi, vn in zip(tau_c, b, v_next)]), np.array(v_next)


class Motors(LeafSystem):
    """The pressing joints' motors: hold each command for a control period, apply τ_m minus friction.

    Ports:
        actuation (input): commanded joint torques, N·m (3).
        plant_state (input): the plant's [q, v], rad, rad/s (6).
        applied_spatial_force (input): the spatial forces the plant receives (the object's).
        joint_torque (output): τ_m − τ_f, the torque on the joints, N·m (3): the plant's actuation.
        torque_measured (output): Present Current × k_t,nom, N·m (3).

    State: the held current and the reported current of each motor, mA.
    """

    def __init__(self, plant, motors, *, period, time_step, seed=0):
        super().__init__()
        self._plant, self._motors, self._h, self._seed = plant, tuple(motors), float(time_step), int(seed)
        self._period = float(period)
        self._context = plant.CreateDefaultContext()
        self._forces = MultibodyForces(plant)
        self._zero_acceleration = np.zeros(plant.num_velocities())
        self._friction = any(m.has_friction for m in self._motors)
        self._torque_constants = np.array([m.torque_constant * 1e-3 for m in self._motors])  # N·m/mA
        self._bodies = [plant.get_body(BodyIndex(i)) for i in range(plant.num_bodies())]  # by index, for the applied forces
        self._world = plant.world_frame()
        self._noisy = any(m.current_noise_ma > 0 for m in self._motors)
        n = len(self._motors)
        self._command = self.DeclareVectorInputPort("actuation", n)
        self._plant_state = self.DeclareVectorInputPort("plant_state", 2 * n)
        self._applied = self.DeclareAbstractInputPort("applied_spatial_force", AbstractValue.Make([ExternallyAppliedSpatialForce()]))
        self._held = self.DeclareDiscreteState(n)
        self._reported = self.DeclareDiscreteState(n)
        self.DeclareVectorOutputPort("joint_torque", BasicVector(n), weak_method(self._calc_joint_torque),
                                     prerequisites_of_calc={self.all_sources_ticket()})
        self.DeclareVectorOutputPort("torque_measured", BasicVector(n), weak_method(self._calc_measured),
                                     prerequisites_of_calc={self.discrete_state_ticket(self._reported)})
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        # The hold starts with the first command, not at zero (which would leave the finger torque-free
        # for the first plant step): any Simulator latches it at Initialize, with no priming to remember.
        self.DeclareInitializationDiscreteUpdateEvent(self._update)

    def motor_torque(self, context):
        """τ_m = k_t · i of the held currents, N·m."""
        return self._torque_constants * context.get_discrete_state(self._held).value()

    def latch(self, context, state=None, time=None):
        """Takes the command now on the input: the held currents and the currents then reported."""
        command = self._command.Eval(context)
        held = [goal_current(c, m) for c, m in zip(command, self._motors)]
        noise = [0.0] * len(held)
        if self._noisy:  # drawn from (seed, tick): the same hand gives the same readings, run after run
            tick = int(round((context.get_time() if time is None else time) / self._period))
            noise = reading_noise(self._seed, tick, len(held))
        reported = [reported_current(i, m, e) for i, m, e in zip(held, self._motors, noise)]
        target = state if state is not None else context.get_mutable_discrete_state()
        target.get_mutable_vector(self._held).SetFromVector(held)
        target.get_mutable_vector(self._reported).SetFromVector(reported)

    def _update(self, context, state):
        self.latch(context, state)

    def _calc_measured(self, context, output):
        reported = context.get_discrete_state(self._reported).value()
        output.SetFromVector([m.nominal_torque_constant * 1e-3 * i for m, i in zip(self._motors, reported)])

    def _calc_joint_torque(self, context, output):
        tau_m = self.motor_torque(context)
        if not self._friction:
            output.SetFromVector(tau_m)
            return
        x = self._plant_state.Eval(context)
        n = len(self._motors)
        plant, pc = self._plant, self._context
        plant.SetPositionsAndVelocities(pc, x)
        M = plant.CalcMassMatrix(pc)
        # Inverse dynamics at zero acceleration, given gravity (the plant's force elements) and the
        # applied forces, is C v − τ_g − Jᵀ F: every generalized force but the motors', in one call.
        forces = self._forces
        plant.CalcForceElementsContribution(pc, forces)
        for force in self._applied.Eval(context):
            self._bodies[force.body_index].AddInForce(pc, force.p_BoBq_B, force.F_Bq_W, self._world, forces)
        tau_other = tau_m - plant.CalcInverseDynamics(pc, self._zero_acceleration, forces)
        tau_f, _ = implicit_friction(M, x[n:], tau_other, tau_m, self._motors, self._h)
        output.SetFromVector(tau_m - tau_f)


# The XL330/XC330 sensors: Present Position 4096 counts a turn, Present Velocity in 0.229 rpm steps.
RAD_PER_COUNT = 2.0 * np.pi / 4096
VELOCITY_STEP = 0.229 * 2.0 * np.pi / 60.0


def read_encoders(x, n=3):
    """[q, v] as the motors report them: q to whole counts, v to whole velocity steps. (The model's
    zero is motor angle π, a whole count, so the grid is the motor's.)"""
    x = np.asarray(x, float).tolist()  # plain floats (``quantize``): it runs at every tick

    def read(value, step):  # a diverged plant's NaN or inf passes through, as numpy's rounding passes it
        return quantize(value, step) if math.isfinite(value) else value

    return np.array([read(a, RAD_PER_COUNT) for a in x[:n]] + [read(b, VELOCITY_STEP) for b in x[n:]])


class Encoders(LeafSystem):
    """The joints as the motors read them.

    Ports:
        plant_state (input): [q, v], rad, rad/s (6).
        state (output): the same at the encoders' resolution (6).
    """

    def __init__(self, n=3):
        super().__init__()
        self._n = n
        self._x = self.DeclareVectorInputPort("plant_state", 2 * n)
        self.DeclareVectorOutputPort("state", 2 * n, weak_method(self._calc_state), prerequisites_of_calc={self._x.ticket()})

    def _calc_state(self, context, output):
        output.SetFromVector(read_encoders(self._x.Eval(context), self._n))
