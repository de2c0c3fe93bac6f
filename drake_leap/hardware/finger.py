"""The hardware finger block: ``HardwareFinger``, a LeafSystem with exactly the simulated finger's
contract ports (the hardware half of the swap contract, docs/architecture.md)::

    @system
    name: hardware_finger
    input_ports:
    - actuation
    output_ports:
    - state
    - torque_measured
    - lateness (not in the contract: how late each tick ran against the wall clock)

Each control tick it reads the sensors (unrestricted update) and then writes the controller's command
computed from them (discrete update at the same time), through a ``DynamixelBus`` the caller owns.
"""

import math
import time

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_leap.hardware.bus import DynamixelBus


class LateLoop(RuntimeError):
    """A real-time run whose ticks fell behind the wall clock for several ticks in a row."""


class HardwareFinger(LeafSystem):
    """The hardware finger block: exactly the simulated finger's contract ports.

    Ports:
        actuation (input): joint torques of the three flexion joints, N·m (3).
        state (output): [q, v], rad and rad/s, model convention (6).
        torque_measured (output): present current × torque constant, N·m (3).
        lateness (output): how far behind its deadline (start + simulated time) the tick's reading
            ran, s (1); negative when ahead, as in an unpaced run.

    Each tick (``period``, offset 0) a periodic unrestricted update reads the sensors into the state;
    then a periodic discrete update at the same time (Drake runs unrestricted updates before discrete
    ones) evaluates ``actuation``, i.e. the controller's command from the state just read, and writes
    it, keeping the mA written in a discrete state. Outputs are state output ports (no direct
    feedthrough, no algebraic loop). An initialization event reads once, so outputs are valid at t=0.

    The block never opens or closes the bus: the caller's ``with DynamixelBus(...)`` does, so torque
    goes off whatever stops the run. A ``HardwareFault`` raised in an update propagates out of
    ``Simulator.AdvanceTo`` unchanged. Note that computing this block's discrete update (e.g. by hand
    with ``CalcForcedDiscreteVariableUpdate``) writes to the motors.
    """

    # Loggers publish at a tick before its unrestricted read: they see each reading a tick late.
    sensor_lag_ticks = 1
    real_motors = True  # whatever hand a scenario names: a summary's calibration hint reads it

    def __init__(self, bus: DynamixelBus, period: float, guard=None, max_lateness_s=None, late_ticks=3):
        """
        Args:
            bus: the motors (opened by the caller before the simulation starts).
            period: control period, s.
            guard: called with (state, torque_measured) right after each read and before anything
                is written; it raises to stop the run (a safety limit) within the same tick.
            max_lateness_s: a real-time run stops (``LateLoop``) when ``late_ticks`` ticks in a row
                run later than this behind their deadline; None never stops (unpaced runs).
        """
        super().__init__()
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be positive, got {period}")
        self._bus = bus
        self._guard = guard
        self._actuation = self.DeclareVectorInputPort("actuation", 3)
        self._state_index = self.DeclareDiscreteState(6)
        self._torque_index = self.DeclareDiscreteState(3)
        self._current_index = self.DeclareDiscreteState(3)
        self._lateness_index = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("state", self._state_index)
        self.DeclareStateOutputPort("torque_measured", self._torque_index)
        self.DeclareStateOutputPort("lateness", self._lateness_index)
        self.max_lateness_s, self._late_ticks, self._late_in_a_row = max_lateness_s, int(late_ticks), 0
        self._start = None  # the schedule: wall clock at simulated time 0
        # Every tick's (wall clock, lateness), the last ones too that a LateLoop stop keeps from the
        # log: the summary's lateness and tick intervals are those the stop saw.
        self.ticks = []
        self.DeclareInitializationUnrestrictedUpdateEvent(self._read)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._read)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._write)
        self.set_name("hardware_finger")

    def current_written(self, context) -> np.ndarray:
        """Goal Currents written at the last tick, mA (3)."""
        return context.get_discrete_state(self._current_index).get_value().copy()

    def _read(self, context, state):
        late = self._lateness(context.get_time())
        x, tau = self._bus.read_state()
        if self._guard is not None:
            self._guard(x, tau)
        discrete = state.get_mutable_discrete_state()
        discrete.get_mutable_vector(self._state_index).SetFromVector(x)
        discrete.get_mutable_vector(self._torque_index).SetFromVector(tau)
        discrete.get_mutable_vector(self._lateness_index).SetAtIndex(0, late)

    def _lateness(self, t):
        """How late this tick (simulated time ``t``) starts against the wall clock, s; raises
        ``LateLoop`` once ``late_ticks`` ticks in a row are later than ``max_lateness_s``: the
        controller would act on readings older than it assumes."""
        # Measured against the best start seen so far: the pacing never runs ahead of the wall
        # clock, so the smallest (wall - simulated) offset is the schedule; a slow start-up tick
        # (the first commands, the first calls into the SDK) does not count as lateness later.
        now = time.monotonic()
        offset = now - t
        if t == 0.0:
            return 0.0  # the start-up tick sets no schedule (the run's clock starts after it)
        self._start = offset if self._start is None else min(self._start, offset)
        late = offset - self._start
        self.ticks.append((now, late))
        limit = self.max_lateness_s
        self._late_in_a_row = self._late_in_a_row + 1 if limit is not None and late > limit else 0
        if self._late_in_a_row >= self._late_ticks:
            raise LateLoop(f"the control loop is late: {self._late_ticks} ticks in a row more than "
                           f"{limit * 1e3:.0f} ms behind the wall clock (the last by {late * 1e3:.0f} ms, at t = {t:.2f} s)")
        return late

    def _write(self, context, discrete_state):
        ma = self._bus.write_torques(self._actuation.Eval(context))
        discrete_state.get_mutable_vector(self._current_index).SetFromVector(ma.astype(float))
