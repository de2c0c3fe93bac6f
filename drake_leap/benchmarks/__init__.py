"""What ``drake-leap bench`` measures: the cost of trials against the bare plant and per tick, the
hardware loop and real-time pairs (``cost``); the emulated pipeline against the simulated (``parity``)."""
