"""Ending on a signal as on Ctrl-C: SIGTERM (``kill``, ``timeout``, ``systemctl stop``, a container
stop) and SIGHUP (a closed terminal) raise ``Terminated`` in the main thread, so that every ``with``
and ``finally`` on the way out runs: torque off on the motors, the log's last rows written.

By default Python dies on SIGTERM and SIGHUP at once, leaving motors holding their last command.
A second signal while stopping is ignored, so that it cannot cut the clean-up short (a process
that hangs there can still be killed; the motors' bus watchdog then stops them).
"""

import contextlib
import signal
import threading

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Terminated(KeyboardInterrupt):
    """The process was asked to stop by a signal (handled like Ctrl-C, which is SIGINT)."""

    def __init__(self, signum):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)

    @property
    def exit_status(self):
        """128 + the signal number, as a shell reports a process ended by it."""
        return 128 + self.signum


@contextlib.contextmanager
def stop_on_signals():
    """Within the block, SIGINT, SIGTERM and SIGHUP raise ``Terminated`` once (in the main thread; in
    another thread, where Python allows no handlers, the block runs as it is)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    stopping = False

    def handler(signum, _frame):
        nonlocal stopping
        if stopping:
            return  # already on the way out: let the clean-up finish
        stopping = True
        raise Terminated(signum)

    previous = {s: signal.signal(s, handler) for s in SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
