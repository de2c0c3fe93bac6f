"""The pinch grasp's first part (docs/pinch.md): the full LEAP hand as the LEAP hand is, and a free
sphere that the index and thumb pads alone hold, by Drake's point contact on SAP, under gravity."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant

from drake_leap.pinch import Grasp, pinch_trial, run_grasp
from drake_leap.systems.leap_hand import FINGERS, JOINTS, PAD_RADIUS_M, add_leap_hand, make_hand_plant, pad_points, pinch_pose


def test_the_hand_has_the_leap_joint_order_motor_ids_and_masses():
    plant = MultibodyPlant(0.0)
    hand = add_leap_hand(plant, RigidTransform())
    plant.Finalize()
    assert plant.num_positions() == 16 and plant.num_actuated_dofs() == 16
    # per finger abduction, MCP flexion, PIP, DIP by motor ID; in the chain the flexion comes first
    for finger, (abduction, mcp, pip, dip) in FINGERS.items():
        if finger != "thumb":
            assert plant.GetJointByName(str(mcp), hand).parent_body().name() == "palm_lower"
            assert plant.GetJointByName(str(abduction), hand).parent_body() == plant.GetJointByName(str(mcp), hand).child_body()
    assert plant.GetJointByName("12", hand).parent_body().name() == "palm_lower"
    for name in JOINTS:
        actuator = plant.GetJointActuatorByName(f"motor_{name}", hand)
        assert actuator.joint().name() == name
        assert actuator.input_start() == int(name)  # the actuation vector, and every torque by motor, is by motor ID
    assert plant.CalcTotalMass(plant.CreateDefaultContext(), [hand]) == pytest.approx(0.746, abs=1e-6)


def test_the_pinch_pose_puts_the_pads_an_objects_diameter_apart_or_says_what_it_reaches():
    plant = make_hand_plant(RigidTransform([0.0, 0.0, 0.3]))
    context = plant.CreateDefaultContext()
    for diameter in (0.03, 0.04, 0.055, 0.065):
        _, q, centre = pinch_pose(plant, diameter, gap=0.002)
        index, thumb = pad_points(plant, context, q)
        assert np.linalg.norm(index - thumb) - 2 * PAD_RADIUS_M == pytest.approx(diameter + 0.002, abs=1e-6)
        assert np.allclose(centre, 0.5 * (index + thumb))
        lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
        assert np.all(q >= lower) and np.all(q <= upper)
    with pytest.raises(ValueError, match=r"^the pinch reaches objects \d+ to \d+ mm across, not 120 mm$"):
        pinch_pose(plant, 0.12)


@pytest.mark.parametrize("stiffness, diameter", [(79.0, 0.036), (119.0, 0.037), (34.0, 0.046)])
def test_the_pads_alone_hold_a_free_object_once_the_placing_hand_lets_go(stiffness, diameter):
    grasp = Grasp(stiffness=stiffness, diameter=diameter, friction=0.8)
    result = run_grasp(grasp)
    assert result["held"] and result["moved_m"] < 0.25 * diameter  # still between the pads, through the press
    forces = result["pad_forces_n"]
    assert set(forces) == {"fingertip", "thumb_fingertip"}
    # the pads squeeze it from opposite sides, and their friction carries its weight
    assert np.dot(forces["fingertip"], forces["thumb_fingertip"]) < 0
    assert sum(f[2] for f in forces.values()) == pytest.approx(grasp.mass * 9.81, rel=0.05)


def test_a_slippery_object_falls_out_of_the_same_grasp():
    """The mango at μ 0.1 (51 g: its weight beyond what the pads' friction and the tilt of their
    normals carry; the 24 g lemon stays, cradled)."""
    result = run_grasp(Grasp(stiffness=34.0, diameter=0.046, friction=0.1))
    assert not result["held"] and result["drop_m"] > 0.05 and result["pad_forces_n"] == {}


def test_both_fingers_observers_give_the_force_the_object_feels_across_gravity():
    """From what the hand measures alone (joint angles, velocities, torques): the force squeezing the
    object, the mean of both pads' along the line between them, across gravity, against the contact
    forces Drake applied (the grasp held still at the end)."""
    from drake_leap.pinch.estimate import squeeze_from_both_sides

    grasp = Grasp()
    result = run_grasp(grasp)
    (force,), _, _ = squeeze_from_both_sides(make_hand_plant(grasp.palm_pose()), result["logs"])
    true = result["pad_forces_n"]
    across = 0.5 * (np.linalg.norm(true["fingertip"][:2]) + np.linalg.norm(true["thumb_fingertip"][:2]))
    assert force[-1] == pytest.approx(across, rel=0.03)


@pytest.mark.parametrize("friction", [0.8, 0.3, 0.1])
def test_a_fall_is_told_from_what_the_hand_measures(friction):
    """The squeeze from both fingers' observers says whether the object stayed, as Drake's truth does:
    the mango holds at μ 0.8 and falls at 0.3 and 0.1."""
    from drake_leap.pinch.estimate import measured_outcome, squeeze_from_both_sides

    grasp = Grasp(stiffness=34.0, diameter=0.046, friction=friction)
    result = run_grasp(grasp)
    (force,), _, _ = squeeze_from_both_sides(make_hand_plant(grasp.palm_pose()), result["logs"])
    outcome = measured_outcome(grasp, force, result["logs"]["time"])
    assert (outcome["status"] == "held") == result["held"] == (friction == 0.8)
    if not result["held"]:
        assert outcome["stop_reason"].startswith("the object slipped out of the grasp and fell: the pads' squeeze went from 0.3")


def test_the_pads_patches_keep_a_held_object_from_spinning_about_the_squeeze():
    """Point contact has no torsional friction: without the patches' (``PadPatches``) the orange spun
    at up to 17 rad/s about the line between the pads through the press, like a wheel on an axle."""
    grasp = Grasp(stiffness=75.0, diameter=0.061)
    logs = run_grasp(grasp)["logs"]
    spin = np.linalg.norm(logs["object_state"][:, 7:10], axis=1)
    assert spin[logs["time"] > grasp.press_start_s].max() < 2.0


@pytest.mark.parametrize("name", ["lemon", "mango", "orange", "potato", "tomato", "sponge_ball"])
def test_each_table_object_pinched_is_within_3_percent_and_inside_its_interval(name):
    """The ideal hand's pinch of a Table I object (its stiffness and diameter, a fruit's density, the
    sponge ball's a tenth of it), estimated from both fingers' observers and the pads' approach alone."""
    from drake_leap.pinch import pinch_trial
    from drake_leap.systems.spring_object import OBJECTS

    target = OBJECTS[name]
    grasp = Grasp(stiffness=target.stiffness, diameter=target.diameter_mm * 1e-3, density=100.0 if name == "sponge_ball" else 1000.0)
    estimate = pinch_trial(grasp)["estimate"]
    assert estimate["status"] in ("converged", "not_converged")
    low, high = estimate["interval_n_per_m"]
    assert low <= target.stiffness <= high
    assert estimate["stiffness_n_per_m"] == pytest.approx(target.stiffness, rel=0.03)


@pytest.mark.parametrize("stiffness, diameter, density", [(48.0, 0.031, 200.0), (140.0, 0.055, 600.0)])
def test_other_objects_pinched_keep_the_truth_inside_their_interval(stiffness, diameter, density):
    """Objects that are not Table I's: a small light one (its centre sits furthest off the line between
    the pads, 0.15 of the way to it) and a stiff one."""
    from drake_leap.pinch import pinch_trial

    estimate = pinch_trial(Grasp(stiffness=stiffness, diameter=diameter, density=density))["estimate"]
    low, high = estimate["interval_n_per_m"]
    assert low <= stiffness <= high and estimate["stiffness_n_per_m"] == pytest.approx(stiffness, rel=0.03)


def test_an_object_sliding_in_the_grasp_is_slipped_not_estimated():
    """A heavy soft object whose friction barely holds it creeps down between the pads through the
    press (6 mm in Drake's truth) and stays: told from the squeeze moving while the pads hold still."""
    from drake_leap.pinch import pinch_trial

    trial = pinch_trial(Grasp(stiffness=42.0, diameter=0.057, friction=1.0))
    assert trial["held"] and trial["moved_m"] > 0.003
    estimate = trial["estimate"]
    assert estimate["status"] == "slipped" and estimate["stiffness_n_per_m"] is None
    assert "while the pads held still" in estimate["note"]


def test_a_squeeze_that_falls_as_the_pads_close_does_not_fit_a_spring():
    from drake_leap.pinch.estimate import pinch_stiffness

    grasp = Grasp()
    t = np.arange(0.0, grasp.end_s, 1e-3)
    approach = np.interp(t, [0, grasp.press_start_s, grasp.press_start_s + grasp.press_s, grasp.press_start_s + 2 * grasp.press_s, grasp.end_s],
                         [0, 0, grasp.press_depth, 0, 0])
    force = 0.5 - 20.0 * approach + 1e-4 * np.sin(t * 37.0)
    estimate = pinch_stiffness(grasp, t, force[None, :].repeat(3, axis=0), 0.04 - approach)
    assert estimate["status"] == "does_not_fit" and estimate["stiffness_n_per_m"] is None


def synthetic_press(grasp, hold_move):
    """A spring's squeeze through ``grasp``'s press, moving by ``hold_move`` of its swing over the final hold."""
    from drake_leap.pinch.estimate import SETTLED_S

    t = np.arange(0.0, grasp.end_s + 1e-6, 1e-3)
    end = grasp.press_start_s + 2 * grasp.press_s
    approach = np.interp(t, [0, grasp.press_start_s, grasp.press_start_s + grasp.press_s, end, grasp.end_s],
                         [0, 0, grasp.press_depth, 0, 0])
    swing = 50.0 * grasp.press_depth
    force = 0.5 + 50.0 * approach + hold_move * swing * np.clip((t - end - SETTLED_S) / (grasp.end_s - end - SETTLED_S), 0.0, 1.0)
    return t, force[None, :].repeat(3, axis=0), 0.04 - approach, swing


def test_a_hold_that_moves_by_more_than_the_bound_and_the_readings_resolution_is_slipped():
    from drake_leap.pinch.estimate import SLIP_DRIFT, pinch_stiffness

    grasp = Grasp()
    t, force, separation, swing = synthetic_press(grasp, 1.5 * SLIP_DRIFT)
    assert pinch_stiffness(grasp, t, force, separation)["status"] == "slipped"
    # The same move, where one count of the readings could make it: not told from a still object.
    coarse = pinch_stiffness(grasp, t, force, separation, resolution=SLIP_DRIFT * swing)
    assert coarse["status"] in ("converged", "not_converged") and abs(coarse["stiffness_n_per_m"] / 50.0 - 1) < 0.01
    t, force, separation, swing = synthetic_press(grasp, 3.0 * SLIP_DRIFT)
    assert pinch_stiffness(grasp, t, force, separation, resolution=SLIP_DRIFT * swing)["status"] == "slipped"


def test_a_readings_resolution_is_the_smallest_step_it_shows():
    from drake_leap.pinch.estimate import reading_step

    counts = np.array([[3, 7, 5], [5, 7, 5], [7, 7, 9], [5, 7, 1]], float) * 3.54e-4  # N·m per mA count
    assert np.isclose(reading_step(counts), 2 * 3.54e-4)
    assert np.isclose(reading_step(np.vstack([counts, [6 * 3.54e-4, 7 * 3.54e-4, 1 * 3.54e-4]])), 3.54e-4)
    assert reading_step(np.ones((5, 3))) == 0.0
    assert np.isclose(reading_step(np.array([1.0, np.nan, 4.0, 2.0])), 1.0)  # one column; NaNs left out
    assert reading_step(np.zeros((0, 3))) == 0.0


def test_the_holds_allowance_is_a_current_count_a_motor_and_a_velocity_step_where_one_moved():
    from drake_leap.pinch.estimate import TILTS, final_hold, resolution_drift, squeeze_from_both_sides

    grasp = Grasp(stiffness=75.0, diameter=0.07)
    plant = make_hand_plant(grasp.palm_pose())
    logs = {key: value[::5] for key, value in run_grasp(grasp)["logs"].items()}
    kt, vq = 0.354e-3, 0.229 * 2 * np.pi / 60  # N·m per mA; rad/s per velocity unit
    state = logs["state"].copy()
    state[:, 16:] = np.round(state[:, 16:] / vq) * vq
    logs = dict(logs, torque=np.round(logs["torque"] / kt) * kt, state=state)
    hold = final_hold(grasp, logs["time"])
    assert not np.any(state[hold, 16:])  # the joints read still over the hold
    per_torque = squeeze_from_both_sides(plant, logs, TILTS).per_torque
    still = resolution_drift(plant, per_torque, logs, hold)
    assert still == pytest.approx(np.abs(per_torque[np.flatnonzero(hold)[-1]]).sum() * kt, rel=1e-6)
    state[np.flatnonzero(hold)[3], 16 + 2] = vq  # one reading of one joint a step off rest
    assert resolution_drift(plant, per_torque, dict(logs, state=state), hold) > 2 * still


@pytest.mark.parametrize("stiffness, diameter", [(2.0, 44), (100.0, 52)])  # N/mm, mm: a stiff fruit, a rigid ball
def test_an_object_stiffer_than_the_pinch_measures_gets_a_lower_bound_not_a_number(stiffness, diameter):
    from drake_leap.pinch.estimate import MEASURABLE_N_PER_M

    estimate = pinch_trial(Grasp(stiffness=1e3 * stiffness, diameter=1e-3 * diameter))["estimate"]
    low, high = estimate["interval_n_per_m"]
    assert estimate["status"] == "stiffer_than_measurable" and estimate["stiffness_n_per_m"] is None and high is None
    assert low <= MEASURABLE_N_PER_M and low <= 1e3 * stiffness


def test_a_press_that_moves_neither_the_pads_nor_the_squeeze_as_read_does_not_fit():
    from drake_leap.pinch.estimate import pinch_stiffness

    grasp = Grasp()
    t, force, separation, _ = synthetic_press(grasp, 0.0)
    still = pinch_stiffness(grasp, t, force, np.round(separation, 2))  # the approach under the readings' step
    assert still["status"] == "does_not_fit" and "moved neither" in still["note"]


def test_simulate_grasp_pinch_gives_the_estimate_its_interval_and_status_as_json(tmp_path):
    import json
    import subprocess

    from conftest import CLI

    out = subprocess.run([*CLI, "simulate", "--grasp", "pinch", "--stiffness", "0.06", "--diameter", "44", "--friction", "0.6",
                          "--depth", "3", "--json"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    assert r["grasp"] == "pinch" and r["friction_coefficient"] == 0.6 and r["status"] in ("converged", "not_converged")
    low, high = r["stiffness_interval_n_per_mm"]
    assert low <= 0.06 <= high and abs(r["error_percent"]) < 3.0
    assert 2.5 < r["deepest_deformation_mm"] < 3.5  # the pads' approach: the 3 mm press less what the thumb yields


@pytest.mark.parametrize("changes, message", [
    ({"hand": "realistic"}, "^grasp pinch runs the ideal hand, .*: hand is not taken with it yet$"),
    ({"hand_rpy_deg": [0.0, 90.0, 0.0]}, "^grasp pinch .*: hand_rpy_deg is not taken with it yet$"),
    ({"object_model": "burgers"}, "^grasp pinch .*: object_model is not taken with it yet$"),
    ({"friction_coefficient": 0.0}, r"^friction_coefficient must be in \(0, 2\], got 0$"),
    ({"stiffness_n_per_mm": 0.05, "diameter_mm": 110.0}, r"^the pinch reaches objects \d+ to \d+ mm across, not 110 mm$"),
    ({"grasp": "planar", "friction_coefficient": 0.5}, "^friction_coefficient is the pinch's"),
    ({"grasp": "power"}, "^grasp must be one of planar, pinch, got 'power'$"),
    ({"plant_time_step_s": 0.01}, r"^the pinch's plant step must be at most 5 ms \(.*\), got 10 ms$"),
])
def test_the_pinch_refuses_what_it_does_not_take_in_one_line(changes, message):
    from drake_leap.scenario import Scenario

    with pytest.raises(ValueError, match=message):
        Scenario(**{"grasp": "pinch", **changes}).validate()


def test_the_pinch_bench_draws_held_out_grasps_the_pinch_takes_and_judges_them_against_the_truth():
    from drake_leap.benchmarks.pinch import HELD_OUT, held_out_grasp, judged

    for seed in (1, 2, 3):
        scenario = held_out_grasp(seed)
        scenario.validate()
        assert all(low <= getattr(scenario, key) <= high for key, (low, high) in HELD_OUT.items())
    assert held_out_grasp(4) == held_out_grasp(4) != held_out_grasp(5)
    base = {"true_stiffness_n_per_mm": 0.05, "half_width_percent": 4.0, "wall_time_s": 1.0, "truth_held": True, "truth_slid_mm": 0.01}
    rows = [base | {"status": "not_converged", "error_percent": 1.0, "stiffness_interval_n_per_mm": [0.048, 0.052]},
            base | {"status": "converged", "error_percent": -3.0, "stiffness_interval_n_per_mm": [0.0475, 0.0495]},
            base | {"status": "slipped", "error_percent": None, "stiffness_interval_n_per_mm": [None, None], "truth_slid_mm": 4.0},
            base | {"status": "not_converged", "error_percent": 9.0, "stiffness_interval_n_per_mm": [0.04, 0.06], "truth_slid_mm": 2.0},
            base | {"status": "stopped", "error_percent": None, "stiffness_interval_n_per_mm": [None, None], "truth_held": False}]
    g = judged(rows)
    assert g["estimated"] == 2 and g["worst_error_percent"] == 3.0 and g["coverage"] == 0.5
    assert g["converged"] == 1 and g["converged_truth_outside"] == 1
    assert g["moved_in_grasp"] == 3 and g["moved_told"] == 2 and g["moved_given_an_estimate"] == 1
    assert g["truths"] == {"held": 2, "slid": 2, "fell": 1} and g["held_but_said_moved"] == 0


def test_a_sweep_runs_pinch_trials_as_any_other(tmp_path):
    from drake_leap.analysis.sweep import run_sweep, summary_view
    from drake_leap.scenario import Scenario

    from drake_leap.analysis.report import coverage
    from drake_leap.analysis.results import read_results

    table = run_sweep([Scenario(grasp="pinch", object="potato", depth_mm=3.0)], tmp_path / "r.csv", workers=0)
    (row,) = [summary_view(r) for r in table.to_dict("records")]
    assert not isinstance(row["error"], str) and row["grasp"] == "pinch" and row["status"] in ("converged", "not_converged")
    assert abs(row["error_percent"]) < 3.0
    assert coverage(read_results(tmp_path / "r.csv")) == 1.0  # the interval reads back from the CSV, and holds the truth


def test_the_pinch_estimate_holds_at_a_bus_rate_of_100_hz():
    """A hand's bus reads 16 motors far slower than the plant's 2 ms steps: the replay from every 5th
    tick (the torque as read at each) still holds the truth and stays within 3 %."""
    from drake_leap.pinch.estimate import TILTS, pinch_stiffness, squeeze_from_both_sides

    grasp = Grasp(stiffness=119.0, diameter=0.037)
    logs = {key: value[::5] for key, value in run_grasp(grasp)["logs"].items()}
    assert np.diff(logs["time"]) == pytest.approx(0.01)
    force, separation, _ = squeeze_from_both_sides(make_hand_plant(grasp.palm_pose()), logs, TILTS)
    estimate = pinch_stiffness(grasp, logs["time"], force, separation)
    low, high = estimate["interval_n_per_m"]
    assert low <= 119.0 <= high and estimate["stiffness_n_per_m"] == pytest.approx(119.0, rel=0.03)


def test_positions_read_in_encoder_counts_widen_the_interval_to_hold_the_truth():
    """Read at 100 Hz with the joints rounded to 4096 counts a turn, a soft, wide grasp's approach
    loses the thumb's yield (under a count): the estimate moves by some points, and the interval
    takes the rounding in (through the SDK such a grasp read -5.8 %, outside the fit's own ±5.8 %)."""
    from drake_leap.pinch.estimate import approach_rounding, hand_estimate

    grasp = Grasp(stiffness=42.0, diameter=0.057, friction=1.5)
    plant = make_hand_plant(grasp.palm_pose())
    logs = {key: value[::5] for key, value in run_grasp(grasp)["logs"].items()}
    count = 2 * np.pi / 4096
    read = dict(logs, state=np.hstack([np.round(logs["state"][:, :16] / count) * count, logs["state"][:, 16:]]))
    assert approach_rounding(plant, logs, grasp) < 1e-9 < 5e-5 < approach_rounding(plant, read, grasp)
    exact, rounded = (hand_estimate(grasp, plant, L)[2] for L in (logs, read))
    assert abs(rounded["stiffness_n_per_m"] - exact["stiffness_n_per_m"]) > 0.02 * 42.0  # the counts move it
    assert rounded["half_width_percent"] > exact["half_width_percent"] + 2.0
    low, high = rounded["interval_n_per_m"]
    assert low <= 42.0 <= high


def test_the_pinch_steps_its_plant_at_the_scenarios_step_and_the_estimate_does_not_depend_on_it():
    """``plant_time_step_s`` is the pinch's plant step, and its observers' tick: at 5 ms rather than the
    default 2 ms the potato's estimate moves by well under its interval, which widens with fewer ticks."""
    from drake_leap.pinch.grasp import grasp_from_scenario
    from drake_leap.scenario import Scenario

    runs = {}
    for step in (2e-3, 5e-3):
        scenario = Scenario(grasp="pinch", object="potato", plant_time_step_s=step)
        grasp = grasp_from_scenario(scenario, scenario.target())
        trial = pinch_trial(grasp)
        assert np.diff(trial["logs"]["time"]) == pytest.approx(step)
        runs[step] = trial["estimate"]
    fine, coarse = runs[2e-3], runs[5e-3]
    assert coarse["stiffness_n_per_m"] == pytest.approx(fine["stiffness_n_per_m"], rel=0.002)
    assert fine["half_width_percent"] < coarse["half_width_percent"]


def test_a_simulated_pinch_log_reestimates_to_the_same_estimate(tmp_path):
    """``simulate --grasp pinch --log``: the hand's readings by motor ID; ``estimate`` of it gives the
    simulation's own estimate again (nothing of Drake's truth is in the log)."""
    import json
    import subprocess

    from conftest import CLI

    log = tmp_path / "pinch.csv"
    ran = subprocess.run(CLI + ["simulate", "--grasp", "pinch", "--object", "tomato", "--log", str(log), "--json"],
                         capture_output=True, text=True, timeout=300)
    again = subprocess.run(CLI + ["estimate", str(log), "--json"], capture_output=True, text=True, timeout=300)
    assert ran.returncode == 0 and again.returncode == 0, again.stderr
    first, second = json.loads(ran.stdout), json.loads(again.stdout)
    for key in ("estimated_stiffness_n_per_mm", "stiffness_interval_n_per_mm", "status", "error_percent"):
        assert second[key] == first[key]
    assert "truth_held" not in second and log.read_text().splitlines()[0] == "# drake_leap pinch log v1"


def test_the_observers_integrate_over_each_ticks_measured_length_where_a_hand_logged_it():
    """A hand logs each tick's measured length: the replay integrates over it (within (0, 1/K_O], as
    the finger's observer); a simulation logs none, and the logs' own spacing is the tick."""
    from drake_leap.pinch.estimate import OBSERVER_GAIN_PER_S, tick_lengths

    t = np.arange(5) * 0.01
    assert tick_lengths({"time": t}, OBSERVER_GAIN_PER_S) == pytest.approx(np.full(5, 0.01))
    assert tick_lengths({"time": t, "interval": np.full(5, np.nan)}, OBSERVER_GAIN_PER_S) == pytest.approx(np.full(5, 0.01))
    measured = np.array([0.01, 0.013, 0.007, 0.5, 0.01])
    assert tick_lengths({"time": t, "interval": measured}, OBSERVER_GAIN_PER_S) == pytest.approx([0.01, 0.013, 0.007, 0.02, 0.01])


def test_the_pinch_steps_its_plant_at_its_own_default_and_a_given_step_is_kept(tmp_path):
    from drake_leap.pinch.grasp import grasp_from_scenario
    from drake_leap.scenario import PLANT_STEP_S, Scenario, load_scenario

    assert Scenario().plant_time_step_s == PLANT_STEP_S["planar"] == 2e-3
    pinch = Scenario(grasp="pinch", object="mango")
    assert grasp_from_scenario(pinch, pinch.target()).time_step == PLANT_STEP_S["pinch"] == 4e-3
    (tmp_path / "step.yaml").write_text("plant_time_step_s: 0.002\n")
    given = load_scenario(tmp_path / "step.yaml", pinch)
    assert grasp_from_scenario(given, given.target()).time_step == 2e-3
    assert pinch.with_changes(grasp="planar").plant_time_step_s == 2e-3  # left to the grasp's, not frozen
