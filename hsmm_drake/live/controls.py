"""The Meshcat controls of a live session, and the Drake system that reads them.

:class:`ControlPanel` adds buttons and sliders to a Meshcat page and, every ``period`` seconds
of simulated time, reads them (``GetButtonClicks``, ``GetSliderValue``) into its discrete state,
which its output ports show:

===================  ======  =============================================================
control              kind    effect
===================  ======  =============================================================
``Hold``             button  toggle: the first click grabs the hand where it is, the second
                             releases it (output ``hold``); key H
``Push``             button  toggle: push with the force set by the sliders below, until
                             clicked again (output ``push_force``); key P
``push force (N)``   slider  0 to ``max_force`` (30 N, what the compliant controller is
                             specified to yield to)
``push direction``   slider  azimuth (deg) in the horizontal plane of the world, from +x
                             towards +y; in the plane of the drawing for a 2-D skill
``push elevation``   slider  (3-D only) elevation (deg) above the horizontal plane
``weighting: X``     button  one per entry of the selector: X drives the robot from now on
                             (output ``selection``)
``time-space knob``  slider  lam in [0, 1]; moving it selects the knob entry (if any)
``Reset``            button  restart the task (output ``requests``; releases hold and push); key R
``Stop``             button  end the session (output ``requests``)
===================  ======  =============================================================

A click counts once: the state keeps the click counts seen so far, and a toggle flips by the
parity of the new clicks (two clicks between two reads leave it as it was). The panel has no
initialization event, so a re-initialized simulator (a reset) keeps its controls: the selected
weighting survives a reset, and a reset does not replay old clicks. A Reset or Stop click ends
the current ``AdvanceTo`` (``EventStatus.ReachedTermination``), so whoever runs the simulator
reacts at once.

Meshcat must be called from the thread that created it; so must this system be simulated.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import EventStatus, LeafSystem

from .. import _validate

HOLD = "Hold"
PUSH = "Push"
RESET = "Reset"
STOP = "Stop"
FORCE = "push force (N)"
AZIMUTH = "push direction"
ELEVATION = "push elevation"
KNOB = "time-space knob"
WEIGHTING_PREFIX = "weighting: "
KEYS = {HOLD: "KeyH", PUSH: "KeyP", RESET: "KeyR"}

MAX_FORCE = 30.0
"""N: the hand force the compliant controller is specified to yield to."""

# Indices of the outputs.
RESETS, STOPS = 0, 1
INDEX, LAM = 0, 1


def _clip(value: float, low: float, high: float) -> float:
    """A slider's value within its range (a page may send any number; NaN reads as ``low``)."""
    return float(np.clip(value, low, high)) if math.isfinite(value) else low


def weighting_button(label: str) -> str:
    """The name of the selector's button for the entry ``label`` ("weighting: GMM")."""
    return WEIGHTING_PREFIX + label


class ControlPanel(LeafSystem):
    """Reads the live session's Meshcat controls into discrete state (module docstring).

    Output ports (all state outputs: they show the last read, no direct feedthrough):
        ``hold`` (1): 1 while the hand is told to hold.
        ``push_force`` (``dims``): the push force (N); zero while Push is off.
        ``selection`` (2): [index of the selected entry, lam of the knob slider].
        ``requests`` (2): [number of Reset clicks, 1 once Stop was clicked].

    Args:
        meshcat: the Meshcat whose page shows the controls; they are added here (an existing
            control of the same name is replaced).
        labels: the selector's entries, in the weighter's order (e.g. ``["TIME", "GMM", ...]``).
        knob_index: the entry that the knob slider selects, or None (no knob slider).
        initial: the entry selected at the start.
        initial_lam: the knob slider's starting value.
        dims: 3 (world pushes: azimuth and elevation) or 2 (a planar skill: azimuth only).
        period: (s of simulated time) between two reads.
        max_force: (N) the force slider's upper end, at most :data:`MAX_FORCE`.
        knob_step: the knob slider's increment.
    """

    def __init__(self, meshcat: Meshcat, labels: Sequence[str], knob_index: int | None = None,
                 initial: int = 0, initial_lam: float = 0.5, dims: int = 3, period: float = 0.02,
                 max_force: float = MAX_FORCE, knob_step: float = 0.05):
        super().__init__()
        if not isinstance(meshcat, Meshcat):
            raise TypeError(f"meshcat must be a pydrake.geometry.Meshcat, got {type(meshcat).__name__}")
        labels = [str(x) for x in labels]
        if not labels or len(set(labels)) != len(labels):
            raise ValueError(f"labels must be one or more distinct names, got {labels}")
        n = len(labels)
        if knob_index is not None:
            knob_index = _validate.integer("knob_index", knob_index, low=0, high=n - 1)
        initial = _validate.integer("initial", initial, low=0, high=n - 1)
        initial_lam = _validate.real("initial_lam", initial_lam, low=0.0, high=1.0)
        dims = _validate.integer("dims", dims, low=2, high=3)
        period = _validate.real("period", period, low=0.0, low_open=True)
        max_force = _validate.real("max_force", max_force, low=0.0, low_open=True, high=MAX_FORCE)
        knob_step = _validate.real("knob_step", knob_step, low=0.0, low_open=True, high=1.0)
        self._meshcat, self._labels, self._knob_index = meshcat, tuple(labels), knob_index
        self._dims, self._period, self._max_force = dims, period, max_force

        self._buttons = [HOLD, PUSH] + [weighting_button(x) for x in labels] + [RESET, STOP]
        self._sliders = [FORCE, AZIMUTH] + ([ELEVATION] if dims == 3 else []) + \
                        ([KNOB] if knob_index is not None else [])
        self._remove_existing()
        for name in self._buttons:
            meshcat.AddButton(name, KEYS.get(name, ""))
        meshcat.AddSlider(FORCE, 0.0, max_force, 0.5, min(20.0, max_force))
        meshcat.AddSlider(AZIMUTH, -180.0, 180.0, 5.0, 0.0)
        if dims == 3:
            meshcat.AddSlider(ELEVATION, -90.0, 90.0, 5.0, 0.0)
        lam = initial_lam
        if knob_index is not None:
            lam = meshcat.AddSlider(KNOB, 0.0, 1.0, knob_step, initial_lam)

        self._clicks = self.DeclareDiscreteState(np.zeros(len(self._buttons)))
        self._hold = self.DeclareDiscreteState(np.zeros(1))
        self._push = self.DeclareDiscreteState(np.zeros(1))
        self._force = self.DeclareDiscreteState(np.zeros(dims))
        self._selection = self.DeclareDiscreteState(np.array([float(initial), lam]))
        self._knob_seen = self.DeclareDiscreteState(np.array([lam]))
        self._requests = self.DeclareDiscreteState(np.zeros(2))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._read_controls)
        self._hold_port = self.DeclareStateOutputPort("hold", self._hold)
        self._force_port = self.DeclareStateOutputPort("push_force", self._force)
        self._selection_port = self.DeclareStateOutputPort("selection", self._selection)
        self._requests_port = self.DeclareStateOutputPort("requests", self._requests)

    # -- Meshcat ---------------------------------------------------------------------------------
    def _remove_existing(self):
        buttons, sliders = set(self._meshcat.GetButtonNames()), set(self._meshcat.GetSliderNames())
        for name in self._buttons + self._sliders:
            if name in buttons:
                self._meshcat.DeleteButton(name)
            if name in sliders:
                self._meshcat.DeleteSlider(name)

    def remove_controls(self) -> None:
        """Deletes this panel's buttons and sliders from the page."""
        self._remove_existing()

    @property
    def labels(self) -> tuple[str, ...]:
        return self._labels

    @property
    def knob_index(self) -> int | None:
        return self._knob_index

    @property
    def button_names(self) -> tuple[str, ...]:
        return tuple(self._buttons)

    @property
    def slider_names(self) -> tuple[str, ...]:
        return tuple(self._sliders)

    @property
    def period(self) -> float:
        return self._period

    # -- ports -----------------------------------------------------------------------------------
    def get_hold_output_port(self):
        return self._hold_port

    def get_push_force_output_port(self):
        return self._force_port

    def get_selection_output_port(self):
        return self._selection_port

    def get_requests_output_port(self):
        return self._requests_port

    # -- the read --------------------------------------------------------------------------------
    def push_direction(self, azimuth_deg: float, elevation_deg: float = 0.0) -> np.ndarray:
        """The unit push direction for the sliders' angles (``dims`` entries)."""
        az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
        if self._dims == 2:
            return np.array([math.cos(az), math.sin(az)])
        return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])

    def _read_controls(self, context, discrete_state):
        m = self._meshcat
        clicks = np.array([m.GetButtonClicks(name) for name in self._buttons], dtype=float)
        seen = context.get_discrete_state(self._clicks).get_value()
        new = np.maximum(clicks - seen, 0.0).astype(int)
        hold = int(context.get_discrete_state(self._hold).get_value()[0] > 0.5)
        push = int(context.get_discrete_state(self._push).get_value()[0] > 0.5)
        selection = context.get_discrete_state(self._selection).get_value().copy()
        requests = context.get_discrete_state(self._requests).get_value().copy()
        hold ^= new[0] % 2
        push ^= new[1] % 2
        for i in range(len(self._labels)):
            if new[2 + i]:
                selection[INDEX] = i
        if self._knob_index is not None:
            lam = _clip(m.GetSliderValue(KNOB), 0.0, 1.0)
            if lam != context.get_discrete_state(self._knob_seen).get_value()[0]:
                selection[INDEX] = self._knob_index
                discrete_state.set_value(self._knob_seen, [lam])
            selection[LAM] = lam
        status = EventStatus.Succeeded()
        reset, stop = new[-2] > 0, new[-1] > 0
        if reset:
            requests[RESETS] += 1
            hold = push = 0
            status = EventStatus.ReachedTermination(self, "Reset clicked")
        if stop:
            requests[STOPS] = 1.0
            status = EventStatus.ReachedTermination(self, "Stop clicked")
        force = np.zeros(self._dims)
        if push:
            elevation = _clip(m.GetSliderValue(ELEVATION), -90.0, 90.0) if self._dims == 3 else 0.0
            force = _clip(m.GetSliderValue(FORCE), 0.0, self._max_force) * \
                self.push_direction(_clip(m.GetSliderValue(AZIMUTH), -180.0, 180.0), elevation)
        discrete_state.set_value(self._clicks, clicks)
        discrete_state.set_value(self._hold, [float(hold)])
        discrete_state.set_value(self._push, [float(push)])
        discrete_state.set_value(self._force, force)
        discrete_state.set_value(self._selection, selection)
        discrete_state.set_value(self._requests, requests)
        return status

    # -- queries and the session's hand ----------------------------------------------------------
    def _own(self, context):
        from ..systems._context import own_context

        return own_context(self, context)

    def selection(self, context) -> tuple[int, float]:
        """(selected entry, knob lam) in ``context`` (this system's or the root's)."""
        s = self._own(context).get_discrete_state(self._selection).get_value()
        return int(round(s[INDEX])), float(s[LAM])

    def holding(self, context) -> bool:
        return bool(self._own(context).get_discrete_state(self._hold).get_value()[0] > 0.5)

    def pushing(self, context) -> bool:
        return bool(self._own(context).get_discrete_state(self._push).get_value()[0] > 0.5)

    def requests(self, context) -> tuple[int, bool]:
        """(Reset clicks so far, whether Stop was clicked)."""
        r = self._own(context).get_discrete_state(self._requests).get_value()
        return int(r[RESETS]), bool(r[STOPS] > 0.5)

    def release(self, context) -> None:
        """Lets go: hold and push off (the session calls it when the task restarts by itself)."""
        ctx = self._own(context)
        ctx.get_mutable_discrete_state(self._hold).SetFromVector([0.0])
        ctx.get_mutable_discrete_state(self._push).SetFromVector([0.0])
        ctx.get_mutable_discrete_state(self._force).SetFromVector(np.zeros(self._dims))
