"""A recorded run as the finger block: the swap contract's ports played back from a run log, so that
offline estimation runs the online diagram itself (``analysis.offline``), whichever estimator it
holds, instead of a copy of it.

    @system
    name: RecordedFinger
    input_ports:
    - actuation
    output_ports:
    - state
    - torque_measured
    - reading_interval (where the log recorded one)
"""

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_leap.systems.lifetime import weak_method


class RecordedFinger(LeafSystem):
    """Plays back the rows of a log at its control ticks (row k at time k·period; the last row after).

    Ports:
        actuation (input): the controller's command, N·m (3): not read, since a recording cannot be driven.
        state (output): the row's [q, v], rad, rad/s (6).
        torque_measured (output): the row's measured torque, N·m (3).
        reading_interval (output, given ``intervals``): the row's measured time since the last
            reading, s (1), as the hardware block gave it to the observer.
    """

    def __init__(self, state, torque, period, intervals=None):
        super().__init__()
        self._state, self._torque = np.asarray(state, float), np.asarray(torque, float)
        if self._state.ndim != 2 or self._state.shape[1] != 6 or self._torque.shape != (len(self._state), 3):
            raise ValueError(f"a recording needs rows of 6 states and 3 torques, got {self._state.shape} and {self._torque.shape}")
        self._period = float(period)
        self.DeclareVectorInputPort("actuation", 3)
        self.DeclareVectorOutputPort("state", 6, weak_method(self._calc_state), prerequisites_of_calc={self.time_ticket()})
        self.DeclareVectorOutputPort("torque_measured", 3, weak_method(self._calc_torque),
                                     prerequisites_of_calc={self.time_ticket()})
        if intervals is not None:
            self._intervals = np.asarray(intervals, float)
            if self._intervals.shape != (len(self._state),) or not np.all(np.isfinite(self._intervals)):
                raise ValueError(f"a recording's reading intervals need one finite number a row, got {self._intervals.shape}")
            self.DeclareVectorOutputPort("reading_interval", 1, weak_method(self._calc_interval),
                                         prerequisites_of_calc={self.time_ticket()})

    @property
    def end_time(self):
        """The time of the last row, s."""
        return (len(self._state) - 1) * self._period

    def _row(self, context):
        return min(int(round(context.get_time() / self._period)), len(self._state) - 1)

    def _calc_state(self, context, output):
        output.SetFromVector(self._state[self._row(context)])

    def _calc_torque(self, context, output):
        output.SetFromVector(self._torque[self._row(context)])

    def _calc_interval(self, context, output):
        output.SetAtIndex(0, self._intervals[self._row(context)])
