"""Every ending a process lives through keeps what the run recorded: SIGINT, SIGTERM and SIGHUP end
a command with exit 128+N and one line; the log streams as the run goes, so even SIGKILL keeps it;
a log that cannot be written stops the run with one line naming it, after the summary."""

import json
import os
import resource
import signal
import subprocess
import time

import pytest

from conftest import CLI
from drake_leap.runlog import read_log
from drake_leap.signals import Terminated, stop_on_signals

LONG = ["simulate", "--object", "mango", "--duration", "1000", "--hold", "0", "--log", "run.csv"]


def start(tmp_path, args=LONG, **kwargs):
    proc = subprocess.Popen([*CLI, *args], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kwargs)
    deadline = time.monotonic() + 120
    while rows(tmp_path / "run.csv") < 50:  # rows arrive while the run goes
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.05)
    return proc


def rows(path):
    return max(0, len(path.read_text().splitlines()) - 3) if path.exists() else 0


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_signal_ends_the_run_with_its_log(tmp_path, signum):
    proc = start(tmp_path)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signum, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert err.strip() == ("drake-leap: interrupted" if signum == signal.SIGINT
                           else f"drake-leap: terminated by {signal.Signals(signum).name}")
    log = read_log(tmp_path / "run.csv")
    assert 0 < log["time_s"][-1] < 1000 and len(log["time_s"]) >= 50


def test_sigkill_keeps_the_rows_already_streamed(tmp_path):
    proc = start(tmp_path)
    time.sleep(0.5)
    proc.kill()
    proc.communicate(timeout=60)
    log = read_log(tmp_path / "run.csv")  # whole lines only: the file reads back
    assert len(log["time_s"]) >= 50


def _small_files():
    """In the child: files may not grow past 400 kB, about 15 s of rows (and the kernel's SIGXFSZ is an
    ordinary error). The log is written in batches of 0.1 s of wall time and a batch that does not fit
    is cut back to whole batches, so the limit must hold more than one: 40 kB (1.5 s of rows) left none
    once a trial ran faster than 15x real time."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (400_000, 400_000))


def test_a_log_that_cannot_be_written_stops_the_run_after_the_summary(tmp_path):
    out = subprocess.run([*CLI, *LONG, "--json"], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                         preexec_fn=_small_files)
    assert out.returncode == 1, out.stderr
    assert out.stderr.strip() == "drake-leap: stopped: log run.csv: File too large"
    summary = json.loads(out.stdout)
    assert summary["object"] == "mango" and summary["deepest_deformation_mm"] >= 0
    assert read_log(tmp_path / "run.csv")["time_s"][-1] < 1000


def test_a_signal_lost_inside_a_binding_still_ends_as_the_signal():
    """The handler raises wherever the main thread is; inside a C++ binding converting its arguments
    pybind11 replaces that with a TypeError (seen once in CI, a SIGHUP into `simulate`: 'SetFromVector():
    incompatible function arguments', exit 1). What leaves the block after a signal ends as the signal."""
    with pytest.raises(Terminated) as ended:
        with stop_on_signals():
            try:
                os.kill(os.getpid(), signal.SIGHUP)
                time.sleep(5)  # the handler raises here, at once
            except Terminated:
                raise TypeError("SetFromVector(): incompatible function arguments")  # what the binding says
    assert ended.value.signum == signal.SIGHUP and ended.value.exit_status == 129
    with pytest.raises(TypeError):  # without a signal an error stays itself
        with stop_on_signals():
            raise TypeError("a bug")
