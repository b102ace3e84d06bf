"""What the user sees in a live session, drawn in Meshcat.

Static (drawn once, :func:`draw_skill`): the demonstrations' paths (grey lines) and the output
Gaussians as translucent ellipsoids (two standard deviations), one colour per state as in the
figures (:func:`hsmm_drake.plots.state_colours`), and the frame of the weight bars.

Live (:class:`LiveView`, a periodic publish): the reproduced path trailing the hand, one bar per
state whose height is h_i, the grab point while the hand is held and an arrow while it is
pushed, a text line (mechanism, elapsed time, time held, the delay the hold has cost),
the buttons lighting up while pressed (melody) with their note played where the machine has
sound (:class:`NotePlayer`), and a red marker where the train derailed (railway).

Meshcat has no text primitive: the text line is drawn as the outlines of its glyphs, one
``SetLineSegments`` message per change (:class:`StrokeText`).

The view keeps what it last sent (the trail, the text) in Python attributes: that is a cache of
the page, not simulation state; an initialization event (a reset) clears it.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from pydrake.geometry import Box, Cylinder, Ellipsoid, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import EventStatus, LeafSystem

from .. import _validate

PREFIX = "/live"
TRAIL_PIECE = 32
"""Points per piece of the trail (see :meth:`LiveView._draw_trail`)."""
TRAIL_COLOUR = Rgba(0.85, 0.10, 0.10, 1.0)
DEMO_COLOUR = Rgba(0.35, 0.35, 0.35, 1.0)
HAND_COLOUR = Rgba(1.0, 0.55, 0.0, 0.8)
PUSH_COLOUR = Rgba(0.1, 0.2, 0.9, 1.0)
TEXT_COLOUR = Rgba(0.05, 0.05, 0.05, 1.0)
LIGHT_COLOUR = Rgba(1.0, 0.85, 0.1, 0.9)
DERAILED_COLOUR = Rgba(1.0, 0.0, 0.0, 0.85)


# ---- geometry of the drawing ---------------------------------------------------------------------

@dataclass(frozen=True)
class Embedding:
    """Skill coordinates (D = 2 or 3) -> world (m). 3-D skills are already in world metres; a 2-D
    skill (the S-shape, in mm) is drawn upright in the world x-z plane: x -> x, y -> z, scaled
    by ``scale`` and shifted by ``offset``."""

    n_dims: int
    scale: float = 1.0
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def points(self, X) -> np.ndarray:
        """(N, D) -> (N, 3) world points."""
        X = np.atleast_2d(np.asarray(X, dtype=float)) * self.scale
        if self.n_dims == 2:
            X = np.column_stack([X[:, 0], np.zeros(len(X)), X[:, 1]])
        return X + np.asarray(self.offset)

    def point(self, x) -> np.ndarray:
        return self.points(x)[0]

    def vector(self, v) -> np.ndarray:
        """A direction (D,) -> world (3,), unscaled."""
        v = np.asarray(v, dtype=float)
        return np.array([v[0], 0.0, v[1]]) if self.n_dims == 2 else v

    def covariance(self, sigma, thickness: float) -> np.ndarray:
        """(D, D) -> (3, 3) in world units; a 2-D Gaussian gets ``thickness`` (m) across the plane."""
        s = np.asarray(sigma, dtype=float) * self.scale ** 2
        if self.n_dims == 3:
            return s
        out = np.zeros((3, 3))
        out[np.ix_([0, 2], [0, 2])] = s
        out[1, 1] = (thickness / 2.0) ** 2
        return out


@dataclass(frozen=True)
class Layout:
    """Where the text line and the weight bars stand: in the plane facing the camera, at
    ``text_origin`` and ``bars_origin`` (lower left corners, world m)."""

    camera_position: tuple[float, float, float]
    camera_target: tuple[float, float, float]
    text_origin: tuple[float, float, float]
    text_height: float
    bars_origin: tuple[float, float, float]
    bar_width: float
    bar_height: float
    hand_radius: float
    push_length: float
    """m of arrow per 30 N."""

    @property
    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """(right, up) unit vectors of the plane facing the camera."""
        d = np.asarray(self.camera_target, float) - np.asarray(self.camera_position, float)
        d /= np.linalg.norm(d)
        right = np.cross(d, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, d)
        return right, up / np.linalg.norm(up)


def layout_facing(camera_position, camera_target, text_offset, bars_offset, text_height, bar_width,
                  bar_height, hand_radius, push_length, depth: float | None = None) -> Layout:
    """A :class:`Layout` whose text and bars stand in the plane facing the camera ``depth`` m in
    front of it (default: through the camera target), at (right, up) offsets (m) from the point
    of that plane on the line of sight. A plane nearer than the scene keeps them in front of it."""
    base = Layout(tuple(camera_position), tuple(camera_target), (0, 0, 0), text_height, (0, 0, 0), bar_width,
                  bar_height, hand_radius, push_length)
    right, up = base.axes
    camera, target = np.asarray(camera_position, float), np.asarray(camera_target, float)
    sight = target - camera
    centre = target if depth is None else camera + depth * sight / np.linalg.norm(sight)
    text = centre + text_offset[0] * right + text_offset[1] * up
    bars = centre + bars_offset[0] * right + bars_offset[1] * up
    return Layout(tuple(camera_position), tuple(camera_target), tuple(text), text_height, tuple(bars), bar_width,
                  bar_height, hand_radius, push_length)


def _rgba(c) -> Rgba:
    return Rgba(float(c[0]), float(c[1]), float(c[2]), float(c[3]) if len(c) > 3 else 1.0)


def ellipsoid_pose(mean, covariance, n_sd: float = 2.0) -> tuple[Ellipsoid, RigidTransform]:
    """The n_sd ellipsoid of a 3-D Gaussian: its shape and its pose."""
    values, vectors = np.linalg.eigh(0.5 * (covariance + covariance.T))
    if np.linalg.det(vectors) < 0:
        vectors[:, 0] = -vectors[:, 0]
    a, b, c = n_sd * np.sqrt(np.maximum(values, 1e-12))
    return Ellipsoid(a, b, c), RigidTransform(RotationMatrix(vectors), np.asarray(mean, float))


class StrokeText:
    """Text as line segments (the outlines of its glyphs) in a plane of the world.

    Glyphs come from matplotlib's DejaVu Sans Mono, once per character; a line of text is their
    outlines placed one advance apart, sent as one ``SetLineSegments``.
    """

    def __init__(self, origin, right, up, height: float):
        from matplotlib.font_manager import FontProperties
        from matplotlib.textpath import TextPath

        self._TextPath, self._font = TextPath, FontProperties(family="DejaVu Sans Mono", weight="bold")
        self.origin, self.right, self.up = (np.asarray(v, float) for v in (origin, right, up))
        self.height = float(height)
        self._glyphs: dict[str, np.ndarray] = {}
        self.advance = 0.6 * self.height                         # a monospace advance (DejaVu: 0.602 em)

    def _glyph(self, ch: str) -> np.ndarray:
        """(n, 2, 2) segments of the outline of ``ch`` in em units."""
        if ch not in self._glyphs:
            segments = []
            if not ch.isspace():
                for polygon in self._TextPath((0.0, 0.0), ch, size=1.0, prop=self._font).to_polygons():
                    p = np.asarray(polygon)
                    if len(p) >= 2:
                        segments.append(np.stack([p[:-1], p[1:]], axis=1))
            self._glyphs[ch] = np.concatenate(segments) if segments else np.zeros((0, 2, 2))
        return self._glyphs[ch]

    def segments(self, text: str) -> tuple[np.ndarray, np.ndarray]:
        """(3, n) starts and ends of the segments of ``text`` in the world."""
        parts = []
        for i, ch in enumerate(text):
            g = self._glyph(ch)
            if len(g):
                parts.append(g * self.height + np.array([i * self.advance, 0.0]))
        if not parts:
            return np.zeros((3, 0)), np.zeros((3, 0))
        uv = np.concatenate(parts)                                   # (n, 2 ends, 2 coordinates)
        world = self.origin + uv[..., :1] * self.right + uv[..., 1:] * self.up
        return np.asfortranarray(world[:, 0].T), np.asfortranarray(world[:, 1].T)

    def draw(self, meshcat: Meshcat, path: str, text: str, rgba: Rgba = TEXT_COLOUR, width: float = 2.0,
             bold: bool = True) -> None:
        """Sends ``text`` to ``path`` (WebGL draws lines one pixel wide whatever ``width`` says,
        so ``bold`` draws the outlines three times, a hair apart)."""
        start, end = self.segments(text)
        if start.shape[1] == 0:
            meshcat.Delete(path)
            return
        if bold:
            shifts = [np.zeros(3), 0.035 * self.height * self.right, 0.035 * self.height * self.up]
            start = np.asfortranarray(np.hstack([start + v[:, None] for v in shifts]))
            end = np.asfortranarray(np.hstack([end + v[:, None] for v in shifts]))
        meshcat.SetLineSegments(path, start, end, width, rgba)


def draw_skill(meshcat: Meshcat, skill, embedding: Embedding, layout: Layout, paths: Sequence[np.ndarray],
               thickness: float = 0.002) -> None:
    """The static part of the view: ``paths`` (the demonstrations, or a reference reproduction),
    the Gaussians, the bars' baseline and state numbers, the camera."""
    from ..plots import state_colours

    for m, X in enumerate(paths):
        meshcat.SetLine(f"{PREFIX}/demos/{m}", np.asfortranarray(embedding.points(X).T), 2.0, DEMO_COLOUR)
    colours = state_colours(skill.n_states)
    for i in range(skill.n_states):
        shape, pose = ellipsoid_pose(embedding.point(skill.hsmm.means_[i]),
                                     embedding.covariance(skill.hsmm.covars_[i], thickness))
        c = colours[i]
        meshcat.SetObject(f"{PREFIX}/gaussians/{i}", shape, Rgba(c[0], c[1], c[2], 0.3))
        meshcat.SetTransform(f"{PREFIX}/gaussians/{i}", pose)
    right, up = layout.axes
    origin = np.asarray(layout.bars_origin, float)
    k = skill.n_states
    step = 1.5 * layout.bar_width
    base = np.column_stack([origin - 0.25 * step * right, origin + (k * step) * right])
    meshcat.SetLine(f"{PREFIX}/bars/baseline", np.asfortranarray(base), 2.0, TEXT_COLOUR)
    top = np.column_stack([origin + layout.bar_height * up - 0.25 * step * right,
                           origin + layout.bar_height * up + (k * step) * right])
    meshcat.SetLine(f"{PREFIX}/bars/one", np.asfortranarray(top), 1.0, Rgba(0.6, 0.6, 0.6, 1.0))
    numbers = StrokeText(origin, right, up, 0.5 * layout.bar_width)
    for i in range(k):
        numbers.origin = origin + (i * step + 0.1 * layout.bar_width) * right - 0.7 * layout.bar_width * up
        numbers.draw(meshcat, f"{PREFIX}/bars/label/{i}", str(i + 1), width=1.5)
        meshcat.SetObject(f"{PREFIX}/bars/bar/{i}/box", Box(layout.bar_width, layout.bar_width, 1.0),
                          _rgba(colours[i]))
    meshcat.SetCameraPose(np.asarray(layout.camera_position, float), np.asarray(layout.camera_target, float))


# ---- the melody's sound --------------------------------------------------------------------------

class NotePlayer:
    """Plays a button's note with ``aplay`` where the machine has a sound card (``/dev/snd``);
    :attr:`available` says whether it can (otherwise the session writes the WAV file)."""

    def __init__(self, tones: dict[str, float] | None = None):
        from ..audio import DEFAULT_BUTTON_TONES, write_melody_wav

        self.available = bool(shutil.which("aplay")) and Path("/dev/snd").is_dir() and any(Path("/dev/snd").iterdir())
        self._files = {}
        if self.available:
            folder = Path(tempfile.mkdtemp(prefix="hsmm_drake_notes_"))
            for name in (tones or DEFAULT_BUTTON_TONES):
                self._files[name] = write_melody_wav(folder / f"{name}.wav", [(0.0, name)], tones)

    def play(self, name: str) -> None:
        if self.available and name in self._files:
            subprocess.Popen(["aplay", "-q", str(self._files[name])], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)


# ---- the live part --------------------------------------------------------------------------------

@dataclass
class LiveFrame:
    """What the view showed at one publish (the session keeps the recent ones for its user)."""

    t: float
    position: np.ndarray
    """(D,) the hand, in skill coordinates."""
    held: bool
    grab_point: np.ndarray
    weights: np.ndarray
    selection: int
    label: str
    lam: float
    held_time: float
    delay: float
    pressed: np.ndarray = field(default_factory=lambda: np.zeros(0))
    derailed: bool = False
    push_force: np.ndarray = field(default_factory=lambda: np.zeros(0))
    episode: int = 0
    """Which run of the task (set by the session: 1, then one more after each restart)."""


@dataclass(frozen=True)
class ButtonLights:
    """The melody's buttons: names (the ButtonMonitor's order) and the centres of their caps' tops."""

    names: tuple[str, ...]
    tops: tuple[tuple[float, float, float], ...]
    radius: float = 0.055


class LiveView(LeafSystem):
    """Publishes the live part of the view every ``period`` (module docstring).

    Input ports: ``position`` (D), ``weights`` (K), ``selection`` (2), ``clock`` (3: elapsed,
    held, delay), ``held`` (1), ``grab_point`` (D), ``push_force`` (D); with ``buttons``:
    ``pressed`` (one per button); with ``track``: ``derailed`` (1) and ``train_state`` (the
    railway model's state, its first entry the arc length s).

    Args:
        meshcat: the page.
        embedding, layout: where things go (:class:`Embedding`, :class:`Layout`).
        labels: the selector's entries, for the text line.
        period: (s) between two publishes; the text line changes at most every ``text_period``.
        buttons, track, notes: the melody's buttons (:class:`ButtonLights`) and its
            :class:`NotePlayer`; the railway's :class:`~hsmm_drake.railway.RailwayTrack`.
        train_state_size: the size of ``train_state``.
    """

    def __init__(self, meshcat: Meshcat, embedding: Embedding, layout: Layout, n_states: int,
                 labels: Sequence[str], period: float = 1.0 / 20.0, text_period: float = 0.2,
                 buttons: ButtonLights | None = None, track=None, train_state_size: int = 4,
                 notes: NotePlayer | None = None, max_trail: int = 3000):
        super().__init__()
        self._meshcat, self._embedding, self._layout = meshcat, embedding, layout
        self._labels = tuple(labels)
        self.period = _validate.real("period", period, low=0.0, low_open=True)
        self.text_period = _validate.real("text_period", text_period, low=0.0)
        self._max_trail = _validate.integer("max_trail", max_trail, low=2)
        self._buttons, self._track, self._notes = buttons, track, notes
        d, k = embedding.n_dims, _validate.integer("n_states", n_states, low=1)
        self._k = k
        self._position = self.DeclareVectorInputPort("position", d)
        self._weights = self.DeclareVectorInputPort("weights", k)
        self._selection = self.DeclareVectorInputPort("selection", 2)
        self._clock = self.DeclareVectorInputPort("clock", 3)
        self._held = self.DeclareVectorInputPort("held", 1)
        self._grab = self.DeclareVectorInputPort("grab_point", d)
        self._push = self.DeclareVectorInputPort("push_force", d)
        self._pressed = self.DeclareVectorInputPort("pressed", len(buttons.names)) if buttons else None
        self._derailed = self.DeclareVectorInputPort("derailed", 1) if track is not None else None
        self._train = self.DeclareVectorInputPort("train_state", train_state_size) if track is not None else None
        self.DeclarePeriodicPublishEvent(self.period, 0.0, self._publish)
        self.DeclareInitializationPublishEvent(self._initialize)
        right, up = layout.axes
        self._text = StrokeText(layout.text_origin, right, up, layout.text_height)
        step = 1.5 * layout.bar_width
        self._bar_rotation = RotationMatrix(np.column_stack([right, np.cross(up, right), up]))
        self._bar_feet = [np.asarray(layout.bars_origin, float) + (i * step + 0.5 * layout.bar_width) * right
                          for i in range(k)]
        self._up = up
        self._listeners: list[Callable[[LiveFrame], None]] = []
        self._draw_fixed()
        self.clear()

    # -- the page ---------------------------------------------------------------------------------
    def _draw_fixed(self):
        m, lay = self._meshcat, self._layout
        m.SetObject(f"{PREFIX}/hand", Sphere(lay.hand_radius), HAND_COLOUR)
        m.SetProperty(f"{PREFIX}/hand", "visible", False)
        if self._embedding.n_dims == 2:
            m.SetObject(f"{PREFIX}/point", Sphere(0.6 * lay.hand_radius), Rgba(0.1, 0.1, 0.1, 1.0))
        if self._buttons is not None:
            for name, top in zip(self._buttons.names, self._buttons.tops):
                path = f"{PREFIX}/lights/{name}"
                m.SetObject(path, Cylinder(self._buttons.radius, 0.006), LIGHT_COLOUR)
                m.SetTransform(path, RigidTransform(np.asarray(top, float) + [0.0, 0.0, 0.004]))
                m.SetProperty(path, "visible", False)
        if self._track is not None:
            m.SetObject(f"{PREFIX}/derailment", Sphere(0.02), DERAILED_COLOUR)
            m.SetProperty(f"{PREFIX}/derailment", "visible", False)
        right, up = lay.axes
        width, height = 66 * self._text.advance, 1.6 * lay.text_height
        centre = (np.asarray(lay.text_origin, float) + 0.5 * (width - self._text.advance) * right
                  + 0.3 * lay.text_height * up - 0.01 * np.cross(right, up))
        m.SetObject(f"{PREFIX}/text_backdrop", Box(width, 0.001, height), Rgba(1.0, 1.0, 1.0, 0.7))
        m.SetTransform(f"{PREFIX}/text_backdrop",
                       RigidTransform(RotationMatrix(np.column_stack([right, np.cross(up, right), up])), centre))

    def add_listener(self, listener: Callable[[LiveFrame], None]) -> None:
        """``listener(frame)`` is called at every publish, with what was shown."""
        self._listeners.append(listener)

    def clear(self) -> None:
        """Forgets the trail and what was last sent (the next publish redraws everything)."""
        self._trail: list[np.ndarray] = []
        self._trail_points = 0
        self._sent: dict[str, object] = {}
        self._text_time = -np.inf

    def _set_visible(self, path: str, visible: bool) -> None:
        if self._sent.get(path) != visible:
            self._meshcat.SetProperty(path, "visible", visible)
            self._sent[path] = visible

    def text_line(self, label: str, lam: float, elapsed: float, held: float, delay: float,
                  derailed: bool = False) -> str:
        """The text line: mechanism, elapsed time, time held, the delay the hold has cost."""
        name = f"{label} lam={lam:.2f}" if label == "knob" else label
        line = f"{name}   t {elapsed:5.1f} s   held {held:4.1f} s   delay {delay:+5.1f} s"
        return line + ("   DERAILED" if derailed else "")

    def _draw_trail(self, p) -> None:
        """Appends ``p`` to the trail. The trail is sent in pieces of :data:`TRAIL_PIECE` segments:
        only the last piece changes, so a publish costs the same however long the trail is (the
        view keeps only that piece). Past ``max_trail`` points the oldest pieces are deleted."""
        self._trail.append(p)
        self._trail_points += 1
        segments = self._trail_points - 1
        if segments < 1:
            return
        piece = (segments - 1) // TRAIL_PIECE
        self._meshcat.SetLine(f"{PREFIX}/trail/{piece}", np.asfortranarray(np.array(self._trail).T), 4.0,
                              TRAIL_COLOUR)
        if segments % TRAIL_PIECE == 0:                             # the piece is full: the next starts here
            self._trail = [p]
            oldest = piece - self._max_trail // TRAIL_PIECE
            if oldest >= 0:
                self._meshcat.Delete(f"{PREFIX}/trail/{oldest}")

    def _initialize(self, context):
        self.clear()
        self._meshcat.Delete(f"{PREFIX}/trail")
        return self._publish(context)

    def _publish(self, context):
        m, emb, lay = self._meshcat, self._embedding, self._layout
        x = self._position.Eval(context)
        h = self._weights.Eval(context)
        index, lam = self._selection.Eval(context)
        index = int(np.clip(round(index), 0, len(self._labels) - 1))
        elapsed, held_time, delay = self._clock.Eval(context)
        held = bool(self._held.Eval(context)[0] > 0.5)
        grab = self._grab.Eval(context)
        push = self._push.Eval(context)
        p = emb.point(x)
        if self._trail_points and context.get_time() < self._sent.get("t", -np.inf):
            self.clear()
            m.Delete(f"{PREFIX}/trail")
        self._sent["t"] = context.get_time()
        self._draw_trail(p)
        if emb.n_dims == 2:
            m.SetTransform(f"{PREFIX}/point", RigidTransform(p))
        self._set_visible(f"{PREFIX}/hand", held)
        if held:
            m.SetTransform(f"{PREFIX}/hand", RigidTransform(emb.point(grab)))
        pushing = bool(np.any(push))
        self._set_visible(f"{PREFIX}/push", pushing)
        if pushing:
            tip = p + lay.push_length * emb.vector(push) / 30.0
            m.SetLine(f"{PREFIX}/push", np.asfortranarray(np.column_stack([p, tip])), 6.0, PUSH_COLOUR)
            self._sent[f"{PREFIX}/push"] = True
        for i, hi in enumerate(h):
            height = lay.bar_height * max(round(float(hi), 2), 1e-3)        # 1 %: what the eye sees
            path = f"{PREFIX}/bars/bar/{i}"
            if self._sent.get(path) != height:
                m.SetTransform(path, RigidTransform(self._bar_rotation, self._bar_feet[i] + 0.5 * height * self._up))
                m.SetProperty(f"{path}/box", "scale", [1.0, 1.0, height])
                self._sent[path] = height
        pressed = np.zeros(0)
        if self._pressed is not None:
            pressed = self._pressed.Eval(context)
            for name, on in zip(self._buttons.names, pressed):
                path = f"{PREFIX}/lights/{name}"
                was = self._sent.get(path, False)
                self._set_visible(path, bool(on > 0.5))
                if on > 0.5 and not was and self._notes is not None:
                    self._notes.play(name)
        derailed = False
        if self._derailed is not None:
            derailed = bool(self._derailed.Eval(context)[0] > 0.5)
            path = f"{PREFIX}/derailment"
            if derailed and not self._sent.get(path, False):
                s = float(self._train.Eval(context)[0])
                m.SetTransform(path, RigidTransform(self._track.position(s) + [0.0, 0.0, 0.03]))
            self._set_visible(path, derailed)
        label = self._labels[index]
        if context.get_time() >= self._text_time + self.text_period - 1e-9:
            text = self.text_line(label, lam, elapsed, held_time, delay, derailed)
            if text != self._sent.get("text"):
                self._text.draw(m, f"{PREFIX}/text", text)
                self._sent["text"] = text
            self._text_time = context.get_time()
        frame = LiveFrame(t=context.get_time(), position=np.array(x), held=held, grab_point=np.array(grab),
                          weights=np.array(h), selection=index, label=label, lam=float(lam),
                          held_time=float(held_time), delay=float(delay), pressed=np.array(pressed),
                          derailed=derailed, push_force=np.array(push))
        for listener in self._listeners:
            listener(frame)
        return EventStatus.Succeeded()
