"""The whole hardware path on a laptop: the real dynamixel-sdk, over a pty, to the emulated XL330 chain
whose motors are the project's Drake finger pressing an object (lock-step, real motor resolution)."""

import json
import re
import subprocess
import time
from dataclasses import replace

import dynamixel_sdk.port_handler as port_handler
import numpy as np
import pytest

from conftest import CLI, PATIENT_LATENCY_MS
from drake_leap.emulator.hand import FingerPhysics
from drake_leap.emulator import MotorChainEmulator
from drake_leap.hardware import HardwareConfig
from drake_leap.runlog import read_log
from drake_leap.scenario import REAL_MOTOR_LOOP, REAL_MOTOR_PRESS, as_calibrated, hardware_scenario
from drake_leap.trials import RunStopped, run_on_hand
from drake_leap.systems.spring_object import OBJECTS



pytestmark = pytest.mark.usefixtures("patient_sdk")


def emulated_hand(scenario, config):
    physics = FingerPhysics(scenario, config, scenario.period)
    emulator = MotorChainEmulator(list(config.pressing_ids) + list(config.held_ids), physics=physics,
                                  lockstep=True, period=scenario.period)
    physics.initialize(emulator.motors)
    return emulator, physics


def run_object(name, scenario=None):
    scenario = replace(scenario or hardware_scenario(), object=name)
    config = HardwareConfig()
    emulator, physics = emulated_hand(scenario, config)
    with emulator:
        config.port = emulator.port_path
        result, logs, station = run_on_hand(scenario, config, realtime=False)
        torque_on = [m.torque_enabled for m in emulator.motors.values()]
    return result, logs, physics, torque_on


@pytest.fixture(scope="module")
def hardware_table():
    with pytest.MonkeyPatch.context() as patch:  # module scope: the patient_sdk fixture's, by hand
        patch.setattr(port_handler, "LATENCY_TIMER", PATIENT_LATENCY_MS)
        return {name: run_object(name) for name in OBJECTS}


@pytest.mark.parametrize("name", list(OBJECTS))
def test_each_object_within_2_percent_on_the_hardware_path(hardware_table, name):
    result, logs, physics, torque_on = hardware_table[name]
    k_true = physics.target.stiffness_n_per_mm
    assert result["true_stiffness_n_per_mm"] == k_true
    assert abs(result["error_percent"]) < 2.0, result
    assert result["deepest_deformation_mm"] > 3.0
    assert not any(torque_on), "torque must end off"


class FaultAt:
    """Physics that injects a fault into the emulator after a number of control ticks."""

    def __init__(self, physics, emulator, tick, inject):
        self.physics, self.emulator, self.tick, self.inject, self.ticks = physics, emulator, tick, inject, 0

    def __call__(self, motors, dt):
        self.physics(motors, dt)
        if self.physics._ticks == self.tick:
            self.inject(self.emulator)


@pytest.mark.parametrize("inject, message", [
    (lambda emu: emu.silence(2), "motor 2"),
    (lambda emu: emu.set_hardware_error(3, 0x20), "motor 3: hardware error: overload"),
    (lambda emu: __import__("threading").Thread(target=emu.vanish).start(), "gone"),
])
def test_persistent_fault_stops_the_run_keeps_the_log_and_switches_torque_off(tmp_path, inject, message):
    from drake_leap.hardware import HardwareFault

    scenario = hardware_scenario(object="orange")
    config = HardwareConfig()
    emulator, physics = emulated_hand(scenario, config)
    emulator.physics = FaultAt(physics, emulator, 60, inject)
    with emulator:
        config.port = emulator.port_path
        with pytest.raises(HardwareFault, match=message) as fault:
            run_on_hand(scenario, config, realtime=False, log_path=tmp_path / "run.csv")
        assert len(str(fault.value).splitlines()) == 1
        answering = [i for i, m in emulator.motors.items() if i not in emulator._silent]
        if "gone" not in message:
            assert not any(emulator.motors[i].torque_enabled for i in answering), "torque must end off"
    log = read_log(tmp_path / "run.csv")
    # stopped within one tick of the fault, with what it had recorded
    assert 59 <= len(log["time_s"]) <= 62


def test_transient_faults_are_retried_within_the_tick():
    scenario = hardware_scenario(object="tomato")
    # A lost reply costs the patient SDK's timeout (2 x 250 ms) before the retry: the motors' bus
    # watchdog must outlast it, as 100 ms outlasts the real SDK's 34 ms.
    config = HardwareConfig(bus_watchdog_ms=2540)
    emulator, physics = emulated_hand(scenario, config)

    def transient(emu):
        emu.drop_next_replies(1)

    emulator.physics = FaultAt(physics, emulator, 40, transient)
    with emulator:
        config.port = emulator.port_path
        result, _, _ = run_on_hand(scenario, config, realtime=False)
    assert abs(result["error_percent"]) < 2.0
    emulator2, physics2 = emulated_hand(scenario, config)
    emulator2.physics = FaultAt(physics2, emulator2, 40, lambda emu: emu.corrupt_next_replies(1))
    with emulator2:
        config.port = emulator2.port_path
        result, _, _ = run_on_hand(scenario, config, realtime=False)
    assert abs(result["error_percent"]) < 2.0


def test_paper_settings_on_the_hardware_path_are_reported():
    """The paper's 5 mm and λ = 0.5 stay available; resolution costs more there (measured ≤ 1.73 %)."""
    result, _, _, torque_on = run_object("sponge_ball", hardware_scenario(depth_mm=5.0, forgetting=0.5))
    assert result["forgetting"] == 0.5 and abs(result["error_percent"]) < 2.5 and not any(torque_on)


def test_kelvin_voigt_damping_survives_the_hardware_path():
    """Behind the emulator the encoders' counts made Δx/h mostly noise and shrank c by 66-87 %; with
    the deformation smoothed for the fits, auto finds Kelvin–Voigt and c within 10 % (measured +4.3 %)."""
    result, _, physics, _ = run_object("mango", hardware_scenario(object_model="kelvin_voigt", estimate_model="auto"))
    fit, truth = result["model_fits"]["kelvin_voigt"], result["true_parameters"]
    assert result["estimate_model"] == "kelvin_voigt"
    assert fit["parameters"]["damping_n_s_per_m"] == pytest.approx(truth["damping_n_s_per_m"], rel=0.10)
    assert fit["quasi_static_stiffness_n_per_mm"] == pytest.approx(physics.target.stiffness_n_per_mm, rel=0.01)


def test_emulate_and_run_commands(tmp_path):
    emulator = subprocess.Popen([*CLI, "emulate", "--object", "lemon", "--lockstep"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        port = emulator.stdout.readline().strip()
        assert port.startswith("/dev/pts/")
        out = subprocess.run([*CLI, "run", "--port", port, "--object", "lemon", "--no-realtime", "--json",
                              "--log", "hand.csv"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        result = json.loads(out.stdout)
        assert result["object"] == "lemon" and abs(result["error_percent"]) < 2.0
        assert result["forgetting"] == 0.95 and result["depth_mm"] == 8.0
        log = read_log(tmp_path / "hand.csv")
        assert np.all(np.isnan(log["true_force_n"]))  # no truth on the hardware path
        # the unknown object: no true stiffness, the estimate all the same; a scenario file keeps
        # the hardware defaults for what it does not set
        (tmp_path / "limits.yaml").write_text("max_force_n: 1.5\n")
        out = subprocess.run([*CLI, "run", "--port", port, "--no-realtime", "--json", "--scenario", "limits.yaml",
                              "--log", "unknown.csv"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        unknown = json.loads(out.stdout)
        assert unknown["true_stiffness_n_per_mm"] is None and unknown["error_percent"] is None
        assert unknown["depth_mm"] == 8.0 and unknown["forgetting"] == 0.95
        assert unknown["estimated_stiffness_n_per_mm"] == pytest.approx(0.079, rel=0.02)
        out = subprocess.run([*CLI, "run", "--port", port, "--no-realtime"],
                             cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        # real gearboxes' stuck friction (the published bound) keeps a press-only estimate wide: it is
        # printed as not converged, never as a sure number
        assert out.stdout.startswith("unknown object: not converged: K ≈ 0.07") and len(out.stdout.splitlines()) == 1
        # the offline tools take a hand's log with no object named
        out = subprocess.run([*CLI, "estimate", "unknown.csv"], cwd=tmp_path, capture_output=True, text=True)
        assert out.returncode == 0, out.stderr
        assert out.stdout.startswith("the estimate: unknown object: not converged: K ≈ 0.07")  # then two diagnostics
    finally:
        emulator.terminate()
        emulator.wait(timeout=10)


@pytest.mark.parametrize("lockstep, duration", [(True, 8.0), (False, 0.3)])
def test_a_run_left_to_decide_is_unpaced_on_the_lock_step_emulator_only(lockstep, duration):
    # What the calibration's runs do (realtime=None): both emulators are on a pty, only the lock-step one
    # tells its rate; in real time an unpaced host would outrun the physics
    from drake_leap.emulator.hand import make_emulated_hand
    from drake_leap.hardware import DynamixelBus

    scenario = replace(hardware_scenario(), object="lemon", duration_s=duration, hold_s=0.1, depth_mm=2.0)
    config = HardwareConfig(max_lateness_periods=2.0)
    emulator, _, _ = make_emulated_hand(scenario, config, lockstep)
    with emulator:
        config.port = emulator.port_path
        with DynamixelBus(config, rate_hz=scenario.rate_hz) as bus:
            assert bus.lock_step_rate_hz == (scenario.rate_hz if lockstep else None) and bus.paced is not lockstep
        if not lockstep:  # asked to run unpaced against physics that follows the wall clock: refused
            with pytest.raises(ValueError, match=f"the emulator on {config.port} runs in real time"):
                run_on_hand(scenario, config, realtime=False)
        start = time.perf_counter()
        try:
            summary, logs, _ = run_on_hand(scenario, config, realtime=None)
        except RunStopped as e:  # a loaded machine can make a paced run late, or its finger overshoot
            assert not lockstep, e
            summary, logs = e.summary, e.logs
        wall, reached = time.perf_counter() - start, logs["time"][-1]
    # the run says which it was; paced, it never runs ahead of the wall clock (unpaced, how much faster
    # it is depends on the machine, not on the behaviour)
    assert summary["paced"] is not lockstep
    assert lockstep or wall >= reached, (wall, reached)


def test_the_readmes_realistic_hand_recipe_calibrates_through_the_bus_and_runs(tmp_path):
    # The lock-step emulator ticks at the client's rate; calibrate --port presses with the loop a
    # calibrated run takes (the real-motor one), and the hand time counts the presses as run.
    # Over 2,000 transfers each way: the most retries, for a loaded machine's stalls of the emulator.
    (tmp_path / "patient.yaml").write_text("retries: 10\n")
    emulator = subprocess.Popen([*CLI, "emulate", "--hand", "realistic", "--seed", "3", "--lockstep", "--free-space",
                                 "--then-reference", "0.05"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        port = emulator.stdout.readline().strip()
        out = subprocess.run([*CLI, "calibrate", "--port", port, "--reference-stiffness", "0.05", "-o", "cal.yaml",
                              "--config", "patient.yaml"],
                             cwd=tmp_path, capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
        assert out.returncode == 0, out.stderr
    finally:
        emulator.terminate()
        emulator.wait(timeout=10)
    from drake_leap.calibration.sweeps import SweepSettings
    from drake_leap.scenario import hardware_scenario

    press = replace(as_calibrated(hardware_scenario()), protocol="press_release")  # a calibrated run's, 2 cycles
    assert f"{SweepSettings().duration + 2 * press.end_time:.1f} s of hand time" in out.stdout, out.stdout
    emulator = subprocess.Popen([*CLI, "emulate", "--hand", "realistic", "--seed", "3", "--lockstep", "--object", "mango"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        port = emulator.stdout.readline().strip()
        out = subprocess.run([*CLI, "run", "--port", port, "--object", "mango", "--no-realtime", "--json",
                              "--calibration", "cal.yaml", "--config", "patient.yaml"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
    finally:
        emulator.terminate()
        emulator.wait(timeout=10)
    result = json.loads(out.stdout)
    low, high = result["stiffness_interval_n_per_mm"]
    assert result["protocol"] == "press_release" and low <= result["true_stiffness_n_per_mm"] <= high
    assert (result["rate_hz"], result["duration_s"]) == (REAL_MOTOR_LOOP["rate_hz"], REAL_MOTOR_PRESS["duration_s"])


@pytest.mark.parametrize("args, message", [
    (["run", "--port", "/dev/no-such-port", "--no-realtime"], "/dev/no-such-port"),
    (["run", "--config", "missing.yaml"], "missing.yaml"),
    (["run", "--port", "/dev/null"], "/dev/null"),
    (["run", "--port", "/dev/ttyUSB0", "--no-realtime"], "unpaced run is for the lock-step emulator"),
])
def test_run_bad_port_or_config_is_one_line(tmp_path, args, message):
    out = subprocess.run([*CLI, *args], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode != 0 and len(out.stderr.splitlines()) == 1, out.stderr
    assert message in out.stderr and "Traceback" not in out.stderr


def test_replay_of_a_hardware_log_reproduces_the_online_estimate(tmp_path):
    """Rows of a hardware log mean what they mean in simulation (the readings shifted back a tick),
    so the offline replay meets the online estimate exactly here too."""
    from drake_leap.analysis.offline import estimate

    scenario = hardware_scenario(object="mango")
    config = HardwareConfig()
    emulator, _ = emulated_hand(scenario, config)
    with emulator:
        config.port = emulator.port_path
        online, _, _ = run_on_hand(scenario, config, realtime=False, log_path=tmp_path / "hand.csv")
    result, _ = estimate(read_log(tmp_path / "hand.csv"))
    assert result["max_relative_difference_from_logged"] < 1e-9
    assert result["estimated_stiffness_n_per_mm"] == pytest.approx(online["estimated_stiffness_n_per_mm"], rel=1e-9)
    # re-studied through a calibration made later, the press stays a press (a calibration alone would
    # make the scenario press and release, and the replay a cycle estimate of a press)
    from drake_leap.calibration.routine import calibrate
    from drake_leap.calibration.sweeps import SweepSettings
    from drake_leap.calibration.file import save_calibration
    from drake_leap.scenario import real_motor_scenario

    save_calibration(calibrate(real_motor_scenario(seed=2, object=None, duration_s=1.0, hold_s=0.2, cycles=1),
                               settings=SweepSettings(duration=8.0))[0], tmp_path / "cal.yaml")
    press, _ = estimate(read_log(tmp_path / "hand.csv"), calibration=str(tmp_path / "cal.yaml"))
    assert press["estimator"] == "rls" and press["max_relative_difference_from_logged"] > 1e-6  # re-estimated


@pytest.mark.parametrize("limits, message", [
    # the press force at the limit itself, so that the governor's hold does not keep the force below it
    ({"max_force_n": 0.3, "press_force_n": 0.3}, "observed force .* beyond the limit of 0.3 N"),
    ({"max_deformation_mm": 2.0}, r"deformation 2\.\d\d mm is beyond the limit of 2 mm"),
])
def test_safety_limits_stop_the_run_with_torque_off(limits, message):
    from drake_leap.trials import SafetyStop

    scenario = hardware_scenario(object="potato", **limits)
    config = HardwareConfig()
    emulator, physics = emulated_hand(scenario, config)
    with emulator:
        config.port = emulator.port_path
        with pytest.raises(SafetyStop, match=message) as stop:
            run_on_hand(scenario, config, realtime=False)
        assert stop.value.summary["status"] == "stopped" and re.match(message, stop.value.summary["stop_reason"])
        assert not any(m.torque_enabled for m in emulator.motors.values())
    if "max_deformation_mm" in limits:
        # Checked on each reading before the tick's command: at most a tick of travel (0.06 mm at the
        # peak speed) and the encoders' resolution at the tip (~0.1 mm) beyond the limit.
        assert physics.true_deformation() < 2.0e-3 + 0.06e-3 + 0.1e-3


def test_sweeps_a_bus_cannot_keep_at_their_rate_stop_saying_how_to_lower_it(monkeypatch):
    """Paced (the emulator in real time, as a hand), a bus 20 ms slow a read cannot keep the sweeps'
    250 Hz: the calibration stops as late in one line naming --sweeps-rate, every motor torque-off."""
    import time

    from drake_leap.calibration.sweeps import SweepSettings, sweeps_on_hand
    from drake_leap.hardware import DynamixelBus, LateLoop

    scenario, config = hardware_scenario(object="mango"), HardwareConfig()
    step = scenario.plant_time_step_s
    physics = FingerPhysics(scenario, config, step, free_space=True)
    emulator = MotorChainEmulator(list(config.pressing_ids) + list(config.held_ids), physics=physics,
                                  lockstep=False, period=step)
    physics.initialize(emulator.motors)
    read = DynamixelBus.read_state

    def slow(bus):
        time.sleep(0.02)
        return read(bus)

    monkeypatch.setattr(DynamixelBus, "read_state", slow)
    with emulator:
        config.port = emulator.port_path
        with pytest.raises(LateLoop, match=r"^the control loop is late: .*; the sweeps run at 250 Hz: give calibrate "
                                           r"--sweeps-rate a rate this bus keeps$"):
            sweeps_on_hand(scenario, config, SweepSettings(duration=8.0))
        assert not any(m.torque_enabled for m in emulator.motors.values())


def test_a_client_at_another_rate_sets_it_even_after_one_killed_with_torque_on():
    """A client killed mid-run leaves the lock-step emulator's torque on: the next one, at another rate,
    switches it off and sets its rate (the emulator takes one only between runs)."""
    from drake_leap.hardware import DynamixelBus

    scenario, config = hardware_scenario(object="mango"), HardwareConfig()
    emulator, physics = emulated_hand(scenario, config)
    with emulator:
        config.port = emulator.port_path
        emulator.motors[config.pressing_ids[0]].torque_enabled = True
        with DynamixelBus(config, rate_hz=250.0) as bus:
            assert bus.lock_step_rate_hz == 250.0 and not bus.paced
        assert emulator.period == pytest.approx(0.004) and physics.period == pytest.approx(0.004)


def test_the_summary_of_a_late_run_counts_the_ticks_the_stop_counted_and_the_ticks_intervals():
    """A bus that stalls (a busy computer, a slow USB adapter) for longer than the motors may hold a
    command stops a paced run as late; its summary reports the longest command held (beyond the limit
    the stop named), the late ticks and the mean and worst tick interval.
    Against the lock-step emulator, so that the finger's physics waits for the stalled host (in real
    time it would press on under the held command, and a loaded machine could meet a safety limit first)."""
    from drake_leap.emulator.hand import make_emulated_hand
    from drake_leap.hardware import DynamixelBus

    class StallingBus(DynamixelBus):
        reads = 0

        def read_state(self):
            StallingBus.reads += 1
            if StallingBus.reads > 15:
                time.sleep(0.06)  # three periods at 50 Hz, every tick from here on
            return super().read_state()

    scenario = replace(hardware_scenario(), object="lemon", duration_s=2.0, hold_s=0.1, depth_mm=2.0)
    config = HardwareConfig(max_command_age_ms=50.0)
    emulator, _, _ = make_emulated_hand(scenario, config, lockstep=True)  # paced, but the physics waits for the host
    with emulator:
        config.port = emulator.port_path
        with pytest.raises(RunStopped, match=r"the motors held a command \d+ ms, more than max_command_age_ms 50") as stop:
            run_on_hand(scenario, config, realtime=True, bus_class=StallingBus)
    summary = stop.value.summary
    named = float(re.search(r"held a command (\d+) ms", str(stop.value)).group(1))
    assert summary["max_command_age_ms"] > 50.0 and abs(summary["max_command_age_ms"] - named) <= 1.0  # the stop's own figure
    assert 15.0 < summary["mean_tick_interval_ms"] <= summary["worst_tick_interval_ms"]


def test_a_new_rate_after_a_run_is_built_before_the_rate_write_is_answered():
    """The emulator rebuilds its physics for a new rate while the client waits on that write's reply,
    never in the next run's first tick, whose reads would time out (their late replies were once
    taken for the next read's, a false hardware error)."""
    from drake_leap.hardware import DynamixelBus

    scenario = replace(hardware_scenario(), object="lemon", duration_s=0.3, hold_s=0.0, depth_mm=1.0)
    config = HardwareConfig()
    emulator, physics = emulated_hand(scenario, config)
    with emulator:
        config.port = emulator.port_path
        run_on_hand(scenario, config, realtime=False)
        assert physics.run_ticks > 0
        with DynamixelBus(config, rate_hz=250.0) as bus:
            assert bus.lock_step_rate_hz == 250.0
            assert physics.period == pytest.approx(0.004)  # built already: no tick has come yet


def test_the_sustained_rate_check_names_the_rate_the_loop_kept():
    """The rule itself, on measured intervals: a stall is not a rate (one long tick among short ones
    passes), 25 ticks at 1.6 periods in the median are, and an unpaced run is never checked."""
    from drake_leap.hardware import DynamixelBus, HardwareFinger, LateLoop

    def finger(paced=True):
        return HardwareFinger(DynamixelBus(HardwareConfig()), 0.02, max_command_age_s=0.06 if paced else None)

    stalled = finger()
    for interval in [0.02] * 24 + [0.5]:
        stalled._check_rate(interval, 1.0)
    slow = finger()
    for interval in [0.032] * 24:
        slow._check_rate(interval, 1.0)
    with pytest.raises(LateLoop, match=r"took 32 ms in the median, 1.6 periods .* keep 31 Hz, not 50; lower --rate$"):
        slow._check_rate(0.032, 1.0)
    unpaced = finger(paced=False)
    for interval in [0.1] * 30:
        unpaced._check_rate(interval, 1.0)


def test_the_real_time_bench_tells_each_pairs_outcome_by_the_hands_bar():
    from drake_leap.benchmarks.realtime import WITHIN_PERCENT, outcome, realtime_text, truth_inside

    rows = [{"stopped": None, "error_percent": 2.5}, {"stopped": None, "error_percent": -1.9},
            {"stopped": "drake-leap: error: port /dev/pts/3: a read takes 16.4 ms, 82 % of the 20 ms control period", "error_percent": None},
            {"stopped": "drake-leap: error: the control loop is late: the motors held a command 61 ms", "error_percent": None},
            {"stopped": "drake-leap: error: deformation 10.4 mm is beyond the limit of 10 mm", "error_percent": None},
            {"stopped": "drake-leap: error: no reply (persistent)", "error_percent": None}]
    assert [outcome(r, WITHIN_PERCENT["ideal"]) for r in rows] == [
        "beyond", "within", "refused_at_start_up", "late", "safety_limit", "other"]
    assert outcome(rows[0], WITHIN_PERCENT["realistic"]) == "within"  # 3 % on the realistic hand
    text = realtime_text({"pairs": 6, "hand": "realistic", "within_percent": 3.0, "busy_loops": 4, "usb_latency_ms": 4.0,
                          "usb_jitter_ms": 2.0, "counts": {"within": 5, "beyond": 1, "refused_at_start_up": 0}, "truth_inside": [4, 6]})
    assert text == ("6 real-time emulate + run pairs, the realistic hand, 4 busy loops beside them, replies 4 ms late "
                    "(+ up to 2 ms): 5 within 3 %, 1 beyond 3 %, 0 refused at start up; the truth inside the 95 % "
                    "interval in 4 of the 6 that completed")
    truth = {"true_stiffness_n_per_mm": 0.034}
    assert truth_inside(truth | {"stiffness_interval_n_per_mm": [0.030, 0.040]})
    assert not truth_inside(truth | {"stiffness_interval_n_per_mm": [0.035, 0.040]})
    assert truth_inside(truth | {"stiffness_interval_n_per_mm": [0.020, None]})  # stiffer than measurable's bound
    assert truth_inside(truth | {"stiffness_interval_n_per_mm": [None, None]}) is None  # no estimate
    assert truth_inside({"stiffness_interval_n_per_mm": [0.030, 0.040], "true_stiffness_n_per_mm": None}) is None
