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
    - reading_interval (not in the contract: the wall-clock time between this tick's reading and the last)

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


# A paced run whose last ticks took, in the median, this many periods keeps a slower rate than its
# gains were chosen for: it stops, naming the rate it kept.
SUSTAINED_TICKS, SUSTAINED_RATIO = 25, 1.5


class HardwareFinger(LeafSystem):
    """The hardware finger block: exactly the simulated finger's contract ports.

    Ports:
        actuation (input): joint torques of the three flexion joints, N·m (3).
        state (output): [q, v], rad and rad/s, model convention (6).
        torque_measured (output): present current × torque constant, N·m (3).
        lateness (output): how far behind its deadline (start + simulated time) the tick's reading
            ran, s (1); negative when ahead, as in an unpaced run.
        reading_interval (output): wall-clock time from the last tick's reading to this one's, s (1;
            the period at the first, and on a lock-step bus, whose motors advance one period a tick):
            what the observer integrates over, so that a late tick, and the ones run back to back
            after it to catch up, add noise and no bias.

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
    NAME, COMMAND, JOINTS = "hardware_finger", "actuation", 3  # the command input port and the joints read (``HardwareHand``'s differ)
    real_motors = True  # whatever hand a scenario names: a summary's calibration hint reads it

    def __init__(self, bus: DynamixelBus, period: float, guard=None, max_lateness_s=None, late_ticks=3,
                 max_command_age_s=None):
        """
        Args:
            bus: the motors (opened by the caller before the simulation starts).
            period: control period, s.
            guard: called with (state, torque_measured) right after each read and before anything
                is written; it raises to stop the run (a safety limit) within the same tick.
            max_lateness_s: a real-time run stops (``LateLoop``) when ``late_ticks`` ticks in a row
                run later than this behind their deadline (the sweeps, whose excitation is scheduled at
                their rate); None never stops.
            max_command_age_s: a real-time run stops (``LateLoop``) when a tick comes this long after
                the last command was written (the motors held it that long); None never stops.
        """
        super().__init__()
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be positive, got {period}")
        self._bus = bus
        self._guard = guard
        self._actuation = self.DeclareVectorInputPort(self.COMMAND, self.JOINTS)
        self._state_index = self.DeclareDiscreteState(2 * self.JOINTS)
        self._torque_index = self.DeclareDiscreteState(self.JOINTS)
        self._current_index = self.DeclareDiscreteState(self.JOINTS)
        self._lateness_index = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("state", self._state_index)
        self.DeclareStateOutputPort("torque_measured", self._torque_index)
        self.DeclareStateOutputPort("lateness", self._lateness_index)
        self._interval_index = self.DeclareDiscreteState([float(period)])
        self.DeclareStateOutputPort("reading_interval", self._interval_index)
        self.max_lateness_s, self._late_ticks, self._late_in_a_row = max_lateness_s, int(late_ticks), 0
        self.max_command_age_s, self._period = max_command_age_s, float(period)
        self._last_read = self._last_write = None  # wall clock, s
        self.command_ages, self._intervals = [], []  # each command's hold before the next, s; the last intervals
        self._start = None  # the schedule: wall clock at simulated time 0
        # Every tick's (wall clock, lateness), the last ones too that a LateLoop stop keeps from the
        # log: the summary's lateness and tick intervals are those the stop saw.
        self.ticks = []
        self.DeclareInitializationUnrestrictedUpdateEvent(self._start_run)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._read)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._write)
        self.set_name(self.NAME)

    @property
    def actuation_delay_s(self):
        """How long after its reading a tick's command acts, s, for the observer (``MomentumObserver``'s
        ``actuation_delay``): the median read the bus timed at start-up (the motors answer at the
        request, the adapter holds the reply that long, and the command goes out after it), at most a
        period; 0 where none was timed (a lock-step bus, whose motors wait for the command)."""
        timed = getattr(self._bus, "read_time_s", None)
        return min(float(timed), self._period) if timed and self._bus.paced else 0.0

    @property
    def paced(self):
        """Whether the block keeps to the wall clock: some stop for time is set (unpaced runs have none)."""
        return self.max_command_age_s is not None or self.max_lateness_s is not None

    def current_written(self, context) -> np.ndarray:
        """Goal Currents written at the last tick, mA (one per joint)."""
        return context.get_discrete_state(self._current_index).get_value().copy()

    def _start_run(self, context, state):
        """A run (re)starts: its clock and records begin again, then the first reading."""
        self._start, self._late_in_a_row, self._last_read, self._last_write = None, 0, None, None
        self.ticks, self.command_ages, self._intervals = [], [], []
        self._read(context, state)

    def _read(self, context, state):
        late = self._lateness(context.get_time())
        before = time.monotonic()
        x, tau = self._bus.read_state()
        read_at = 0.5 * (before + time.monotonic())  # the motors sample between request and reply
        # Lock-step, the motors' physics advance one period a tick, whatever the wall clock did.
        interval = read_at - self._last_read if self._bus.paced and self._last_read is not None else self._period
        self._last_read = read_at
        self._check_rate(interval, context.get_time())
        if self._guard is not None:
            self._guard(x, tau)
        discrete = state.get_mutable_discrete_state()
        discrete.get_mutable_vector(self._interval_index).SetAtIndex(0, interval)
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

    def _check_rate(self, interval, t):
        """Raises ``LateLoop`` when, paced, the median of the last ``SUSTAINED_TICKS`` intervals exceeds
        ``SUSTAINED_RATIO`` periods: not a stall but a computer or bus that cannot keep the rate."""
        if self.max_command_age_s is None:
            return
        self._intervals = (self._intervals + [interval])[-SUSTAINED_TICKS:]
        median = float(np.median(self._intervals))
        if len(self._intervals) == SUSTAINED_TICKS and median > SUSTAINED_RATIO * self._period:
            raise LateLoop(f"the control loop is late: its last {SUSTAINED_TICKS} ticks took {median * 1e3:.0f} ms in the "
                           f"median, {median / self._period:.1f} periods (at t = {t:.2f} s): this computer and bus keep "
                           f"{1.0 / median:.0f} Hz, not {1.0 / self._period:.0f}; lower --rate")

    def _check_command_age(self, now, t):
        """Raises ``LateLoop`` when the motors have held the last command longer than ``max_command_age_s``
        by the time the next one is ready."""
        if self._last_write is None:
            return
        age = now - self._last_write
        self.command_ages.append(age)
        limit = self.max_command_age_s
        if limit is not None and age > limit:
            raise LateLoop(f"the control loop is late: the motors held a command {age * 1e3:.0f} ms, more than "
                           f"max_command_age_ms {limit * 1e3:.0f} (at t = {t:.2f} s): the computer fell behind")

    def _send(self, command):
        """Writes the tick's command; the Goal Currents written, mA."""
        return self._bus.write_torques(command)

    def _write(self, context, discrete_state):
        command = self._actuation.Eval(context)
        self._check_command_age(time.monotonic(), context.get_time())
        ma = self._send(command)
        self._last_write = time.monotonic()
        discrete_state.get_mutable_vector(self._current_index).SetFromVector(ma.astype(float))
