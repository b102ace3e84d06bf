"""HsmmWeighter: a weighting mechanism of hsmm_drake.weighting as a Drake system."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem, ValueProducer

from .. import _validate
from ..weighting import Weighting


class HsmmWeighter(LeafSystem):
    """Online weights h (K,) of a movement's K linear systems from the measured position.

    Input port ``position`` (D); output port ``weights`` (K). The filter's history is discrete
    state, reset to the filter's initial state at initialization, and a periodic discrete update
    every ``period`` seconds steps the filter with the position of that instant. Two ways to
    produce the weights between updates:

    - ``sampled=False`` (default): the output is the step the next update would commit,
      computed from the history and the *current* position, so it has direct feedthrough from
      ``position``. A plant stepping faster than ``period`` makes the filter step be recomputed
      at every plant step.
    - ``sampled=True``: the update also stores the weights of its step and the output holds them
      until the next update (zero-order hold, no direct feedthrough), as a controller that runs
      the filter at 1 / ``period`` on the real robot does. The filter then runs once per period.

    The weighter is never told about perturbations: it only sees the position.
    """

    def __init__(self, weighting: Weighting, period: float, sampled: bool = False):
        super().__init__()
        if not isinstance(weighting, Weighting):
            raise ValueError(f"HsmmWeighter needs a hsmm_drake.weighting.Weighting, got {type(weighting).__name__}")
        period = _validate.real("period", period, low=0.0, low_open=True)
        self.weighting, self.period, self.sampled = weighting, period, _validate.flag("sampled", sampled)
        self._initial = np.asarray(weighting.initial_state(), dtype=float)
        self._n_filter = len(self._initial)
        k = weighting.n_states
        self._position = self.DeclareVectorInputPort("position", weighting.n_dims)
        # The history; a filter without memory (GMM) still gets one entry so the state is never empty.
        self._history = self.DeclareDiscreteState(self._padded(self._initial))
        if self.sampled:
            self._held = self.DeclareDiscreteState(np.full(k, 1.0 / k))
            self._weights = self.DeclareStateOutputPort("weights", self._held)
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._sample_step)
            self.DeclareInitializationDiscreteUpdateEvent(self._reset_and_sample)
            return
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

    def _advance(self, context, history):
        x = self._position.Eval(context)
        if not math.isfinite(x.sum()) and not np.all(np.isfinite(x)):   # the sum: the fast path
            raise ValueError(f"HsmmWeighter: input 'position' is not finite at t = {context.get_time():g} s: {x}")
        return self.weighting.advance(history, x)

    def _calc_step(self, context, value):
        history = context.get_discrete_state(self._history).get_value()[:self._n_filter]
        new, h = self._advance(context, history)
        value.set_value(np.concatenate([new, h]))

    def _calc_weights(self, context, output: BasicVector):
        output.SetFromVector(self._step.Eval(context)[self._n_filter:])

    def _commit_step(self, context, discrete_state):
        discrete_state.set_value(self._history, self._padded(self._step.Eval(context)[:self._n_filter]))
        return EventStatus.Succeeded()

    def _reset_history(self, context, discrete_state):
        discrete_state.set_value(self._history, self._padded(self._initial))
        return EventStatus.Succeeded()

    def _sample_step(self, context, discrete_state):
        new, h = self._advance(context, context.get_discrete_state(self._history).get_value()[:self._n_filter])
        discrete_state.set_value(self._history, self._padded(new))
        discrete_state.set_value(self._held, h)
        return EventStatus.Succeeded()

    def _reset_and_sample(self, context, discrete_state):
        """History to the initial state; weights of the first step (the update at t = 0 commits it)."""
        discrete_state.set_value(self._history, self._padded(self._initial))
        discrete_state.set_value(self._held, self._advance(context, self._initial)[1])
        return EventStatus.Succeeded()
