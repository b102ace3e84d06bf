"""A kinematic point for the 2-D experiment: x_{n+1} = x_n + dt * velocity_command, with holds."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from .. import _validate


class KinematicPointPlant(LeafSystem):
    """Integrates the commanded velocity with a fixed step; can be frozen over step intervals.

    Step n (1-based, the paper's iteration) happens at time (n - 1) * dt and moves the point from
    x_n to x_{n+1}. During an interval ``(first, last)`` of ``hold_intervals`` (inclusive, in steps)
    the point stays where it is: the paper's hard-coded perturbation, of which nothing downstream
    is told. Input ``velocity_command`` (D); output ``position`` (D), the state (no feedthrough).
    """

    def __init__(self, x0, dt: float, hold_intervals=()):
        super().__init__()
        x0 = _validate.array("x0", x0, ndim=1)
        if len(x0) < 1:
            raise ValueError("x0 must have at least one coordinate")
        dt = _validate.real("dt", dt, low=0.0, low_open=True)
        holds = []
        for interval in hold_intervals:
            try:
                first, last = interval
            except (TypeError, ValueError):
                raise ValueError(f"a hold interval must be a (first, last) pair of steps, got {interval!r}") from None
            first, last = _validate.integer("hold first step", first), _validate.integer("hold last step", last)
            if first < 1 or last < first:
                raise ValueError(f"a hold interval must be (first >= 1, last >= first) in steps, got {interval!r}")
            holds.append((first, last))
        self.dt, self.hold_intervals, self._x0 = float(dt), tuple(holds), x0
        d = len(x0)
        self._velocity = self.DeclareVectorInputPort("velocity_command", d)
        self._x = self.DeclareDiscreteState(x0)
        self.DeclareStateOutputPort("position", self._x)
        self.DeclarePeriodicDiscreteUpdateEvent(self.dt, 0.0, self._integrate)

    def is_held(self, step: int) -> bool:
        return any(first <= step <= last for first, last in self.hold_intervals)

    def _integrate(self, context, discrete_state):
        step = int(round(context.get_time() / self.dt)) + 1
        if self.is_held(step):
            return EventStatus.DidNothing()
        x = context.get_discrete_state(self._x).get_value()
        v = self._velocity.Eval(context)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"KinematicPointPlant: input 'velocity_command' is not finite at step {step}: {v}")
        discrete_state.set_value(self._x, x + self.dt * v)
        return EventStatus.Succeeded()
