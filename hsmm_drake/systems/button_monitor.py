"""Detecting the presses of the melody task's push buttons (paper, section IV).

The paper's buttons were wired to the PC so that each emitted its own sound when activated
(footnote 8). Here a :class:`ButtonMonitor` watches the buttons' prismatic joints in the plant's
state and records when each one goes down and comes back up; :mod:`hsmm_drake.audio` turns the
presses into a WAV file.

Detection, per button, on the joint displacement q (m, negative when pushed in)::

    released ──(q < -press_depth for `debounce` s)──▶ pressed
    pressed  ──(q > -release_depth for `debounce` s)──▶ released

``release_depth < press_depth`` gives hysteresis: a cap hovering between the two depths keeps its
state. The debounce ignores any change that does not last ``debounce`` seconds (one-sample
glitches, contact chatter). The time recorded for a press (or release) is the **onset**, the first
sample at which the new condition held, not the later instant at which the debounce confirmed it.

Why the joint position rather than contact results: the joint says whether the key went down,
whatever touched it (pusher ball, forearm, point or hydroelastic contact); contact results only
tell which body touched (reference/drake-notes.md, section 2.6).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from pydrake.multibody.tree import ModelInstanceIndex, PrismaticJoint
from pydrake.systems.framework import EventStatus, LeafSystem

from hsmm_drake.systems._context import own_context

BUTTON_MODELS = ("button_white", "button_red", "button_blue")
"""Model instance names of the melody buttons (models/scenes/melody_buttons.dmd.yaml)."""

BUTTON_JOINTS = tuple(f"{model}::press" for model in BUTTON_MODELS)
"""Scoped names of their prismatic joints."""

DEFAULT_PRESS_DEPTH = 0.010
"""m; half of the 0.02 m travel of models/buttons/button_*.sdf, reached with 1.0 N on the cap."""

DEFAULT_RELEASE_DEPTH = 0.005
"""m; the cap is released once it has come back above 5 mm (0.5 N on it)."""

# Tolerance on "has the change lasted `debounce` seconds": periodic event times carry rounding.
_TIME_TOLERANCE = 1e-9


def _all_joint_indices(plant) -> list:
    indices = []
    for instance in range(plant.num_model_instances()):
        indices.extend(plant.GetJointIndices(ModelInstanceIndex(instance)))
    return indices


def _prismatic_joint_names(plant) -> list[str]:
    """Scoped names ("model::joint") of the plant's prismatic joints."""
    return [f"{plant.GetModelInstanceName(joint.model_instance())}::{joint.name()}"
            for joint in map(plant.get_joint, _all_joint_indices(plant))
            if isinstance(joint, PrismaticJoint)]


def find_prismatic_joint(plant, name: str) -> PrismaticJoint:
    """Returns the prismatic joint ``name`` ("model::joint", or a plain name unique in the plant).

    Raises:
        ValueError: if there is no such joint (or it is not prismatic, or a plain name is
            ambiguous); the message lists the plant's prismatic joints.
    """
    available = _prismatic_joint_names(plant)

    def fail(why):
        listing = ", ".join(available) if available else "(none)"
        return ValueError(f"joint_names: {why}; the plant's prismatic joints are: {listing}")

    if "::" in name:
        model, _, joint_name = name.rpartition("::")
        if not plant.HasModelInstanceNamed(model):
            raise fail(f"no model instance {model!r} (in {name!r})")
        instance = plant.GetModelInstanceByName(model)
        if not plant.HasJointNamed(joint_name, instance):
            raise fail(f"no joint {joint_name!r} in model instance {model!r}")
        joint = plant.GetJointByName(joint_name, instance)
    else:
        matches = [plant.get_joint(j) for j in _all_joint_indices(plant)
                   if plant.get_joint(j).name() == name]
        if not matches:
            raise fail(f"no joint named {name!r}")
        if len(matches) > 1:
            raise fail(f"joint name {name!r} is ambiguous, scope it as 'model::{name}'")
        joint = matches[0]
    if not isinstance(joint, PrismaticJoint):
        raise fail(f"joint {name!r} is a {joint.type_name()} joint, not prismatic")
    return joint


class ButtonMonitor(LeafSystem):
    """Watches push-button joints and records debounced press and release times.

    Input port ``state``: the plant's full state vector [q; v] (connect
    ``plant.get_state_output_port()``, size ``plant.num_multibody_states()``).

    Output port ``pressed``: one 0/1 flag per button, in ``joint_names`` order. It is a state
    output (no direct feedthrough), so it shows the value of the last update.

    State, all numeric (discrete groups): the ``pressed`` flags; the ``candidate`` onset times
    (NaN when the raw reading agrees with the flag); and the event log ``[count, t_0, button_0,
    is_press_0, t_1, ...]`` with room for ``max_events`` events. A periodic discrete update every
    ``period`` seconds (first at t = 0) advances them. Numeric state keeps the update cheap: an
    abstract (Python object) log would be deep-copied by the framework at every update.

    Args:
        plant: the finalized MultibodyPlant whose state is connected to ``state``.
        joint_names: the buttons' prismatic joints, scoped ("button_red::press") or unique plain
            names. Default: the three melody buttons, :data:`BUTTON_JOINTS`.
        button_names: names used in the events; default: each joint's model instance name
            ("button_red"), or the joint name when that is not unique.
        press_depth: m; pressed when q < -press_depth.
        release_depth: m; released when q > -release_depth; 0 <= release_depth < press_depth.
        debounce: s; a change must persist this long to count (0: take every change at once).
        period: s; the update period.
        max_events: room in the event log; the queries raise if more events happened.
    """

    def __init__(self, plant, joint_names: Sequence[str] = BUTTON_JOINTS,
                 button_names: Sequence[str] | None = None, *,
                 press_depth: float = DEFAULT_PRESS_DEPTH,
                 release_depth: float = DEFAULT_RELEASE_DEPTH,
                 debounce: float = 0.01, period: float = 0.002, max_events: int = 256):
        super().__init__()
        if isinstance(joint_names, str):
            raise ValueError("joint_names: expected a sequence of joint names, got one string")
        joint_names = list(joint_names)
        if not joint_names:
            raise ValueError("joint_names: at least one button joint is needed")
        if not plant.is_finalized():
            raise ValueError("plant: finalize the plant before building a ButtonMonitor")
        press_depth, release_depth = float(press_depth), float(release_depth)
        if not (np.isfinite(press_depth) and np.isfinite(release_depth)
                and 0.0 <= release_depth < press_depth):
            raise ValueError(
                f"press_depth/release_depth: need 0 <= release_depth < press_depth, got "
                f"press_depth={press_depth}, release_depth={release_depth}")
        if not (np.isfinite(debounce) and debounce >= 0.0):
            raise ValueError(f"debounce: need a finite value >= 0, got {debounce}")
        if not (np.isfinite(period) and period > 0.0):
            raise ValueError(f"period: need a finite value > 0, got {period}")
        if isinstance(max_events, bool) or not isinstance(max_events, (int, np.integer)) \
                or max_events < 1:
            raise ValueError(f"max_events: need an integer >= 1, got {max_events!r}")

        joints = [find_prismatic_joint(plant, name) for name in joint_names]
        if len({int(j.index()) for j in joints}) != len(joints):
            raise ValueError(f"joint_names: a joint is listed twice in {joint_names}")
        for name, joint in zip(joint_names, joints):
            lower = float(joint.position_lower_limits()[0])
            if press_depth >= -lower:
                raise ValueError(
                    f"press_depth={press_depth} m is never reached by {name!r}, whose travel "
                    f"ends at {lower} m")
        if button_names is None:
            models = [plant.GetModelInstanceName(j.model_instance()) for j in joints]
            button_names = models if len(set(models)) == len(models) else list(joint_names)
        button_names = [str(n) for n in button_names]
        if len(button_names) != len(joints) or len(set(button_names)) != len(button_names):
            raise ValueError(
                f"button_names: need {len(joints)} distinct names, got {button_names}")

        self._button_names = tuple(button_names)
        self._joint_names = tuple(joint_names)
        self._position_indices = np.array([j.position_start() for j in joints], dtype=int)
        self._press_depth = press_depth
        self._release_depth = release_depth
        self._debounce = float(debounce)
        self._period = float(period)

        n = len(joints)
        self._state_port = self.DeclareVectorInputPort("state", plant.num_multibody_states())
        self._pressed_index = self.DeclareDiscreteState(np.zeros(n))
        self._candidate_index = self.DeclareDiscreteState(np.full(n, np.nan))
        self._max_events = int(max_events)
        self._events_index = self.DeclareDiscreteState(np.zeros(1 + 3 * self._max_events))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update_buttons)
        self._pressed_port = self.DeclareStateOutputPort("pressed", self._pressed_index)

    # --- properties ---------------------------------------------------------------------------
    @property
    def button_names(self) -> tuple[str, ...]:
        return self._button_names

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self._joint_names

    @property
    def position_indices(self) -> np.ndarray:
        """Where each button's displacement sits in the ``state`` input (= q index)."""
        return self._position_indices.copy()

    @property
    def press_depth(self) -> float:
        return self._press_depth

    @property
    def release_depth(self) -> float:
        return self._release_depth

    @property
    def debounce(self) -> float:
        return self._debounce

    @property
    def period(self) -> float:
        return self._period

    def get_state_input_port(self):
        return self._state_port

    def get_pressed_output_port(self):
        return self._pressed_port

    # --- update -------------------------------------------------------------------------------
    def displacements(self, context) -> np.ndarray:
        """The buttons' joint positions (m) read from the ``state`` input."""
        context = own_context(self, context)
        return self._state_port.Eval(context)[self._position_indices]

    def _update_buttons(self, context, discrete_state):
        # Plain floats: for a handful of buttons they are several times faster than numpy.
        q = self._state_port.Eval(context)[self._position_indices].tolist()
        pressed = context.get_discrete_state(self._pressed_index).get_value().tolist()
        candidate = context.get_discrete_state(self._candidate_index).get_value().tolist()
        was_idle = all(math.isnan(c) for c in candidate)
        t = None
        new_events = []
        for i, qi in enumerate(q):
            is_pressed = pressed[i] > 0.5
            # The raw reading with hysteresis: a pressed button stays pressed inside the band.
            raw = (qi <= -self._release_depth) if is_pressed else (qi < -self._press_depth)
            if raw == is_pressed:
                candidate[i] = math.nan
                continue
            t = context.get_time() if t is None else t
            if math.isnan(candidate[i]):
                candidate[i] = t
            if t - candidate[i] >= self._debounce - _TIME_TOLERANCE:
                pressed[i] = 1.0 if raw else 0.0
                new_events.append((candidate[i], float(i), pressed[i]))
                candidate[i] = math.nan
        if t is None and was_idle:
            return EventStatus.DidNothing()        # the common case: every button at rest
        discrete_state.set_value(self._pressed_index, pressed)
        discrete_state.set_value(self._candidate_index, candidate)
        if new_events:
            log = context.get_discrete_state(self._events_index).get_value().copy()
            for event in new_events:
                count = int(log[0])
                if count < self._max_events:
                    log[1 + 3 * count:4 + 3 * count] = event
                log[0] = count + 1                  # counts the events that found no room too
            discrete_state.set_value(self._events_index, log)
        return EventStatus.Succeeded()

    # --- queries ------------------------------------------------------------------------------
    def _events(self, context, is_press: bool) -> list[tuple[float, str]]:
        context = own_context(self, context)
        log = context.get_discrete_state(self._events_index).get_value()
        count = int(log[0])
        if count > self._max_events:
            raise ValueError(
                f"the buttons changed {count} times but the monitor's log holds max_events="
                f"{self._max_events}; build the ButtonMonitor with a larger max_events")
        events = log[1:1 + 3 * count].reshape(count, 3)
        out = [(float(t), self._button_names[int(i)]) for t, i, press in events
               if (press > 0.5) == is_press]
        return sorted(out, key=lambda e: (e[0], self._button_names.index(e[1])))

    def press_events(self, context) -> list[tuple[float, str]]:
        """All presses so far as (onset time in s, button name), sorted by time."""
        return self._events(context, True)

    def releases(self, context) -> list[tuple[float, str]]:
        """All releases so far as (onset time in s, button name), sorted by time."""
        return self._events(context, False)

    def press_times(self, context) -> dict[str, list[float]]:
        """Press onset times per button name (every button appears, possibly with [])."""
        times = {name: [] for name in self._button_names}
        for t, name in self.press_events(context):
            times[name].append(t)
        return times

    def release_times(self, context) -> dict[str, list[float]]:
        """Release onset times per button name (every button appears, possibly with [])."""
        times = {name: [] for name in self._button_names}
        for t, name in self.releases(context):
            times[name].append(t)
        return times

    def pressed(self, context) -> np.ndarray:
        """The current debounced 0/1 flags (the ``pressed`` output's value)."""
        context = own_context(self, context)
        return context.get_discrete_state(self._pressed_index).get_value().copy()
