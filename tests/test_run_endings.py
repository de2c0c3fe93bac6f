"""Every way a run on the emulated hand can end leaves it safe: a signal ends `run` with torque off on
every configured motor and the log kept; SIGKILL leaves the log streamed so far, and the motors stop
driving by themselves within their watchdog time; a second `run` on the port is refused; and the
emulator survives absurd bytes before a normal run.

The signal tests run `run` against the lock-step emulator, whose physics moves one control period
per command (unpaced, and once paced with some lateness allowed): paced against the real-time one,
a machine that stalls either process for a few hundred ms ends the run before the signal comes,
rightly (the physics runs on one held command into the deformation guard, or the loop falls late).
The SIGKILL test needs the real-time emulator (its clock runs the motors' watchdogs), so it signals
after half a second of rows, not two."""

import signal
import subprocess
import time
from contextlib import contextmanager

import dynamixel_sdk as dxl
import pytest

from conftest import CLI, flood
from drake_leap.emulator import MotorChainEmulator
from drake_leap.emulator.hand import FingerPhysics
from drake_leap.emulator.protocol import INST_FAST_SYNC_READ, build_packet
from drake_leap.hardware import HardwareConfig
from drake_leap.hardware.units import ADDR_BUS_WATCHDOG, ADDR_PRESENT_CURRENT, ADDR_TORQUE_ENABLE
from drake_leap.runlog import read_log
from drake_leap.scenario import hardware_scenario
from drake_leap.trials import run_on_hand

PRESSING, HELD = [1, 2, 3], [0, 12, 13, 14, 15]
pytestmark = pytest.mark.usefixtures("patient_sdk")


@contextmanager
def emulated_hand(*options):
    proc = subprocess.Popen([*CLI, "emulate", "--object", "tomato", *options], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        port = proc.stdout.readline().strip()
        assert port.startswith("/dev/pts/"), proc.stderr.read()
        yield port
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def registers(port, address, size, ids):
    """What the emulated motors hold at ``address``, read as a new client would."""
    handler, packet = dxl.PortHandler(port), dxl.PacketHandler(2.0)
    assert handler.openPort()
    read = {1: packet.read1ByteTxRx, 2: packet.read2ByteTxRx}[size]
    try:
        return {i: read(handler, i, address)[0] for i in ids}
    finally:
        handler.closePort()


def most_patient(tmp_path, retries=False):
    """``--config`` options for the most lateness a config allows (2 periods; a command held as long as
    the watchdog), and with ``retries`` the most retries: a machine's stall of a few ticks must not end
    a run before the test is done with it."""
    (tmp_path / "patient.yaml").write_text("max_lateness_periods: 2.0\nmax_command_age_ms: 100.0\n"
                                           + ("retries: 10\n" if retries else ""))
    return "--config", "patient.yaml"


def start_run(port, tmp_path, rows=100, options=()):
    """`run` on the emulated hand (with ``options``), once its log holds ``rows`` rows."""
    proc = subprocess.Popen([*CLI, "run", "--port", port, "--object", "tomato", "--log", "hand.csv", *options],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    log = tmp_path / "hand.csv"
    while not (log.exists() and len(log.read_text().splitlines()) - 3 >= rows):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    return proc


def ends_on_signal(port, tmp_path, signum, options, rate_hz=50):
    """`run` with ``options`` at ``rate_hz``, signalled after 2 s of rows: exit 128+N with one line,
    torque off on every configured motor, and a log row for every tick run."""
    rows = round(2 * rate_hz)
    proc = start_run(port, tmp_path, rows=rows, options=options)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signum, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert registers(port, ADDR_TORQUE_ENABLE, 1, PRESSING + HELD) == {i: 0 for i in PRESSING + HELD}
    log = read_log(tmp_path / "hand.csv")
    ticks_run = round(log["time_s"][-1] * rate_hz) + 1  # every tick up to the stop is a row
    assert len(log["time_s"]) == ticks_run and ticks_run >= rows


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_signal_ends_a_run_with_torque_off_and_the_log_kept(tmp_path, signum):
    with emulated_hand("--lockstep") as port:  # a 30 s press, unpaced: a few seconds of wall time
        ends_on_signal(port, tmp_path, signum, ("--no-realtime", "--duration", "30"))


def test_a_signal_ends_a_paced_run_as_well(tmp_path):
    # Paced at wall-clock speed as on a hand. At 50 Hz a CI machine's 60 ms stall once ended the run
    # as late (rightly) before the signal came: at 20 Hz, with 2 periods' lateness (the most a config
    # takes), only a stall of some 300 ms does. The gains are the slower loop's stable ones.
    with emulated_hand("--lockstep") as port:  # the emulator takes the run's 20 Hz
        ends_on_signal(port, tmp_path, signal.SIGINT,
                       (*most_patient(tmp_path), "--rate", "20", "--kp", "600", "--kd", "30"), rate_hz=20)


def test_after_sigkill_the_motors_stop_by_themselves_and_the_log_is_kept(tmp_path):
    with emulated_hand() as port:
        seen = 25  # rows in the log before the kill (half a second)
        proc = start_run(port, tmp_path, rows=seen, options=most_patient(tmp_path))
        proc.kill()
        killed = time.monotonic()
        proc.communicate(timeout=30)
        time.sleep(max(0.0, killed + 0.15 - time.monotonic()))  # the 100 ms watchdog, and a tick
        watchdogs = registers(port, ADDR_BUS_WATCHDOG, 1, PRESSING + HELD)
        assert watchdogs == {i: 0xFF for i in PRESSING + HELD}  # -1: tripped, the motors stopped
        assert registers(port, ADDR_PRESENT_CURRENT, 2, PRESSING) == {i: 0 for i in PRESSING}
        # the log streams at most 0.1 s behind: every row seen before the kill is still there
        assert len(read_log(tmp_path / "hand.csv")["time_s"]) >= seen


def test_a_second_run_on_the_port_is_refused(tmp_path):
    # The first run must still hold the port when the second tries it, whatever the machine's load:
    # unpaced against the lock-step emulator it cannot be late (paced, even the most patient config
    # stopped as late beside two busy loops per core), and a long press keeps it going until stopped.
    with emulated_hand("--lockstep") as port:
        proc = start_run(port, tmp_path, rows=10, options=(*most_patient(tmp_path, retries=True), "--no-realtime",
                                                           "--duration", "600", "--hold", "0"))
        try:
            out = subprocess.run([*CLI, "run", "--port", port], cwd=tmp_path, capture_output=True, text=True,
                                 timeout=60)
            assert out.returncode == 1 and out.stderr.strip() == f"drake-leap: error: port {port}: in use by another process (locked)"
            assert proc.poll() is None  # the first goes on
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.communicate(timeout=30)


def test_after_absurd_bytes_a_normal_run_succeeds():
    scenario, config = hardware_scenario(object="orange"), HardwareConfig()
    physics = FingerPhysics(scenario, config, scenario.period)
    emulator = MotorChainEmulator(config.all_ids, physics=physics, lockstep=True, period=scenario.period)
    physics.initialize(emulator.motors)
    with emulator:
        port = dxl.PortHandler(emulator.port_path)
        assert port.openPort()
        flood(port, seed=2, first=build_packet(0xFE, INST_FAST_SYNC_READ, bytes([0, 0, 0xFF, 0xFF, 1, 2, 3])))
        time.sleep(0.5)  # the stream's last incomplete packet goes stale
        port.closePort()
        config.port = emulator.port_path
        result, _, _ = run_on_hand(scenario, config, realtime=False)
    assert emulator.failure() is None and abs(result["error_percent"]) < 2.0
