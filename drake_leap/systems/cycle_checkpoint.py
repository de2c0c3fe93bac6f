"""The cycle checkpoint: at the end of each press-and-release cycle, the calibrated estimate of the
cycles so far with its 95 % interval, which the press governor watches to end the press at the
precision.

An estimate of fewer cycles than the calibration's presses ran is not the estimate the calibration
fixed the scale of: on the realistic hands, cycles to 1-2 mm came out 2-8 % above the whole press's,
by about as much on every object of a hand as on its reference (docs/decisions.md). So the
calibration records what its presses gave at the end of each of their cycles
(``Calibration.at_cycle``), and the estimate at a cycle is taken with those records
(``calibration.interval.estimate_at_cycle``); the checkpoint keeps the samples learnt to hand them over.

    @system
    name: CycleCheckpoint
    input_ports:
    - learnt_sample
    output_ports:
    - stiffness
    - stiffness_interval
    - completed_cycles
"""

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_leap.systems.lifetime import weak_method


class CycleCheckpoint(LeafSystem):
    """Discrete at the control rate: the learnt samples (at most ``capacity``), and at each cycle's end
    (``end_times``, s) ``estimate_at(cycle, samples)`` → (K, low, high), N/m.

    Ports:
        learnt_sample (input): the cycle estimator's sample of the tick [φ m, σ, F N, learnt] (4).
        stiffness (output): the estimate at the last cycle's end, N/m (1); NaN before the first.
        stiffness_interval (output): its 95 % interval [low, high], N/m (2).
        completed_cycles (output): the cycles ended so far (1).
    """

    def __init__(self, *, end_times, capacity, estimate_at, period):
        super().__init__()
        self._ends, self._estimate_at, self._period = np.asarray(end_times, float), estimate_at, float(period)
        self._capacity = int(capacity)
        self._sample = self.DeclareVectorInputPort("learnt_sample", 4)
        self._samples = self.DeclareDiscreteState(3 * self._capacity)  # φ, σ, F of each learnt sample
        self._progress = self.DeclareDiscreteState(2)  # samples kept, cycles ended
        self._estimate = self.DeclareDiscreteState(np.full(3, np.nan))
        ticket = {self.discrete_state_ticket(self._estimate)}
        self.DeclareVectorOutputPort("stiffness", 1, weak_method(self._calc_stiffness), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("stiffness_interval", 2, weak_method(self._calc_interval), prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("completed_cycles", 1, weak_method(self._calc_cycles),
                                     prerequisites_of_calc={self.discrete_state_ticket(self._progress)})
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _calc_stiffness(self, context, output):
        output.SetAtIndex(0, context.get_discrete_state(self._estimate).GetAtIndex(0))

    def _calc_interval(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._estimate).value()[1:])

    def _calc_cycles(self, context, output):
        output.SetAtIndex(0, context.get_discrete_state(self._progress).GetAtIndex(1))

    def _update(self, context, state):
        kept, ended = (int(v) for v in context.get_discrete_state(self._progress).value())
        phi, sigma, force, learnt = self._sample.Eval(context)
        if learnt > 0.5 and kept < self._capacity:
            state.get_mutable_vector(self._samples).SetAtIndex(3 * kept, phi)
            state.get_mutable_vector(self._samples).SetAtIndex(3 * kept + 1, sigma)
            state.get_mutable_vector(self._samples).SetAtIndex(3 * kept + 2, force)
            kept += 1
        if ended < len(self._ends) and context.get_time() >= self._ends[ended] - 0.5 * self._period:
            ended += 1
            rows = state.get_vector(self._samples).value()[: 3 * kept].reshape(kept, 3)
            estimate = self._estimate_at(ended, np.column_stack([rows, np.ones(kept)]))
            state.get_mutable_vector(self._estimate).SetFromVector(np.asarray(estimate, float))
        state.get_mutable_vector(self._progress).SetFromVector([kept, ended])
