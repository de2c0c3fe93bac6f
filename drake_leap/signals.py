"""Ending on a signal as on Ctrl-C: SIGTERM (``kill``, ``timeout``, ``systemctl stop``, a container
stop) and SIGHUP (a closed terminal) raise ``Terminated`` in the main thread, so that every ``with``
and ``finally`` on the way out runs: torque off on the motors, the log's last rows written.

By default Python dies on SIGTERM and SIGHUP at once, leaving motors holding their last command.
A second signal while stopping is ignored, so that it cannot cut the clean-up short (a process
that hangs there can still be killed; the motors' bus watchdog then stops them).

The handler raises where the main thread happens to be, which may be inside a C++ binding converting
its arguments: pybind11 then reports a TypeError ("incompatible function arguments") and the
``Terminated`` is lost. Whatever leaves the block after a signal is therefore the signal's ending.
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
    received = []

    def handler(signum, _frame):
        if received:
            return  # already on the way out: let the clean-up finish
        received.append(signum)
        raise Terminated(signum)

    previous = {s: signal.signal(s, handler) for s in SIGNALS}
    try:
        yield
    except Terminated:
        raise
    except Exception as error:
        if received:  # the signal's exception, lost inside a binding (module docstring)
            raise Terminated(received[0]) from error
        raise
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
