"""HsmmWeighter: a weighting mechanism of hsmm_drake.weighting as a Drake system."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem, ValueProducer

from ..weighting import Weighting


class HsmmWeighter(LeafSystem):
    """Online weights h (K,) of a movement's K linear systems from the measured position.

    Input port ``position`` (D). Output port ``weights`` (K): the weights of the current step,
    computed from the filter's history (discrete state) and the current position, so it has direct
    feedthrough from ``position``. A periodic discrete update every ``period`` seconds commits the
    step to the history; the history is reset to the filter's initial state at initialization.
    The weighter is never told about perturbations: it only sees the position.
    """

    def __init__(self, weighting: Weighting, period: float):
        super().__init__()
        if not isinstance(weighting, Weighting):
            raise ValueError(f"HsmmWeighter needs a hsmm_drake.weighting.Weighting, got {type(weighting).__name__}")
        if not np.isfinite(period) or period <= 0:
            raise ValueError(f"period must be > 0 seconds, got {period!r}")
        self.weighting, self.period = weighting, float(period)
        self._initial = np.asarray(weighting.initial_state(), dtype=float)
        self._n_filter = len(self._initial)
        k = weighting.n_states
        self._position = self.DeclareVectorInputPort("position", weighting.n_dims)
        # The history; a filter without memory (GMM) still gets one entry so the state is never empty.
        self._history = self.DeclareDiscreteState(self._padded(self._initial))
        self._step = self.DeclareCacheEntry(
            "filter_step",
            ValueProducer(allocate=AbstractValue.Make(np.zeros(self._n_filter + k)).Clone, calc=self._calc_step),
            prerequisites_of_calc={self.xd_ticket(), self.input_port_ticket(self._position.get_index())})
        self._weights = self.DeclareVectorOutputPort(
            "weights", k, self._calc_weights,
            prerequisites_of_calc={self._step.ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._commit_step)
        self.DeclareInitializationDiscreteUpdateEvent(self._reset_history)

    def _padded(self, state):
        return state if len(state) else np.zeros(1)

    def _calc_step(self, context, value):
        history = context.get_discrete_state(self._history).get_value()[:self._n_filter]
        new, h = self.weighting.advance(history, self.weighting.check_position(self._position.Eval(context)))
        value.set_value(np.concatenate([new, h]))

    def _calc_weights(self, context, output: BasicVector):
        output.SetFromVector(self._step.Eval(context)[self._n_filter:])

    def _commit_step(self, context, discrete_state):
        discrete_state.set_value(self._history, self._padded(self._step.Eval(context)[:self._n_filter]))
        return EventStatus.Succeeded()

    def _reset_history(self, context, discrete_state):
        discrete_state.set_value(self._history, self._padded(self._initial))
        return EventStatus.Succeeded()
