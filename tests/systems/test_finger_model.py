"""The finger model: URDF through the package map, LEAP geometry, and kinematics against the plant."""

import numpy as np
import pytest
from pydrake.autodiffutils import InitializeAutoDiff
from pydrake.multibody.tree import JacobianWrtVariable

from drake_leap.systems.finger_model import (
    JOINTS, FingerDynamics, FingerGeometry, forward_kinematics, hand_pose, inverse_kinematics, make_finger_plant, planar_jacobian, squeeze_axis,
)
from drake_leap.scenario import Scenario
from drake_leap.systems.trajectory import check_reachable, cubic, joint_reference, protocol_end_time, squeeze_trajectory

Q0 = np.array(Scenario().contact_configuration_rad)


@pytest.fixture(scope="module")
def plant():
    return make_finger_plant(hand_pose(squeeze_axis(Q0)))


@pytest.fixture(scope="module")
def geometry(plant):
    return FingerGeometry.from_plant(plant)


def test_plant_is_the_planar_3r_finger(plant):
    assert plant.num_positions() == 3 and plant.num_velocities() == 3 and plant.num_actuators() == 3
    assert [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices()] == list(JOINTS)


def test_geometry_is_leap_index_finger(geometry):
    np.testing.assert_allclose(geometry.lengths, [0.0531, 0.0361, 0.048], atol=1e-9)
    np.testing.assert_allclose(geometry.lower, [-0.314, -0.506, -0.366])
    np.testing.assert_allclose(geometry.upper, [2.23, 1.885, 2.042])
    np.testing.assert_allclose(geometry.effort, 0.52)


def test_link_masses(plant):
    masses = {b: plant.GetBodyByName(b).default_mass() for b in ("mcp_bracket", "proximal", "middle", "distal")}
    assert masses["mcp_bracket"] + masses["proximal"] == pytest.approx(0.076)
    assert masses["middle"] == pytest.approx(0.037) and masses["distal"] == pytest.approx(0.016)


def test_forward_kinematics_and_jacobian_match_plant(plant, geometry):
    from pydrake.multibody.tree import JacobianWrtVariable

    context = plant.CreateDefaultContext()
    palm, tip = plant.GetFrameByName("palm"), plant.GetFrameByName("fingertip")
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(geometry.lower, geometry.upper)
        plant.SetPositions(context, q)
        p = plant.CalcPointsPositions(context, tip, np.zeros(3), palm)[:, 0]
        np.testing.assert_allclose(forward_kinematics(q, geometry), p[:2], atol=1e-12)
        J = plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, tip, np.zeros(3), palm, palm)
        np.testing.assert_allclose(planar_jacobian(q, geometry), J[:2], atol=1e-12)


def test_inverse_kinematics_inverts_forward_kinematics_with_constraint(geometry):
    rng = np.random.default_rng(2)
    tested = 0
    for _ in range(200):
        q = rng.uniform(geometry.lower, geometry.upper)
        if q[1] < 0.05:  # the IK returns the curled branch
            continue
        tip, pitch = forward_kinematics(q, geometry), np.sum(q)
        q_ik = inverse_kinematics(tip, pitch, geometry)
        np.testing.assert_allclose(q_ik, q, atol=1e-9)
        assert np.sum(q_ik) == pytest.approx(pitch)
        tested += 1
    assert tested > 50


def test_inverse_kinematics_refuses_unreachable(geometry):
    with pytest.raises(ValueError, match="out of the finger's reach"):
        inverse_kinematics(np.array([0.3, 0.0]), 0.0, geometry)
    with pytest.raises(ValueError, match="outside its limits"):
        inverse_kinematics(forward_kinematics(np.array([0.4, 0.5, -0.5]), geometry), 0.4, geometry)
    with pytest.raises(ValueError, match="beyond the finger's reach"):
        check_reachable(Q0, 0.040, geometry)


def test_inverse_kinematics_of_many_tips_is_that_of_each_and_fails_on_the_first_bad_one(geometry):
    rng = np.random.default_rng(5)
    q = rng.uniform(geometry.lower, geometry.upper, size=(1000, 3))
    q[:, 1] = np.abs(q[:, 1]) + 0.05  # the curled branch
    q[:, 2] = 0.4 - q[:, 0] - q[:, 1]
    q = q[(q[:, 2] >= geometry.lower[2]) & (q[:, 2] <= geometry.upper[2]) & (q[:, 1] <= geometry.upper[1])]
    assert len(q) > 20
    tips = np.array([forward_kinematics(qk, geometry) for qk in q])
    np.testing.assert_allclose(inverse_kinematics(tips, 0.4, geometry),
                               [inverse_kinematics(tip, 0.4, geometry) for tip in tips], atol=1e-12)
    past_limit, unreachable = forward_kinematics(np.array([0.4, 0.5, -0.5]), geometry), np.array([0.3, 0.0])
    with pytest.raises(ValueError, match="joint 'dip'"):  # the first bad knot's error, as one by one
        inverse_kinematics(np.array([tips[0], past_limit, unreachable]), 0.4, geometry)
    with pytest.raises(ValueError, match="out of the finger's reach"):
        inverse_kinematics(np.array([tips[0], unreachable, past_limit]), 0.4, geometry)
    with pytest.raises(ValueError, match="outside its limits"):  # not a silent NaN
        inverse_kinematics(np.array([np.nan, 0.05]), 0.4, geometry)


def test_joint_reference_derivatives_match_finite_differences(geometry):
    tip0, n, pitch = forward_kinematics(Q0, geometry), squeeze_axis(Q0), np.sum(Q0)
    depth, duration, eps = 0.005, 4.0, 1e-5

    def q_at(t):
        s, sd, sdd = cubic(t, depth, duration)
        return joint_reference(tip0 + s * n, sd * n, sdd * n, pitch, geometry)

    for t in (0.5, 1.7, 3.2):
        q, v, a = q_at(t)
        np.testing.assert_allclose(v, (q_at(t + eps)[0] - q_at(t - eps)[0]) / (2 * eps), rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(a, (q_at(t + eps)[1] - q_at(t - eps)[1]) / (2 * eps), rtol=1e-4, atol=1e-7)
        assert np.sum(q) == pytest.approx(pitch) and np.sum(v) == pytest.approx(0, abs=1e-12)
        # the tip moves along the squeeze axis only
        offset = forward_kinematics(q, geometry) - tip0
        assert offset @ n == pytest.approx(cubic(t, depth, duration)[0], abs=1e-12)
        assert abs(offset @ np.array([-n[1], n[0]])) < 1e-12


def test_squeeze_trajectory_is_cubic_then_hold(geometry):
    positions, accelerations, speed = squeeze_trajectory(
        contact_configuration=Q0, depth=0.005, duration=4.0, hold=1.0, geometry=geometry, knot_period=0.02)
    tip0, n = forward_kinematics(Q0, geometry), squeeze_axis(Q0)
    depth_at = lambda t: (forward_kinematics(positions.value(t)[:, 0], geometry) - tip0) @ n
    assert depth_at(0.0) == pytest.approx(0, abs=1e-12)
    assert depth_at(2.0) == pytest.approx(0.0025, abs=1e-9)
    assert depth_at(4.5) == pytest.approx(0.005, abs=1e-9)
    np.testing.assert_allclose(positions.EvalDerivative(0.0, 1)[:, 0], 0, atol=1e-12)
    np.testing.assert_allclose(positions.EvalDerivative(4.0, 1)[:, 0], 0, atol=1e-12)
    assert speed.value(2.0)[0, 0] == pytest.approx(1.5 * 0.005 / 4.0) and speed.value(4.5)[0, 0] == 0.0


def test_press_release_presses_holds_releases_half_way_and_holds(geometry):
    positions, _, speed = squeeze_trajectory(contact_configuration=Q0, depth=0.005, duration=4.0, hold=1.0,
                                             geometry=geometry, knot_period=0.02, protocol="press_release")
    tip0, n = forward_kinematics(Q0, geometry), squeeze_axis(Q0)
    depth_at = lambda t: (forward_kinematics(positions.value(t)[:, 0], geometry) - tip0) @ n
    assert positions.end_time() == pytest.approx(protocol_end_time("press_release", 4.0, 1.0)) and positions.end_time() == 8.0
    for t, d in ((4.5, 0.005), (6.0, 0.00375), (7.0, 0.0025), (8.0, 0.0025)):
        assert depth_at(t) == pytest.approx(d, abs=1e-9)
    assert speed.value(6.0)[0, 0] == pytest.approx(-1.5 * 0.0025 / 2.0) and speed.value(7.5)[0, 0] == 0.0


def test_press_release_cycles_press_back_to_depth_and_release_again(geometry):
    """Two cycles: after the first release and hold, back to depth over half the duration, hold,
    release half way again, hold; the later moves cover the same deformations both ways."""
    positions, _, speed = squeeze_trajectory(contact_configuration=Q0, depth=0.005, duration=4.0, hold=1.0,
                                             geometry=geometry, knot_period=0.02, protocol="press_release", cycles=2)
    tip0, n = forward_kinematics(Q0, geometry), squeeze_axis(Q0)
    depth_at = lambda t: (forward_kinematics(positions.value(t)[:, 0], geometry) - tip0) @ n
    assert positions.end_time() == pytest.approx(protocol_end_time("press_release", 4.0, 1.0, cycles=2)) and positions.end_time() == 14.0
    for t, d in ((7.5, 0.0025), (8.0, 0.0025), (9.0, 0.00375), (10.0, 0.005), (10.5, 0.005), (12.0, 0.00375), (13.0, 0.0025), (14.0, 0.0025)):
        assert depth_at(t) == pytest.approx(d, abs=1e-9)
    assert speed.value(9.0)[0, 0] == pytest.approx(1.5 * 0.0025 / 2.0) and speed.value(12.0)[0, 0] == pytest.approx(-1.5 * 0.0025 / 2.0)
    assert speed.value(10.5)[0, 0] == 0.0 and speed.value(13.5)[0, 0] == 0.0


def test_rising_cycles_press_to_depths_rising_to_the_depth_at_the_press_speed(geometry):
    """Three cycles to a third, two thirds and all of 5 mm, each released half way; every move at the
    first press's mean speed, so its peak speed (mid-move, 1.5 × the mean) is the same in each."""
    positions, _, speed = squeeze_trajectory(contact_configuration=Q0, depth=0.005, duration=3.0, hold=1.0,
                                             geometry=geometry, knot_period=0.01, protocol="rising", cycles=3)
    tip0, n = forward_kinematics(Q0, geometry), squeeze_axis(Q0)
    depth_at = lambda t: (forward_kinematics(positions.value(t)[:, 0], geometry) - tip0) @ n
    assert protocol_end_time("rising", 3.0, 1.0, cycles=3) == pytest.approx(13.5)
    assert 13.5 <= positions.end_time() <= 13.5 + 0.01 + 1e-9  # to the knot at or after the end
    top = 0.005 / 3
    for t, d in ((1.5, top), (2.5, top / 2), (5.0, 2 * top), (7.0, top), (10.0, 3 * top), (12.5, 1.5 * top), (13.5, 1.5 * top)):
        assert depth_at(t) == pytest.approx(d, abs=1e-9)
    peak = 1.5 * 0.005 / 3.0
    for t, sign in ((0.5, 1), (2.25, -1), (4.25, 1), (11.75, -1)):
        assert speed.value(t)[0, 0] == pytest.approx(sign * peak, rel=1e-6)


def test_dynamics_terms(plant):
    """p = M v; β = Cᵀv + τ_g, with Cᵀv = ∂T/∂q checked by AutoDiff of the kinetic energy (exact) at
    speeds from creeping to fast; J is the fingertip's planar Jacobian."""
    dynamics = FingerDynamics(plant)
    context = plant.CreateDefaultContext()
    plant_ad = plant.ToAutoDiffXd()
    context_ad = plant_ad.CreateDefaultContext()
    tip, palm = plant.GetFrameByName("fingertip"), plant.GetFrameByName("palm")
    rng = np.random.default_rng(3)
    for scale in (1e-4, 1e-2, 1.0, 10.0):
        q, v = Q0 + rng.uniform(-0.3, 0.3, 3), scale * rng.normal(size=3)
        p, beta, J = dynamics.terms(q, v)
        plant.SetPositionsAndVelocities(context, np.concatenate([q, v]))
        np.testing.assert_allclose(p, plant.CalcMassMatrix(context) @ v)
        plant_ad.SetPositions(context_ad, InitializeAutoDiff(q))
        plant_ad.SetVelocities(context_ad, v.astype(object))
        ct_v = plant_ad.CalcKineticEnergy(context_ad).derivatives()
        np.testing.assert_allclose(beta, ct_v + plant.CalcGravityGeneralizedForces(context), rtol=1e-7, atol=1e-10)
        J_full = plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, tip, np.zeros(3), palm, palm)
        np.testing.assert_allclose(J, J_full[:2])
    plant.SetPositions(context, Q0)  # at rest β is gravity alone
    np.testing.assert_array_equal(dynamics.terms(Q0, np.zeros(3))[1], plant.CalcGravityGeneralizedForces(context))


def test_models_found_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert make_finger_plant(hand_pose(squeeze_axis(Q0))).num_positions() == 3
