"""Perturbation types as data, applied to the kinematic point and converted for the WAM.

The paper perturbs its skills one way, a hold, and leaves "a thorough analysis with different
types of perturbation" to future work. Each type here is a small frozen dataclass with an onset
and a duration, loadable from YAML (:func:`perturbation_from_dict`, :func:`load_perturbation`):

================  ====================================================================================
kind              what a person does
================  ====================================================================================
``hold``          holds the hand still (the paper's)
``push``          pushes it: a force impulse of a direction and a magnitude
``slow_down``     resists it: a viscous drag for a while
``displacement``  grabs it, moves it to another point and lets it go
``sequence``      several of the above, one after the other (``items``, each with its own onset)
``none``          nothing: the unperturbed reproduction, as a row of a study
================  ====================================================================================

Onset and duration are in ``unit``: ``"fraction"`` of the movement (its nominal duration: the
skill's ``n_steps`` samples for the point, the task's demonstrated duration on the WAM) or
``"s"`` (seconds). A direction is a vector (D entries) or one relative to the motion at the
onset: ``"forward"``, ``"backward"`` or ``"normal"`` (to the left of the motion: the velocity
turned by +90 deg in 2-D; in 3-D the horizontal normal z x v).

**On the kinematic point** (:func:`perturbed_rollout`), ``x_{n+1} = x_n + dt v_n`` with
``v_n = f(x_n, h_n)`` the skill's velocity command, a perturbation is active during the steps n
whose time ``(n - 1) dt`` lies in [onset, onset + duration) (rounded to whole steps:
``first = round(onset / dt) + 1``, ``count = max(1, round(duration / dt))``), and at such a step:

- hold: ``x_{n+1} = x_n``; with holds only, :func:`perturbed_rollout` is exactly
  :meth:`hsmm_drake.skill.Skill.rollout` with ``hold=[(first, last), ...]`` (a hold of onset
  0.47, duration 0.33 of a 200-step movement is the paper's iterations 95-160);
- push: the point has no mass, so a force impulse becomes an added velocity ``u`` of constant
  direction over the duration, ``x_{n+1} = x_n + dt (v_n + u)``, whose integral, the
  displacement the push adds, is ``distance`` x span (``|u| = distance span / (count dt)``);
- slow_down: the drag scales the velocity down, ``x_{n+1} = x_n + dt factor v_n``, with
  ``factor`` in [0, 1) (0 is a hold);
- displacement: the hand takes the point from where it is at the onset, p0, along a straight
  line at constant speed to ``p0 + distance span d`` (d the unit direction), ignoring the
  skill, and releases it there: ``x_{first + j} = p0 + (j / count) distance span d``.

Lengths on the point are fractions of the span (the diagonal of the demonstrations' bounding
box: LASA shapes differ in size). The weighting never learns of a perturbation: it sees the
position only, as in the paper.

**On the WAM** (:func:`wam_perturbations`), each becomes a
:class:`~hsmm_drake.systems.perturbation.PerturbationConfig` of the force source: hold (a stiff
hand), push (a constant ``force``, N, for the duration: an impulse of force x duration),
slow_down (a drag ``-damping v``, N s/m), displacement (the hand's anchor moves by distance x
span, m, over the duration, then lets go). Relative directions come from the unperturbed run's
hand velocity at the onset.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable, ClassVar, Union

import numpy as np

UNITS = ("fraction", "s")
RELATIVE_DIRECTIONS = ("forward", "backward", "normal")


def _number(value, where: str, *, low=None, high=None, low_open=False, high_open=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{where}: must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{where}: must be finite, got {value!r}")
    if low is not None and (value <= low if low_open else value < low):
        raise ValueError(f"{where}: must be {'>' if low_open else '>='} {low}, got {value!r}")
    if high is not None and (value >= high if high_open else value > high):
        raise ValueError(f"{where}: must be {'<' if high_open else '<='} {high}, got {value!r}")
    return value


def _direction(value, where: str):
    if isinstance(value, str):
        if value not in RELATIVE_DIRECTIONS:
            raise ValueError(f"{where}: must be a vector or one of {', '.join(RELATIVE_DIRECTIONS)}, "
                             f"got {value!r}")
        return value
    try:
        vector = tuple(_number(v, f"{where}[{i}]") for i, v in enumerate(value))
    except TypeError:
        raise ValueError(f"{where}: must be a vector or one of {', '.join(RELATIVE_DIRECTIONS)}, "
                         f"got {value!r}") from None
    if not vector or math.hypot(*vector) < 1e-12:
        raise ValueError(f"{where}: a direction vector must be nonzero, got {list(value)}")
    return vector


@dataclass(frozen=True)
class _Timed:
    """Onset and duration, in ``unit`` ("fraction" of the movement or "s")."""

    onset: float
    """When it begins, in ``unit`` from the start of the movement."""
    duration: float
    """How long it lasts, in ``unit`` (> 0)."""
    unit: str = "fraction"
    """"fraction" (of the movement's duration) or "s"."""

    def check(self, where: str = "perturbation") -> None:
        if self.unit not in UNITS:
            raise ValueError(f"{where}.unit: must be one of {', '.join(UNITS)}, got {self.unit!r}")
        _number(self.onset, f"{where}.onset", low=0.0)
        _number(self.duration, f"{where}.duration", low=0.0, low_open=True)

    @property
    def end(self) -> float:
        return self.onset + self.duration


@dataclass(frozen=True)
class Hold(_Timed):
    """A person holds the hand still (the paper's perturbation)."""

    kind: ClassVar[str] = "hold"


@dataclass(frozen=True)
class _Directed(_Timed):
    """A timed perturbation along ``direction`` over ``distance`` (a fraction of the span)."""

    direction: Union[str, tuple] = "normal"
    """A vector, or relative to the motion at the onset: "forward", "backward" or "normal" (to the left)."""
    distance: float = 0.1
    """Point tasks: how far it moves the point, as a fraction of the span (the diagonal of the
    demonstrations' bounding box)."""

    def check(self, where: str = "perturbation") -> None:
        super().check(where)
        _direction(self.direction, f"{where}.direction")
        _number(self.distance, f"{where}.distance", low=0.0)


@dataclass(frozen=True)
class Push(_Directed):
    """A force impulse: ``distance`` (point: the displacement it adds, fraction of the span) or
    ``force`` (WAM: N, constant over the duration), along ``direction``."""

    force: float = 20.0
    """WAM tasks: the push's constant force (N)."""
    kind: ClassVar[str] = "push"

    def check(self, where: str = "perturbation") -> None:
        super().check(where)
        _number(self.force, f"{where}.force", low=0.0)


@dataclass(frozen=True)
class SlowDown(_Timed):
    """A person resisting the motion: the point's velocity times ``factor`` in [0, 1); on the
    WAM a viscous drag of ``damping`` N s/m."""

    factor: float = 0.25
    """Point tasks: the velocity is multiplied by this, in [0, 1)."""
    damping: float = 100.0
    """WAM tasks: the drag coefficient (N s/m)."""
    kind: ClassVar[str] = "slow_down"

    def check(self, where: str = "perturbation") -> None:
        super().check(where)
        _number(self.factor, f"{where}.factor", low=0.0, high=1.0, high_open=True)
        _number(self.damping, f"{where}.damping", low=0.0, low_open=True)


@dataclass(frozen=True)
class Displacement(_Directed):
    """The hand moved by ``distance`` (fraction of the span) along ``direction`` over the
    duration, then released."""

    kind: ClassVar[str] = "displacement"


@dataclass(frozen=True)
class NoPerturbation:
    """The unperturbed reproduction (a baseline row of a study)."""

    kind: ClassVar[str] = "none"

    def check(self, where: str = "perturbation") -> None:
        pass


@dataclass(frozen=True)
class Sequence:
    """Several perturbations one after the other; each keeps its own onset and duration (they
    must not overlap, and share one unit)."""

    items: tuple = ()
    """The perturbations (mappings with their own ``kind``), in the order they happen."""
    kind: ClassVar[str] = "sequence"

    def check(self, where: str = "perturbation") -> None:
        if not self.items:
            raise ValueError(f"{where}.items: a sequence needs at least one perturbation")
        units = set()
        for i, item in enumerate(self.items):
            if not isinstance(item, _Timed):
                raise ValueError(f"{where}.items[{i}]: must be a hold, push, slow_down or displacement, "
                                 f"got {getattr(item, 'kind', type(item).__name__)!r}")
            item.check(f"{where}.items[{i}]")
            units.add(item.unit)
        if len(units) > 1:
            raise ValueError(f"{where}.items: all items must have the same unit, got {sorted(units)}")
        order = sorted(range(len(self.items)), key=lambda i: self.items[i].onset)
        for a, b in zip(order, order[1:]):
            if self.items[b].onset < self.items[a].end:
                raise ValueError(f"{where}.items[{a}] and items[{b}] overlap in time")

    @property
    def unit(self) -> str:
        return self.items[0].unit

    @property
    def onset(self) -> float:
        return min(item.onset for item in self.items)

    @property
    def duration(self) -> float:
        return max(item.end for item in self.items) - self.onset


Perturbation = Union[Hold, Push, SlowDown, Displacement, Sequence, NoPerturbation]
KINDS = {cls.kind: cls for cls in (Hold, Push, SlowDown, Displacement, Sequence, NoPerturbation)}


def timed_items(perturbation) -> list:
    """The timed perturbations of ``perturbation`` (a sequence's items, or itself; none: [])."""
    if isinstance(perturbation, Sequence):
        return list(perturbation.items)
    if isinstance(perturbation, NoPerturbation):
        return []
    return [perturbation]


# -- data: dictionaries and YAML ------------------------------------------------------------------
def perturbation_from_dict(data, where: str = "perturbation") -> Perturbation:
    """A perturbation from a mapping such as ``{kind: push, onset: 0.4, duration: 0.05,
    direction: normal, distance: 0.1}``; raises ValueError naming the bad field."""
    if not isinstance(data, dict):
        raise ValueError(f"{where}: must be a mapping with a 'kind', got {data!r}")
    kind = data.get("kind")
    if kind not in KINDS:
        raise ValueError(f"{where}.kind: must be one of {', '.join(KINDS)}, got {kind!r}")
    cls = KINDS[kind]
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(names) - {"kind"})
    if unknown:
        raise ValueError(f"{where}: unknown field {unknown[0]!r} for kind {kind!r}; valid: {', '.join(names)}")
    values = {k: v for k, v in data.items() if k != "kind"}
    if cls is Sequence:
        items = values.get("items")
        if not isinstance(items, (list, tuple)):
            raise ValueError(f"{where}.items: must be a list of perturbations, got {items!r}")
        values["items"] = tuple(perturbation_from_dict(item, f"{where}.items[{i}]") for i, item in enumerate(items))
    elif issubclass(cls, _Timed):
        for name in ("onset", "duration"):
            if name not in values:
                raise ValueError(f"{where}.{name}: missing (kind {kind!r} needs onset and duration)")
        if isinstance(values.get("direction"), list):
            values["direction"] = tuple(values["direction"])
    perturbation = cls(**values)
    perturbation.check(where)
    return _normalized(perturbation)


def _normalized(p):
    """Numbers as floats and vectors as tuples, so equal perturbations compare (and hash) equal."""
    if isinstance(p, Sequence):
        return Sequence(tuple(_normalized(item) for item in p.items))
    if isinstance(p, NoPerturbation):
        return p
    changes = {f.name: float(getattr(p, f.name)) for f in dataclasses.fields(p)
               if f.name not in ("unit", "direction")}
    if hasattr(p, "direction") and not isinstance(p.direction, str):
        changes["direction"] = tuple(float(v) for v in p.direction)
    return dataclasses.replace(p, **changes)


def perturbation_to_dict(p) -> dict:
    """The inverse of :func:`perturbation_from_dict` (plain JSON/YAML data)."""
    if isinstance(p, Sequence):
        return {"kind": "sequence", "items": [perturbation_to_dict(item) for item in p.items]}
    out = {"kind": p.kind}
    for f in dataclasses.fields(p):
        value = getattr(p, f.name)
        out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def load_perturbation(text_or_path) -> Perturbation:
    """A perturbation from a YAML file (path) or a YAML string."""
    import pathlib

    import yaml

    if isinstance(text_or_path, pathlib.Path) or "\n" not in str(text_or_path) and pathlib.Path(text_or_path).is_file():
        path = pathlib.Path(text_or_path)
        return perturbation_from_dict(yaml.safe_load(path.read_text()), str(path))
    return perturbation_from_dict(yaml.safe_load(str(text_or_path)))


# -- timing -----------------------------------------------------------------------------------------
def _round(x: float) -> int:
    return int(math.floor(x + 0.5))


@dataclass(frozen=True)
class StepInterval:
    """Steps first..last (1-based, inclusive) during which ``item`` acts on the point."""

    first: int
    last: int
    item: object

    @property
    def count(self) -> int:
        return self.last - self.first + 1


def step_intervals(perturbation, dt: float, movement_steps: int) -> list[StepInterval]:
    """The step intervals of the point's rollout at which each timed item acts (module docstring)."""
    perturbation.check()
    out = []
    for item in timed_items(perturbation):
        scale = movement_steps if item.unit == "fraction" else 1.0 / dt
        first = _round(item.onset * scale) + 1
        count = max(1, _round(item.duration * scale))
        out.append(StepInterval(first, first + count - 1, item))
    out.sort(key=lambda s: s.first)
    for a, b in zip(out, out[1:]):
        if b.first <= a.last:
            raise ValueError(f"perturbations at steps {a.first}-{a.last} and {b.first}-{b.last} overlap "
                             f"once rounded to whole steps")
    return out


def window(perturbation, dt: float, movement_steps: int) -> tuple[int, int] | None:
    """(first, last) steps spanned by the whole perturbation (None for none)."""
    intervals = step_intervals(perturbation, dt, movement_steps)
    return (intervals[0].first, intervals[-1].last) if intervals else None


def in_seconds(item, movement_duration: float) -> tuple[float, float]:
    """(onset, duration) of a timed item in seconds."""
    scale = movement_duration if item.unit == "fraction" else 1.0
    return item.onset * scale, item.duration * scale


# -- directions --------------------------------------------------------------------------------------
def resolve_direction(direction, motion, dims: int) -> np.ndarray:
    """The unit vector (dims,) of ``direction`` (a vector, or relative to the ``motion`` vector)."""
    if not isinstance(direction, str):
        d = np.asarray(direction, dtype=float)
        if d.shape != (dims,):
            raise ValueError(f"direction {list(direction)} has {d.size} entries; the plant moves in {dims}-D")
        return d / np.linalg.norm(d)
    m = np.asarray(motion, dtype=float)
    norm = np.linalg.norm(m)
    if norm < 1e-300:
        raise ValueError(f"a {direction!r} direction needs a motion, but the point does not move")
    m = m / norm
    if direction == "forward":
        return m
    if direction == "backward":
        return -m
    if dims == 2:
        return np.array([-m[1], m[0]])
    if dims == 3:
        n = np.cross([0.0, 0.0, 1.0], m)
        if np.linalg.norm(n) < 1e-6:                 # vertical motion: any horizontal normal
            n = np.array([0.0, 1.0, 0.0])
        return n / np.linalg.norm(n)
    raise ValueError(f"a 'normal' direction is defined in 2-D and 3-D, not in {dims}-D")


# -- the point ----------------------------------------------------------------------------------------
def demonstration_span(demos) -> float:
    """The diagonal of the demonstrations' bounding box (the unit of perturbation lengths)."""
    return float(np.linalg.norm(np.ptp(np.vstack(demos), axis=0)))


def perturbed_rollout(skill, weighting, perturbation=None, x0=None, n_steps: int | None = None, *,
                      span: float | None = None, movement_steps: int | None = None):
    """The skill's kinematic-point reproduction under a perturbation; returns X (n, D), H (n, K).

    As :meth:`~hsmm_drake.skill.Skill.rollout`: step n (1-based) reads x_n, computes h_n and
    ``v_n = f(x_n, h_n)``, and moves to x_{n+1}; X[n-1] = x_n, H[n-1] = h_n. At the steps where a
    perturbation acts, x_{n+1} follows the module docstring's rules instead. A relative
    direction is the velocity command at the perturbation's first step (or the last nonzero one
    before it).

    Args:
        skill: a :class:`~hsmm_drake.skill.Skill`.
        weighting: a mechanism name or a :class:`~hsmm_drake.weighting.Weighting`.
        perturbation: a perturbation of this module, a list of them (a sequence), or None.
        x0, n_steps: start and number of steps (defaults: the skill's).
        span: the length unit of ``distance`` (default: :func:`demonstration_span` of the
            skill's demonstrations; a loaded skill has none, so pass it).
        movement_steps: the movement's length for onsets in "fraction" (default skill.n_steps).
    """
    from .skill import _check_count, _check_point

    if getattr(skill, "order", 1) != 1:
        raise ValueError("perturbed rollouts take first-order skills (Skill.fit(order=1)); this skill is of "
                         f"order {skill.order}: use Skill.rollout(hold=...) for holds")
    if isinstance(perturbation, (list, tuple)):
        perturbation = Sequence(tuple(perturbation))
    perturbation = NoPerturbation() if perturbation is None else perturbation
    w = skill.weighting(weighting)
    x = skill.start.copy() if x0 is None else _check_point(x0, skill.systems.n_dims, "x0")
    n_steps = skill.n_steps if n_steps is None else _check_count(n_steps, "n_steps")
    movement_steps = skill.n_steps if movement_steps is None else _check_count(movement_steps, "movement_steps")
    dt = skill.dt
    intervals = step_intervals(perturbation, dt, movement_steps)
    if span is None and any(isinstance(s.item, (Push, Displacement)) for s in intervals):
        if not skill.demos:
            raise ValueError("pass span: the skill keeps no demonstrations to measure it (loaded from a file)")
        span = demonstration_span(skill.demos)
    acting = np.full(n_steps + 2, -1, dtype=int)
    for k, s in enumerate(intervals):
        acting[s.first:min(s.last, n_steps) + 1] = k
    D, K = skill.systems.n_dims, skill.n_states
    X, H = np.empty((n_steps, D)), np.empty((n_steps, K))
    velocity = skill.systems_for(weighting).velocity_one
    motion = None                              # last nonzero velocity command
    plan = {}                                  # interval index -> what the item does at its steps
    for n in range(n_steps):
        h = w.step(x)
        X[n], H[n] = x, h
        v = velocity(x, h)
        k = acting[n + 1]
        if k < 0:
            x = x + dt * v
        else:
            s = intervals[k]
            item = s.item
            if k not in plan:
                plan[k] = _plan(item, s, x, v if np.any(v) else motion, goal_motion(skill, x), span, dt, D)
            if isinstance(item, SlowDown):
                x = x + dt * (item.factor * v)
            elif isinstance(item, Push):
                x = x + dt * (v + plan[k])
            elif isinstance(item, Displacement):
                p0, offset = plan[k]
                x = p0 + ((n + 1 - s.first + 1) / s.count) * offset
            # Hold: x stays
        if np.any(v):
            motion = v
    return X, H


def goal_motion(skill, x) -> np.ndarray:
    """Towards the goal: the motion used for a relative direction when the point never moved."""
    goal = skill.goal if skill.goal is not None else skill.start
    return goal - x


def _plan(item, interval: StepInterval, x, motion, fallback, span, dt, dims):
    if isinstance(item, Push):
        d = resolve_direction(item.direction, motion if motion is not None else fallback, dims)
        return d * (item.distance * span / (interval.count * dt))
    if isinstance(item, Displacement):
        d = resolve_direction(item.direction, motion if motion is not None else fallback, dims)
        return x.copy(), d * (item.distance * span)
    return None


# -- the WAM -------------------------------------------------------------------------------------------
def wam_perturbations(perturbation, *, movement_duration: float, span: float,
                      motion_at: Callable[[float], np.ndarray] | None = None) -> list:
    """The force-source schedule (list of :class:`~hsmm_drake.systems.perturbation.PerturbationConfig`)
    of a perturbation on the WAM; ``motion_at(t)`` gives the unperturbed hand velocity at time t
    (needed for relative directions), ``span`` (m) the unit of ``distance``."""
    from .systems.perturbation import PerturbationConfig

    perturbation.check()
    out = []
    for item in timed_items(perturbation):
        start, duration = in_seconds(item, movement_duration)
        if isinstance(item, Hold):
            out.append(PerturbationConfig(kind="hold", start=start, duration=duration))
        elif isinstance(item, SlowDown):
            out.append(PerturbationConfig(kind="slow_down", start=start, duration=duration, damping=item.damping))
        else:
            if isinstance(item.direction, str) and motion_at is None:
                raise ValueError(f"a {item.direction!r} direction on the WAM needs motion_at")
            motion = None if not isinstance(item.direction, str) else motion_at(start)
            d = resolve_direction(item.direction, motion, 3)
            if isinstance(item, Push):
                out.append(PerturbationConfig(kind="push", start=start, duration=duration,
                                              direction=d.tolist(), magnitude=item.force))
            else:
                out.append(PerturbationConfig(kind="displacement", start=start, duration=duration,
                                              offset=(d * item.distance * span).tolist()))
    return out
