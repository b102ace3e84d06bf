"""A kinematic point for the 2-D experiment: x_{n+1} = x_n + dt * velocity_command, with holds;
or, for a second-order skill, a double integrator driven by an acceleration command."""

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

    With ``order=2`` the state is (x, v), the input is ``acceleration_command`` (D) and the step is
    ``(x, v) <- (x + dt v, v + dt a)`` (explicit Euler on the full state, as
    :meth:`hsmm_drake.skill.Skill.rollout`); a held point keeps x and has v = 0. Outputs
    ``position`` and ``velocity`` (D each).
    """

    def __init__(self, x0, dt: float, hold_intervals=(), order: int = 1):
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
        if order not in (1, 2) or isinstance(order, bool):
            raise ValueError(f"order must be 1 or 2, got {order!r}")
        self.dt, self.hold_intervals, self._x0, self.order = float(dt), tuple(holds), x0, order
        d = len(x0)
        if order == 1:
            self._velocity = self.DeclareVectorInputPort("velocity_command", d)
            self._x = self.DeclareDiscreteState(x0)
            self.DeclareStateOutputPort("position", self._x)
            self.DeclarePeriodicDiscreteUpdateEvent(self.dt, 0.0, self._integrate)
        else:
            self._d = d
            self._velocity = self.DeclareVectorInputPort("acceleration_command", d)
            self._x = self.DeclareDiscreteState(np.concatenate([x0, np.zeros(d)]))
            ticket = {self.discrete_state_ticket(self._x)}
            self.DeclareVectorOutputPort("position", d, lambda c, out: out.SetFromVector(
                c.get_discrete_state(self._x).get_value()[:d]), prerequisites_of_calc=ticket)
            self.DeclareVectorOutputPort("velocity", d, lambda c, out: out.SetFromVector(
                c.get_discrete_state(self._x).get_value()[d:]), prerequisites_of_calc=ticket)
            self.DeclarePeriodicDiscreteUpdateEvent(self.dt, 0.0, self._integrate_second_order)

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

    def _integrate_second_order(self, context, discrete_state):
        step = int(round(context.get_time() / self.dt)) + 1
        z = context.get_discrete_state(self._x).get_value().copy()
        d = self._d
        if self.is_held(step):
            z[d:] = 0.0
        else:
            a = self._velocity.Eval(context)
            if not np.all(np.isfinite(a)):
                raise ValueError(f"KinematicPointPlant: input 'acceleration_command' is not finite at step {step}: {a}")
            z = np.concatenate([z[:d] + self.dt * z[d:], z[d:] + self.dt * a])
        discrete_state.set_value(self._x, z)
        return EventStatus.Succeeded()
