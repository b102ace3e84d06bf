"""The Drake systems of a live session: a weighter that switches mechanism while running, the
user's hand on the robot, a point that can be held and pushed, and the task's clock.

:class:`SwitchableWeighter` -- **the filters carry over, none restarts.** Every entry of the
selector (the paper's mechanisms, the time-space knob) is an online filter over the same
measured positions, and all of them run at every sample, whichever is selected; the selection
only says whose weights drive the linear systems. So when the user switches, the new mechanism's
weights are its own posterior given everything the hand did since the start (or the last
reset): exactly the weights it would have produced had it been selected all along. Why not carry
one filter's state into another: their states are different objects (none for GMM, a forward
variable over states for HMM, over (state, remaining duration) for HSMM, a step count for TIME),
so there is nothing to carry. Why not restart the new filter: a time-driven filter restarted in
the middle of the task believes the task has just begun and would pull the hand back to the
start. Running all of them costs little (about 10 us per filter and sample, at the skill's 20 ms
rate on the robot). The knob is one duration clock whose rate lam is read from the slider at
every sample: moving the slider changes lam and keeps the clock.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.framework import EventStatus, LeafSystem, ValueProducer

from .. import _validate
from ..models import find_frame
from ..systems._forces import forces_at_point
from ..systems.perturbation import PerturbationConfig
from ..weighting import Weighting

_HAND = PerturbationConfig()
HOLD_STIFFNESS = _HAND.stiffness
"""N/m: the hand's spring when it holds, the same as the experiments' holds."""
HOLD_DAMPING = _HAND.damping
"""N s/m: its damper."""


class KnobFilters:
    """The time-space knob at every value of its slider: ``at(lam)`` is the
    :class:`~hsmm_drake.weighting.TimeSpaceWeighting` at lam rounded to ``step`` (all share one
    state layout, the duration clock's). Built once, so moving the slider costs nothing."""

    def __init__(self, make: Callable[[float], Weighting], step: float = 0.05):
        step = _validate.real("step", step, low=0.0, low_open=True, high=1.0)
        n = int(round(1.0 / step))
        self.values = np.linspace(0.0, 1.0, n + 1)
        self.filters = [make(float(v)) for v in self.values]
        sizes = {len(w.initial_state()) for w in self.filters}
        if len(sizes) != 1:
            raise ValueError("the knob's filters must share one state layout")

    def at(self, lam: float) -> Weighting:
        i = int(np.argmin(np.abs(self.values - float(np.clip(lam, 0.0, 1.0)))))
        return self.filters[i]


class SwitchableWeighter(LeafSystem):
    """Weights h (K,) of the selected entry among several filters that all run (module docstring).

    Input ports: ``position`` (D); ``selection`` (2): [entry index, knob lam] (a
    :class:`~hsmm_drake.live.controls.ControlPanel`'s output). Output port ``weights`` (K): the
    selected entry's weights of the last sample (the filters run once per ``period`` and hold
    their weights in between, like ``HsmmWeighter(sampled=True)``); it depends on the state and
    on ``selection``, not on ``position``.

    Args:
        entries: one :class:`~hsmm_drake.weighting.Weighting` (or, for the knob,
            :class:`KnobFilters`) per entry of the selector, all with the same K and D.
        period: (s) between two samples.
    """

    def __init__(self, entries: Sequence[Weighting | KnobFilters], period: float):
        super().__init__()
        entries = list(entries)
        if not entries:
            raise ValueError("SwitchableWeighter needs at least one weighting")
        shapes = set()
        for i, e in enumerate(entries):
            w = e.filters[0] if isinstance(e, KnobFilters) else e
            if not isinstance(w, Weighting):
                raise TypeError(f"entry {i} is a {type(e).__name__}, not a Weighting or KnobFilters")
            shapes.add((w.n_states, w.n_dims))
        if len(shapes) != 1:
            raise ValueError(f"the weightings disagree on (K, D): {sorted(shapes)}")
        (k, d), = shapes
        self.period = _validate.real("period", period, low=0.0, low_open=True)
        self._entries = entries
        self._k = k
        self._initial = [np.asarray(self._filter(i, 0.0).initial_state(), float) for i in range(len(entries))]
        self._position = self.DeclareVectorInputPort("position", d)
        self._selection = self.DeclareVectorInputPort("selection", 2)
        self._histories = [self.DeclareDiscreteState(self._padded(s)) for s in self._initial]
        self._held = self.DeclareDiscreteState(np.full(len(entries) * k, 1.0 / k))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._reset_and_sample)
        self._weights = self.DeclareVectorOutputPort(
            "weights", k, self._calc_weights,
            prerequisites_of_calc={self.xd_ticket(), self.input_port_ticket(self._selection.get_index())})

    @property
    def n_entries(self) -> int:
        return len(self._entries)

    def get_position_input_port(self):
        return self._position

    def get_selection_input_port(self):
        return self._selection

    def get_weights_output_port(self):
        return self._weights

    def _filter(self, i, lam) -> Weighting:
        e = self._entries[i]
        return e.at(lam) if isinstance(e, KnobFilters) else e

    @staticmethod
    def _padded(state):
        return state if len(state) else np.zeros(1)

    def _selected(self, context) -> int:
        return int(np.clip(round(float(self._selection.Eval(context)[0])), 0, len(self._entries) - 1))

    def _step_all(self, context, histories):
        x = self._position.Eval(context)
        if not np.all(np.isfinite(x)):
            raise ValueError(f"SwitchableWeighter: input 'position' is not finite at t = {context.get_time():g} s: {x}")
        lam = float(self._selection.Eval(context)[1])
        out = [self._filter(i, lam).advance(h, x) for i, h in enumerate(histories)]
        return [new for new, _ in out], np.concatenate([h for _, h in out])

    def _histories_of(self, context):
        return [context.get_discrete_state(idx).get_value()[:len(s)] for idx, s in zip(self._histories, self._initial)]

    def _sample(self, context, discrete_state):
        news, held = self._step_all(context, self._histories_of(context))
        for idx, new in zip(self._histories, news):
            discrete_state.set_value(idx, self._padded(np.asarray(new, float)))
        discrete_state.set_value(self._held, held)
        return EventStatus.Succeeded()

    def _reset_and_sample(self, context, discrete_state):
        """Every history to its initial state; held weights of the first step (the periodic
        update at t = 0 commits that step)."""
        for idx, s in zip(self._histories, self._initial):
            discrete_state.set_value(idx, self._padded(s))
        discrete_state.set_value(self._held, self._step_all(context, self._initial)[1])
        return EventStatus.Succeeded()

    def _calc_weights(self, context, output):
        i = self._selected(context)
        held = context.get_discrete_state(self._held).get_value()
        output.SetFromVector(held[i * self._k:(i + 1) * self._k])

    def all_weights(self, context) -> np.ndarray:
        """(entries, K): every entry's weights of the last sample (``context``: this system's)."""
        return context.get_discrete_state(self._held).get_value().reshape(len(self._entries), self._k).copy()


class LiveHand(LeafSystem):
    """The user's hand on the robot's end effector, switched live by the control panel.

    While the ``hold`` input is 1 the hand holds the end-effector point E where it was when the
    hold began (the anchor, latched by the first update after the input rose) with the
    spring-damper of the experiments' holds (:class:`~hsmm_drake.systems.perturbation.PerturbationForceSource`),
    F = k (p_a - p_E) - c v_E; the ``push_force`` input (3, N, world) adds to it. Until the
    anchor is latched the hold is the damper alone. The latch runs every ``period`` from
    ``offset``: in a live session the panel's period, one control period after each read of the
    panel, so that the anchor is latched 2 ms after the click is read, at a tenth of the cost of
    a check every control period.

    Input ports: ``body_poses``, ``body_spatial_velocities`` (the plant's), ``hold`` (1),
    ``push_force`` (3). Output ports: ``spatial_forces`` (for the plant's applied spatial force
    input), ``force`` (3, the total), ``grab_point`` (3, the anchor; a state output), ``held``
    (1, 1 once the anchor is latched; a state output). The controller and the weighter never see
    any of it.
    """

    def __init__(self, plant: MultibodyPlant, end_effector_frame: str | Frame, period: float = 0.002,
                 stiffness: float = HOLD_STIFFNESS, damping: float = HOLD_DAMPING, offset: float = 0.0):
        super().__init__()
        self.period = _validate.real("period", period, low=0.0, low_open=True)
        self.offset = _validate.real("offset", offset, low=0.0)
        self.stiffness = _validate.real("stiffness", stiffness, low=0.0, low_open=True)
        self.damping = _validate.real("damping", damping, low=0.0)
        frame = end_effector_frame if isinstance(end_effector_frame, Frame) else find_frame(plant, end_effector_frame)
        self._body = frame.body().index()
        self._body_index = int(self._body)
        self._p_BE = frame.GetFixedPoseInBodyFrame().translation().copy()
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make(plant.get_body_poses_output_port().Allocate().get_value()))
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities",
            AbstractValue.Make(plant.get_body_spatial_velocities_output_port().Allocate().get_value()))
        self._hold = self.DeclareVectorInputPort("hold", 1)
        self._push = self.DeclareVectorInputPort("push_force", 3)
        self._anchor = self.DeclareDiscreteState(np.zeros(3))
        self._latched = self.DeclareDiscreteState(np.zeros(1))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, self.offset, self._latch)
        self._force = self.DeclareCacheEntry(
            "force", ValueProducer(allocate=AbstractValue.Make(np.zeros(3)).Clone, calc=self._calc_force),
            prerequisites_of_calc={self.xd_ticket()} | {self.input_port_ticket(p.get_index()) for p in
                                                         (self._poses, self._velocities, self._hold, self._push)})
        self.DeclareAbstractOutputPort("spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
                                       self._calc_spatial_forces, prerequisites_of_calc={self._force.ticket()})
        self.DeclareVectorOutputPort("force", 3, lambda c, o: o.SetFromVector(self._force.Eval(c)),
                                     prerequisites_of_calc={self._force.ticket()})
        self.DeclareStateOutputPort("grab_point", self._anchor)
        self.DeclareStateOutputPort("held", self._latched)

    def _point(self, context):
        X_WB = self._poses.Eval(context)[self._body_index]
        V_WB = self._velocities.Eval(context)[self._body_index]
        r = X_WB.rotation().multiply(self._p_BE)
        return X_WB.translation() + r, V_WB.translational() + np.cross(V_WB.rotational(), r)

    def _holding(self, context) -> bool:
        return bool(self._hold.Eval(context)[0] > 0.5)

    def _latch(self, context, discrete_state):
        latched = context.get_discrete_state(self._latched).get_value()[0] > 0.5
        holding = self._holding(context)
        if holding and not latched:
            discrete_state.set_value(self._anchor, self._point(context)[0])
            discrete_state.set_value(self._latched, [1.0])
        elif latched and not holding:
            discrete_state.set_value(self._latched, [0.0])
        else:
            return EventStatus.DidNothing()
        return EventStatus.Succeeded()

    def _calc_force(self, context, value):
        F = np.array(self._push.Eval(context), dtype=float)
        if self._holding(context):
            p, v = self._point(context)
            if context.get_discrete_state(self._latched).get_value()[0] > 0.5:
                F += self.stiffness * (context.get_discrete_state(self._anchor).get_value() - p)
            F -= self.damping * v
        value.set_value(F)

    def _calc_spatial_forces(self, context, output):
        F = self._force.Eval(context)
        output.set_value(forces_at_point(self._body, self._p_BE, F))


class LivePoint(LeafSystem):
    """A kinematic point (the S-shape's plant) that the user can hold and push.

    x_{n+1} = x_n + dt (v_n + admittance * f_n) every ``dt``, with v the ``velocity_command`` input
    (D) and f the ``push_force`` input (D, N). While the ``hold`` input is 1 the point is frozen
    where it was when the hold began: the S-shape experiment's hold (the point has no mass, so a
    hand holding it keeps it exactly still), now switched live. The ``admittance`` (units/s per
    N) turns a push into a velocity, as a hand moving a massless point through a damper would.

    Output ports (state outputs): ``position`` (D), ``grab_point`` (D: where the current hold
    froze it), ``held`` (1).
    """

    def __init__(self, x0, dt: float, admittance: float):
        super().__init__()
        x0 = _validate.array("x0", x0, ndim=1)
        self.dt = _validate.real("dt", dt, low=0.0, low_open=True)
        self.admittance = _validate.real("admittance", admittance, low=0.0)
        d = len(x0)
        self._velocity = self.DeclareVectorInputPort("velocity_command", d)
        self._hold = self.DeclareVectorInputPort("hold", 1)
        self._push = self.DeclareVectorInputPort("push_force", d)
        self._x = self.DeclareDiscreteState(x0)
        self._anchor = self.DeclareDiscreteState(x0)
        self._held = self.DeclareDiscreteState(np.zeros(1))
        self.DeclarePeriodicDiscreteUpdateEvent(self.dt, 0.0, self._step)
        self.DeclareStateOutputPort("position", self._x)
        self.DeclareStateOutputPort("grab_point", self._anchor)
        self.DeclareStateOutputPort("held", self._held)

    def _step(self, context, discrete_state):
        x = context.get_discrete_state(self._x).get_value()
        if self._hold.Eval(context)[0] > 0.5:
            if context.get_discrete_state(self._held).get_value()[0] < 0.5:
                discrete_state.set_value(self._anchor, x)
                discrete_state.set_value(self._held, [1.0])
            return EventStatus.Succeeded()
        v = self._velocity.Eval(context) + self.admittance * self._push.Eval(context)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"LivePoint: the velocity is not finite at t = {context.get_time():g} s: {v}")
        discrete_state.set_value(self._x, x + self.dt * v)
        discrete_state.set_value(self._held, [0.0])
        return EventStatus.Succeeded()


class TaskClock(LeafSystem):
    """How far the task is behind the demonstrations, and how long the hand was held.

    Every ``period`` it finds the hand's progress along the reference path (the demonstrations'
    mean, sampled every ``dt``): the nearest sample of the path within ``window`` samples ahead of
    the last progress (it never goes back, and a path that comes near itself later does not
    capture it). The output ``clock`` (3) is [elapsed time t, time held, delay]. The delay is
    what the hand's hold has cost: t minus the time at which the demonstrations reached the same
    progress, less that same lateness just before the hand first held the arm in this episode.
    So it reads 0 until someone holds the arm (a reproduction never keeps the demonstrations'
    timing exactly, and the arm lags its command: that offset is not a hold's doing), grows while
    the hand is held and falls again as far as the weighting catches up. Once the progress
    reaches the end of the path the delay stays what it was on arrival.

    Input ports: ``position`` (D), ``held`` (1).
    """

    def __init__(self, reference, dt: float, period: float, window: int):
        super().__init__()
        reference = _validate.array("reference", reference, ndim=2)
        if len(reference) < 1:
            raise ValueError("reference: need at least one sample")
        self._reference = reference
        self.dt = _validate.real("dt", dt, low=0.0, low_open=True)
        self.period = _validate.real("period", period, low=0.0, low_open=True)
        self.window = _validate.integer("window", window, low=1)
        self._position = self.DeclareVectorInputPort("position", reference.shape[1])
        self._held_in = self.DeclareVectorInputPort("held", 1)
        # [progress index, held time, lateness, lateness before the first hold, held yet (0/1)]
        self._state = self.DeclareDiscreteState(np.zeros(5))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareVectorOutputPort("clock", 3, self._calc_clock,
                                     prerequisites_of_calc={self.time_ticket(), self.xd_ticket()})

    def _update(self, context, discrete_state):
        index, held, late, baseline, started = context.get_discrete_state(self._state).get_value()
        i, last = int(index), len(self._reference) - 1
        if i < last:
            segment = self._reference[i:i + self.window + 1]
            i += int(np.argmin(np.sum((segment - self._position.Eval(context)) ** 2, axis=1)))
            late = context.get_time() - i * self.dt
        if self._held_in.Eval(context)[0] > 0.5:
            held += self.period
            started = 1.0                     # the baseline stays the lateness before this hold
        elif not started:
            baseline = late
        discrete_state.set_value(self._state, [float(i), held, late, baseline, started])
        return EventStatus.Succeeded()

    def _calc_clock(self, context, output):
        _, held, late, baseline, _ = context.get_discrete_state(self._state).get_value()
        output.SetFromVector([context.get_time(), held, late - baseline])
