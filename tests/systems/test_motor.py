"""The motor model against analytic cases: stuck below breakaway, M⁻¹(τ − τ_f) above it; the current
path (steps, limit, offset, noise); the named hands."""

from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_leap.systems.finger_model import hand_pose, make_finger_plant, squeeze_axis
from drake_leap.systems.hands import MOTOR_TYPES, RANGES, ideal_hand, make_hand, realistic_hand
from drake_leap.systems.motor import (
    MotorParameters, box_qp, goal_current, implicit_friction, read_encoders, reported_current,
)
from drake_leap.systems.simulated_finger import make_simulated_finger, prime_hold

H = 2e-3
Q0 = np.array([0.4, 0.5, 0.4])
X_WH = hand_pose(squeeze_axis(Q0))
STICKY = MotorParameters(torque_constant=0.354, nominal_torque_constant=0.354, current_limit_ma=1750,
                         coulomb=0.02, stiction=0.03, viscous=0.005, load_drive=0.2, load_backdrive=0.1)


def test_one_joint_stays_stuck_below_breakaway_and_accelerates_above():
    M = np.array([[2e-3]])
    for tau in (0.029, -0.029, 0.0):  # below stiction 0.03 (no motor torque: no load part)
        tau_f, v_next = implicit_friction(M, np.zeros(1), np.array([tau]), np.zeros(1), (STICKY,), H)
        assert v_next[0] == pytest.approx(0.0, abs=1e-15) and tau_f[0] == pytest.approx(tau, abs=1e-15)
    # Above breakaway, from rest: (M + h b) v⁺ = h (τ − F_s).
    tau_f, v_next = implicit_friction(M, np.zeros(1), np.array([0.05]), np.zeros(1), (STICKY,), H)
    assert v_next[0] == pytest.approx(H * (0.05 - 0.03) / (2e-3 + H * 0.005), rel=1e-12)
    # Sliding fast (Stribeck gone), with a motor torque: level F_c + μ_drive |τ_m|, plus viscous.
    v = np.array([1.0])
    tau_f, v_next = implicit_friction(M, v, np.array([0.05]), np.array([0.05]), (STICKY,), H)
    level = 0.02 + 0.2 * 0.05
    assert v_next[0] == pytest.approx((2e-3 * 1.0 + H * (0.05 - level)) / (2e-3 + H * 0.005), rel=1e-9)
    assert tau_f[0] == pytest.approx(level + 0.005 * v_next[0], rel=1e-9)
    # Back-driven (motor torque against the motion): μ_backdrive.
    tau_f, _ = implicit_friction(M, v, np.array([-0.05]), np.array([-0.05]), (STICKY,), H)
    assert tau_f[0] == pytest.approx(0.02 + 0.1 * 0.05 + 0.005 * _[0], rel=1e-9)


def test_box_qp_satisfies_the_friction_law_when_coupled():
    rng = np.random.default_rng(3)
    for _ in range(20):
        A = rng.standard_normal((3, 3))
        G = A @ A.T + 0.5 * np.eye(3)
        W, upper = rng.standard_normal(3), rng.uniform(0.1, 1.0, 3)
        tau = box_qp(G, W, upper)
        v = W - G @ tau
        for i in range(3):
            if abs(tau[i]) < upper[i] - 1e-9:
                assert abs(v[i]) < 1e-9  # stuck inside the box
            else:
                assert np.sign(tau[i]) * v[i] >= -1e-9  # sliding: friction opposes the motion


def finger_with(motor, actuation):
    hand = replace(ideal_hand(), motors=(motor,) * 3)
    finger, plant = make_simulated_finger(X_WH=X_WH, contact_configuration=Q0, stiffness=0.0, diameter=None,
                                          period=0.02, time_step=H, hand=hand)
    simulator = Simulator(finger)
    context = simulator.get_mutable_context()
    finger.GetInputPort("actuation").FixValue(context, actuation)
    prime_hold(finger, context)
    return finger, plant, simulator


def gravity_torque(plant, q):
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    return -plant.CalcGravityGeneralizedForces(context)


def test_finger_held_below_breakaway_does_not_move():
    plant = make_finger_plant(X_WH)
    # Gravity compensation plus 0.02 N·m on each joint: below the breakaway level 0.03 + 0.2·|τ|.
    tau = gravity_torque(plant, Q0) + np.array([0.02, -0.02, 0.02])
    finger, _, simulator = finger_with(STICKY, tau)
    simulator.AdvanceTo(1.0)
    x = finger.GetOutputPort("state").Eval(simulator.get_context())
    np.testing.assert_allclose(x, np.concatenate([Q0, np.zeros(3)]), atol=1e-12)


def test_finger_above_breakaway_accelerates_as_the_dynamics_say():
    plant = make_finger_plant(X_WH)
    tau = gravity_torque(plant, Q0) + np.array([0.08, 0.0, 0.0])
    finger, sim_plant, simulator = finger_with(STICKY, tau)
    simulator.AdvanceTo(0.1)
    x = finger.GetOutputPort("state").Eval(simulator.get_context())
    assert x[3] > 0.1  # the MCP joint broke away and moves
    # One more plant step: its acceleration is M⁻¹(τ + τ_g − C v − τ_f), τ_f the sliding friction.
    context = sim_plant.CreateDefaultContext()
    sim_plant.SetPositionsAndVelocities(context, x)
    M = sim_plant.CalcMassMatrix(context)
    other = tau + sim_plant.CalcGravityGeneralizedForces(context) - sim_plant.CalcBiasTerm(context)
    tau_f, v_next = implicit_friction(M, x[3:], other, tau, (STICKY,) * 3, H)
    assert tau_f[0] == pytest.approx(0.02 + 0.2 * abs(tau[0]) + 0.005 * v_next[0], rel=1e-6)
    simulator.AdvanceTo(0.1 + H)
    x_next = finger.GetOutputPort("state").Eval(simulator.get_context())
    np.testing.assert_allclose(x_next[3:], v_next, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose((v_next - x[3:]) / H, np.linalg.solve(M, other - tau_f), rtol=1e-9, atol=1e-9)


def test_current_path_steps_limit_offset_and_noise():
    m = MotorParameters(torque_constant=0.39, nominal_torque_constant=0.354, current_limit_ma=350,
                        current_noise_ma=3.0, current_offset_ma=10.0, current_step_ma=1.0)
    assert goal_current(0.1, m) == round(100 / 0.354)
    assert goal_current(1.0, m) == 350 and goal_current(-1.0, m) == -350
    assert reported_current(100.0, m, 0.0) == 110.0
    assert reported_current(100.0, m, 1.0) == 113.0
    x = read_encoders([0.4, 0.5, 0.4, 0.01, 0.02, -0.05])
    assert np.all(np.abs(x[:3] - [0.4, 0.5, 0.4]) <= np.pi / 4096 + 1e-15)
    assert x[3] == 0.0 and x[5] == pytest.approx(-2 * 0.229 * 2 * np.pi / 60)


def test_realistic_hands_are_drawn_in_their_ranges_and_repeat_by_seed():
    a, b, c = realistic_hand(1), realistic_hand(1), realistic_hand(2)
    assert a == b and a != c
    for seed in range(1, 6):
        hand = realistic_hand(seed)
        for m in hand.motors:
            assert RANGES["coulomb"][0] <= m.coulomb <= RANGES["coulomb"][1]
            assert RANGES["armature"][0] <= m.armature <= RANGES["armature"][1]
            assert abs(m.torque_constant / 0.354 - 1) <= 0.1
            assert m.stiction >= m.coulomb and m.current_step_ma == 1.0
        assert all(0.9 <= s <= 1.1 for s in hand.link_mass_scales)
    xc = make_hand("realistic", 1, "xc330")
    assert xc.motors[0].nominal_torque_constant == MOTOR_TYPES["xc330"].torque_constant
    with pytest.raises(ValueError, match="unknown hand"):
        make_hand("wooden")


def test_a_realistic_trial_is_deterministic():
    from drake_leap.scenario import Scenario
    from drake_leap.trials import simulate

    scenario = Scenario(object="mango", hand="realistic", seed=4, duration_s=1.0, hold_s=0.2)
    first, second = (simulate(scenario)[1] for _ in range(2))
    np.testing.assert_array_equal(first["torque_measured"], second["torque_measured"])
    np.testing.assert_array_equal(first["state"], second["state"])


def test_hand_effects_change_only_the_truth_they_name_and_are_range_checked():
    from dataclasses import replace as _replace

    from drake_leap.scenario import Scenario
    from drake_leap.systems.hands import FRICTION_FIELDS, check_hand_effects, realistic_hand

    plain = Scenario(hand="realistic", seed=7).hand_parameters()
    assert plain == realistic_hand(7)
    drifted = Scenario(hand="realistic", seed=7, hand_effects={"friction_scale": 1.25, "torque_constant_scale": 0.95}).hand_parameters()
    for a, b in zip(plain.motors, drifted.motors):
        assert b.torque_constant == pytest.approx(0.95 * a.torque_constant)
        assert all(getattr(b, f) == pytest.approx(1.25 * getattr(a, f)) for f in FRICTION_FIELDS)
        assert _replace(b, torque_constant=a.torque_constant, **{f: getattr(a, f) for f in FRICTION_FIELDS}) == a
    for bad, words in (({"backlash": 1.0}, "unknown"), ({"friction_scale": 10.0}, "must be 0.25 to 4"),
                       ({"torque_constant_scale": "x"}, "must be 0.8 to 1.2")):
        with pytest.raises(ValueError, match=words):
            check_hand_effects(bad)
