"""The pinch through the hardware path: the real dynamixel-sdk over a pty to the emulated LEAP hand,
all 16 motors, whose physics is the simulated pinch block (lock-step, the real motors' resolution)."""

import re
import subprocess

import numpy as np
import pytest

from conftest import CLI
from drake_leap.emulator.fault_schedule import parse_fault
from drake_leap.emulator.hand import make_emulated_hand
from drake_leap.hardware import HardwareConfig, HardwareFault
from drake_leap.hardware.hand import MOTORS, HandBus
from drake_leap.pinch.estimate import NUMBERED
from drake_leap.pinch.on_hand import run_pinch_on_hand
from drake_leap.scenario import Scenario
from drake_leap.systems.leap_hand import by_motor_id, make_hand_plant

pytestmark = pytest.mark.usefixtures("patient_sdk")


def full_hand(**changes):
    """A config of the whole hand: the index's flexion pressing, every other motor held (the full
    LEAP hand's XC330-like 550 mA caps: at the lite hand's 350 the index's PIP tops out in the grip)."""
    return HardwareConfig(held_ids=[0, *range(4, 16)], current_limit_ma=550.0, held_current_limit_ma=550.0, **changes)


def pinch_on_emulator(name, config=None, faults=()):
    config = config or full_hand()
    scenario = Scenario(grasp="pinch", object=name)
    emulator, physics, _ = make_emulated_hand(scenario, config, lockstep=True, faults=faults)
    with emulator:
        config.port = emulator.port_path
        start = {i: emulator.motors[i].present_position for i in MOTORS}  # the grasp's first pose
        try:
            result = run_pinch_on_hand(Scenario(grasp="pinch", object=name), config, realtime=False)
        finally:
            torque_on = [m.torque_enabled for m in emulator.motors.values()]
            moved = {i: emulator.motors[i].goal_position - start[i] for i in MOTORS}
    return result, physics, torque_on, moved


@pytest.mark.parametrize("name", ["potato", "mango", "orange"])  # the orange's hold moves by current counts
def test_the_pinch_runs_through_the_sdk_on_all_16_motors_and_holds_the_truth(name):
    result, physics, torque_on, moved = pinch_on_emulator(name)
    k = physics.target.stiffness_n_per_mm
    assert result["hand"] == "hardware" and result["status"] in NUMBERED and result["rate_hz"] == 100.0
    low, high = result["stiffness_interval_n_per_mm"]
    assert low <= k <= high and abs(result["error_percent"]) < 3.0
    assert result["deepest_deformation_mm"] > 3.0  # the pads' approach, from the 16 motors' readings
    assert not any(torque_on)  # torque off once the run ends
    assert all(abs(moved[i]) > 20 for i in (12, 13, 14, 15))  # the thumb's motors closed too (counts)


def test_a_silent_thumb_motor_stops_the_pinch_with_torque_off():
    config = full_hand()
    emulator, _, _ = make_emulated_hand(Scenario(grasp="pinch", object="potato"), config, lockstep=True,
                                        faults=[parse_fault("silent:13@1.0")])
    with emulator:
        config.port = emulator.port_path
        with pytest.raises(HardwareFault, match="motor 13"):
            run_pinch_on_hand(Scenario(grasp="pinch", object="potato"), config, realtime=False)
        assert [i for i, m in emulator.motors.items() if m.torque_enabled] == [13]  # all but the one that went silent


def test_the_hand_bus_refuses_goal_angles_that_are_not_finite():
    config = full_hand()
    scenario = Scenario(grasp="pinch", object="potato")
    emulator, _, _ = make_emulated_hand(scenario, config, lockstep=True)
    with emulator:
        config.port = emulator.port_path
        with HandBus(config, by_motor_id(make_hand_plant(Scenario().hand_pose()))) as bus:
            with pytest.raises(ValueError, match="goal angles must be finite"):
                bus.write_positions(np.full(16, np.nan))
            assert not any(m.torque_enabled for m in emulator.motors.values())  # nothing was written


@pytest.mark.parametrize("args, message", [
    (["--diameter", "37", "--config", "{planar}"], r"^drake-leap: error: the pinch drives all 16 of the LEAP hand's motors: .* lack \[4, 5"),
    (["--config", "{full}"], r"^drake-leap: error: the pinch closes on the object's diameter: give --diameter MM"),
    (["--diameter", "37", "--config", "{full}", "--log", "{tmp}"], r"^drake-leap: error: --log .*: is a folder; give a file name$"),
    (["--diameter", "37", "--config", "{full}", "--no-realtime"], r"^drake-leap: error: an unpaced run is for the lock-step emulator \(a /dev/pts/N port\) only, not /dev/null$"),
])
def test_run_grasp_pinch_refuses_what_it_cannot_drive_in_one_line(tmp_path, args, message):
    (tmp_path / "planar.yaml").write_text("port: /dev/null\n")
    (tmp_path / "full.yaml").write_text("port: /dev/null\nheld_ids: [0, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]\n")
    args = [a.format(planar=tmp_path / "planar.yaml", full=tmp_path / "full.yaml", tmp=tmp_path) for a in args]
    out = subprocess.run(CLI + ["run", "--grasp", "pinch", *args], capture_output=True, text=True, timeout=120)
    assert out.returncode != 0 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and re.match(message, out.stderr.strip()), out.stderr


def test_the_pinch_log_replays_to_the_runs_own_estimate_and_a_fault_keeps_what_was_read(tmp_path):
    """``run --grasp pinch --log``: the readings streamed as the run goes; ``estimate LOG`` gives the
    run's estimate again; a run a silent motor stopped keeps every reading up to the fault."""
    from drake_leap.pinch.on_hand import estimate_pinch_log
    from drake_leap.runlog import read_log

    config = full_hand()
    scenario = Scenario(grasp="pinch", object="mango")
    emulator, _, _ = make_emulated_hand(scenario, config, lockstep=True)
    with emulator:
        config.port = emulator.port_path
        result = run_pinch_on_hand(scenario, config, realtime=False, log_path=tmp_path / "hand.csv")
    log = read_log(tmp_path / "hand.csv")
    assert log.kind == "pinch" and log.scenario["recorded_on"] == "hardware" and len(log["time_s"]) == result["ticks"]
    assert np.allclose(log["reading_interval_s"], 0.01)  # lock-step, each tick is one period long
    again = estimate_pinch_log(log)
    assert again["hand"] == "hardware" and again["estimated_stiffness_n_per_mm"] == result["estimated_stiffness_n_per_mm"]
    assert again["stiffness_interval_n_per_mm"] == result["stiffness_interval_n_per_mm"]

    config = full_hand()
    emulator, _, _ = make_emulated_hand(scenario, config, lockstep=True, faults=[parse_fault("silent:13@1.5")])
    with emulator:
        config.port = emulator.port_path
        with pytest.raises(HardwareFault, match="motor 13"):
            run_pinch_on_hand(scenario, config, realtime=False, log_path=tmp_path / "stopped.csv")
    stopped = read_log(tmp_path / "stopped.csv")
    times = stopped["time_s"]
    assert 1.4 < times[-1] < 1.6 and np.allclose(np.diff(times), 0.01)
    cut_short = estimate_pinch_log(stopped)  # what was kept says where it ended, not a traceback
    assert cut_short["status"] == "stopped" and cut_short["stop_reason"].startswith(f"the log ends at t = {times[-1]:.2f} s")


def test_an_object_that_falls_on_the_emulated_hand_ends_stopped_from_the_readings():
    """A slippery mango (μ 0.1 in the emulated hand's physics; the client does not know it) falls out
    of the grasp: told from the observers' squeeze alone, as in the simulation."""
    config = full_hand()
    emulator, physics, _ = make_emulated_hand(Scenario(grasp="pinch", object="mango", friction_coefficient=0.1), config,
                                              lockstep=True)
    with emulator:
        config.port = emulator.port_path
        result = run_pinch_on_hand(Scenario(grasp="pinch", object="mango"), config, realtime=False)
    assert physics.object_state()[6] < 0.0 and not physics.truth["truth_held"]  # Drake's truth: it fell well below the hand
    assert result["status"] == "stopped" and result["estimated_stiffness_n_per_mm"] is None
    assert result["stop_reason"].startswith("the object slipped out of the grasp and fell")


def test_the_emulated_hand_keeps_drakes_truth_of_its_last_run_for_judging():
    _, physics, _, _ = pinch_on_emulator("potato")
    assert physics.truth["truth_held"] and physics.truth["truth_slid_mm"] < 0.5 and physics.truth["truth_moved_mm"] < 10.0


def test_the_pinch_bench_runs_a_table_object_through_the_sdk_and_judges_it_by_drakes_truth():
    from drake_leap.benchmarks.pinch import emulated_pinch_trial, judged

    summary, _ = emulated_pinch_trial(Scenario(grasp="pinch", object="tomato"))
    assert summary["hand"] == "hardware" and summary["friction_coefficient"] is None  # the client is not told μ
    g = judged([summary])
    assert g["truths"]["held"] == 1 and g["estimated"] == 1 and g["coverage"] == 1.0 and g["worst_error_percent"] < 3.0


def test_the_motors_come_slowly_from_where_they_are_to_the_plans_first_pose():
    """A hand not at the pinch's first pose (a motor 0.5 rad off): ``move_to`` ramps every goal at
    0.5 rad/s at most (here 101 ticks of 10 ms), not a jump at the first tick; at the pose already, nothing."""
    from drake_leap.hardware import RAD_PER_COUNT

    config = full_hand()
    emulator, _, _ = make_emulated_hand(Scenario(grasp="pinch", object="potato"), config, lockstep=True)
    with emulator:
        config.port = emulator.port_path
        first = np.array([emulator.motors[i].present_position for i in MOTORS], float) * RAD_PER_COUNT - np.pi
        emulator.motors[5].present_position += round(0.5 / RAD_PER_COUNT)
        with HandBus(config, by_motor_id(make_hand_plant(Scenario().hand_pose()))) as bus:
            assert bus.move_to(first, 0.01) == np.ceil(round(0.5 / RAD_PER_COUNT) * RAD_PER_COUNT / (0.5 * 0.01))
            assert [emulator.motors[i].goal_position for i in MOTORS] == [round((a + np.pi) / RAD_PER_COUNT) for a in first]
            assert bus.move_to(first, 0.01) == 0  # there already: the emulated loops hold it
