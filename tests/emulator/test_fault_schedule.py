"""Scheduled faults of ``drake-leap emulate --fault``, and the emulator's rate told to and by the client:
parsing, the schedule's timing, and both end to end through the command line."""

import subprocess

import pytest

from conftest import CLI
from drake_leap import cli
from drake_leap.emulator.control_table import ADDR_EMULATOR_RATE, HW_ERROR_OVERLOAD, MotorState
from drake_leap.emulator.fault_schedule import Fault, FaultSchedule, parse_fault
from drake_leap.emulator.protocol import ERR_ACCESS, ERR_DATA_RANGE
from drake_leap.runlog import read_log


@pytest.mark.parametrize("text, fault", [
    ("drop@0.5", Fault("drop", 0.5, 1)),
    ("drop:4@1", Fault("drop", 1.0, 4)),
    ("corrupt:2@0", Fault("corrupt", 0.0, 2)),
    ("silent:3@2.5", Fault("silent", 2.5, 3)),
    ("overload:0@1", Fault("overload", 1.0, 0)),
    ("vanish@3", Fault("vanish", 3.0)),
])
def test_faults_parse_as_written(text, fault):
    assert parse_fault(text) == fault and str(fault) == text.replace("drop@", "drop:1@")


@pytest.mark.parametrize("text, message", [
    ("boom@1", "unknown kind 'boom'"),
    ("drop:3", "give its time, as drop:N@SECONDS"),
    ("overload@1", "give the motor, as overload:ID@1"),
    ("drop:0@1", "N must be at least 1"),
    ("silent:x@1", "ID 'x' is not a whole number"),
    ("vanish:2@1", "vanish takes no argument"),
    ("vanish@-1", "the time must be zero or positive"),
    ("vanish@nan", "the time must be zero or positive"),
    ("vanish@soon", "the time 'soon' is not a number of seconds"),
])
def test_bad_faults_are_refused_by_name(text, message):
    with pytest.raises(ValueError, match="^fault '.*': " + message.replace("(", r"\(").replace(")", r"\)")):
        parse_fault(text)


class FakePhysics:
    """Counts the ticks of a run, as FingerPhysics does (0 until the run begins)."""

    def __init__(self, start_after):
        self.calls, self.start_after, self.run_ticks = 0, start_after, 0

    def __call__(self, motors, dt):
        self.calls += 1
        if self.calls > self.start_after:
            self.run_ticks += 1


class FakeEmulator:
    def __init__(self):
        self.events = []

    def drop_next_replies(self, n):
        self.events.append(("drop", n))

    def corrupt_next_replies(self, n):
        self.events.append(("corrupt", n))

    def silence(self, motor):
        self.events.append(("silent", motor))

    def set_hardware_error(self, motor, bits):
        self.events.append(("overload", motor, bits))


def test_each_fault_fires_once_when_the_run_reaches_its_time():
    physics, emulator = FakePhysics(start_after=10), FakeEmulator()
    faults = [parse_fault(t) for t in ("overload:2@0.1", "drop:3@0", "vanish@0.2", "silent:1@0.1")]
    schedule = FaultSchedule(physics, faults, emulator)
    fired_at = {}
    for tick in range(40):
        before = len(emulator.events)
        schedule({}, 0.02)
        for event in emulator.events[before:]:
            fired_at[event[0]] = physics.run_ticks
        if schedule.vanish_requested.is_set() and "vanish" not in fired_at:
            fired_at["vanish"] = physics.run_ticks
    # Nothing before the run begins; then each at its time (ticks of 20 ms), once.
    assert fired_at == {"drop": 1, "overload": 5, "silent": 5, "vanish": 10}
    assert emulator.events == [("drop", 3), ("overload", 2, HW_ERROR_OVERLOAD), ("silent", 1)]


def test_the_lockstep_emulator_tells_its_rate_in_a_spare_item():
    from drake_leap.emulator.hand import make_emulated_hand
    from drake_leap.hardware import HardwareConfig
    from drake_leap.scenario import Scenario

    scenario = Scenario(object="lemon", rate_hz=250.0)
    emulator, _, _ = make_emulated_hand(scenario, HardwareConfig(), lockstep=True)
    assert {m.get(ADDR_EMULATOR_RATE, 4) for m in emulator.motors.values()} == {250_000}
    error, data = emulator.motors[1].read(ADDR_EMULATOR_RATE, 4)
    assert error == 0 and int.from_bytes(data, "little") == 250_000
    assert emulator.motors[1].write(ADDR_EMULATOR_RATE, (1).to_bytes(4, "little")) != 0  # read-only
    # The chain takes a client's rate between runs, refuses it during one or out of range.
    assert emulator.take_rate(100_000) == 0 and emulator.period == 0.01
    assert {m.get(ADDR_EMULATOR_RATE, 4) for m in emulator.motors.values()} == {100_000}
    assert emulator.take_rate(0) == ERR_DATA_RANGE and emulator.take_rate(2_000_000) == ERR_DATA_RANGE
    emulator.motors[12].torque_enabled = True
    assert emulator.take_rate(50_000) == ERR_ACCESS and emulator.period == 0.01
    # In real time the physics follows the wall clock at the plant step: any client rate will do.
    emulator, _, _ = make_emulated_hand(scenario, HardwareConfig(), lockstep=False)
    assert {m.get(ADDR_EMULATOR_RATE, 4) for m in emulator.motors.values()} == {0}
    assert MotorState(1).get(ADDR_EMULATOR_RATE, 4) == 0  # as a real motor reads its reserved bytes


@pytest.mark.usefixtures("patient_sdk")
def test_run_sets_its_rate_on_the_lockstep_emulator_and_meets_the_scheduled_fault(tmp_path, monkeypatch, capsys):
    """``emulate --fault overload:2@0.5`` at 50 Hz: ``run --rate 2000`` is refused at start-up with one
    line naming both rates; ``run --rate 100`` sets the emulator's and stops at the overload 0.5 s into
    the run, naming the motor, its log at 100 Hz."""
    emulator = subprocess.Popen([*CLI, "emulate", "--object", "lemon", "--lockstep", "--fault", "overload:2@0.5"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    monkeypatch.chdir(tmp_path)
    try:
        port = emulator.stdout.readline().strip()
        assert port.startswith("/dev/pts/")
        status = cli.main(["run", "--port", port, "--rate", "2000", "--duration", "1", "--no-realtime"])
        err = capsys.readouterr().err
        assert status == 1 and err == (f"drake-leap: error: the emulator on {port} ticks at 50 Hz and did not take 2000 Hz "
                                       "(it takes 1 to 1000 Hz): motor 1: writing 2000000 to the emulator's rate (mHz) (56) "
                                       "refused: data range error\n"), err
        status = cli.main(["run", "--port", port, "--rate", "100", "--no-realtime", "--log", "hand.csv"])
        out, err = capsys.readouterr()
        assert status == 1 and "motor 2" in err and "overload" in err and len(err.splitlines()) == 1, err
    finally:
        emulator.terminate()
        emulator.wait(timeout=10)
    assert "fault overload:2@0.5" in emulator.stderr.read()
    times = read_log(tmp_path / "hand.csv")["time_s"]
    assert times[1] - times[0] == pytest.approx(0.01) and 0.45 <= times[-1] <= 0.6


def test_a_vanishing_port_ends_the_emulator(tmp_path):
    emulator = subprocess.Popen([*CLI, "emulate", "--object", "lemon", "--lockstep", "--fault", "vanish@0.2"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        port = emulator.stdout.readline().strip()
        run = subprocess.run([*CLI, "run", "--port", port, "--no-realtime"], cwd=tmp_path, capture_output=True,
                             text=True, timeout=120)
        assert run.returncode == 1 and f"port {port}" in run.stderr and len(run.stderr.splitlines()) == 1, run.stderr
        assert emulator.wait(timeout=20) == 0
        assert emulator.stderr.read().splitlines()[-1] == "the port vanished (the fault injected): the emulator ends"
    finally:
        if emulator.poll() is None:
            emulator.terminate()
            emulator.wait(timeout=10)
