"""The model railway of section IV: the track as data and its centreline.

The second WAM task of the paper is to guide a model train along its track and over a bridge;
when the arm cuts a corner the train leaves the rails. This module holds the track as data
(:class:`TrackSpec`: a plan view made of straight pieces and circular arcs, plus a bridge
profile along one straight piece) and evaluates its centreline in Python (:class:`RailwayTrack`);
:mod:`hsmm_drake.railway.urdf` writes the Drake URDF of the track and train from the same
spec, so the monitor and the experiments measure deviations against exactly the curve the
simulated train runs on. ``models/railway/track.urdf`` is generated from
:data:`DEFAULT_TRACK`; regenerate it with ``python -m hsmm_drake.railway``. Placing the track
in the WAM scene (its directives) is :mod:`hsmm_drake.scenes.railway_task`'s.

Physical model (and why)
------------------------
A ``CurvilinearJoint`` in Drake 1.51.1 moves a frame along a *planar* curve (line segments and
circular arcs in the plane normal to ``plane_normal``). A single such curve cannot both turn in
the table plane and climb a bridge, and putting the bridge in a vertical plane would leave the
curves of the layout unmodelled. The train is therefore carried by two joints in series:

    track --(CurvilinearJoint "track_joint", table plane)--> guide --(prismatic z "car_lift")--> car

- ``track_joint`` (q = arc length s in [0, L]) stands for the wheel flanges: it keeps the car on
  the rails laterally and turns it with the curves. It is exact and lossless apart from a small
  viscous damping (rolling resistance). Its lateral reaction is what the flanges would carry;
  :mod:`hsmm_drake.systems.track_monitor` compares it with Nadal's flange-climb limit to decide
  when a real train would have derailed (the kinematic joint itself never lets go).
- ``car_lift`` (z >= 0) is the vertical freedom of a real car: the wheels *rest* on the rails
  under gravity, they are not clamped to them. On the plain track the car sits on the joint's
  lower limit (rail top); on the bridge it is carried by contact between a wheel sphere under
  the car and the rail-top surfaces of the bridge (inclined and flat collision boxes whose top
  faces are exactly the height profile h(s)). Pulling the car up the ramp costs m g sin(theta),
  as on a real grade, and lifting it harder than its weight raises it off the rails.

This is the most physical of the options that work in 1.51.1: gravity, grade resistance and
wheel unloading come out of the simulation instead of a tuned spring, the track is one
self-contained URDF (no extra force system to wire), and the car's position along the track is
still a single exact coordinate. The price: the car stays level on the ramps (no pitch DOF) and
rides a single central support point, so its height follows h(s) to within the contact
penetration (< 0.5 mm) and the wheel-radius rounding at the ramp kinks.

Geometry of :data:`DEFAULT_TRACK`
---------------------------------
Track frame T: origin on the table surface at the start of the centreline, x along the initial
heading, z up; the centreline runs on the rail tops, ``rail_height`` = 10 mm above the table.
A U-shaped open layout (total 0.951 m): 0.06 m straight, a 90 deg left curve of radius 0.15 m,
a 0.36 m straight carrying the bridge (0.13 m ramp up, 0.06 m deck 35 mm high, 0.13 m ramp
down, grade 15.1 deg), a second 90 deg left curve of radius 0.15 m and a 0.06 m straight.
``models/scenes/railway.dmd.yaml`` welds T to the table at (-0.03, -0.33, 0.75) (world, no
rotation): the layout spans x in [-0.03, 0.18], y in [-0.33, 0.33], the bridge crosses y = 0 at
x = 0.18 and the coupling point the hand holds runs at z = 0.81 ... 0.845 m.
"""

from __future__ import annotations

import bisect
import functools
import math
from dataclasses import dataclass, field
from typing import Sequence, Union

import numpy as np
from pydrake.math import RigidTransform

from hsmm_drake.models import PACKAGE_NAME

TRACK_URL = f"package://{PACKAGE_NAME}/railway/track.urdf"
"""The generated track + train URDF (model name ``railway``)."""

RAILWAY_SCENE_URL = f"package://{PACKAGE_NAME}/scenes/railway.dmd.yaml"
"""Directives placing the track on the table (process after ``wam_on_table.dmd.yaml``)."""

MODEL_NAME = "railway"
TRACK_BODY = "track"
GUIDE_BODY = "guide"
CAR_BODY = "car"
COUPLING_FRAME = "coupling"
TRACK_JOINT = "track_joint"
LIFT_JOINT = "car_lift"

_UP = np.array([0.0, 0.0, 1.0])


# --------------------------------------------------------------------------------------------
# The definition: plan pieces, bridge, car.
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class LineSegment:
    """A straight piece of the plan view."""

    length: float


@dataclass(frozen=True)
class CircularArc:
    """A circular piece of the plan view; ``angle`` > 0 turns left (CCW seen from above)."""

    radius: float
    angle: float

    @property
    def length(self) -> float:
        return self.radius * abs(self.angle)


Piece = Union[LineSegment, CircularArc]


@dataclass(frozen=True)
class Bridge:
    """A rise and fall of the rails on one straight piece: ramp up, flat deck, ramp down."""

    start: float
    """Arc length (m) where the up-ramp begins."""
    ramp_length: float
    """Plan length (m) of each ramp."""
    deck_length: float
    """Plan length (m) of the flat deck."""
    height: float
    """Rise (m) of the deck above the plain track."""

    @property
    def end(self) -> float:
        return self.start + 2 * self.ramp_length + self.deck_length

    @property
    def grade(self) -> float:
        """Ramp angle (rad)."""
        return math.atan2(self.height, self.ramp_length)

    def knots(self) -> np.ndarray:
        """The profile h(s) as (4, 2) knots (s, h); h is linear between them, 0 outside."""
        s0, r, d, h = self.start, self.ramp_length, self.deck_length, self.height
        return np.array([[s0, 0.0], [s0 + r, h], [s0 + r + d, h], [s0 + 2 * r + d, 0.0]])


@dataclass(frozen=True)
class CarSpec:
    """The train: one car (a box) on a single central wheel support, coupling on its roof."""

    mass: float = 0.3
    """kg; with the guide's 1e-4 kg this is the weight the rails carry."""
    length: float = 0.10
    width: float = 0.05
    body_height: float = 0.04
    """Height (m) of the car body box."""
    clearance: float = 0.01
    """Height (m) of the body's underside above the rail top."""
    wheel_radius: float = 0.008
    """Radius (m) of the support sphere (collision) and of the drawn wheels."""
    wheel_friction: float = 0.02
    """Friction coefficient of the support sphere on the bridge (rolling, so small)."""

    @property
    def coupling_height(self) -> float:
        """Height (m) of the coupling point (roof centre) above the rail top."""
        return self.clearance + self.body_height


@dataclass(frozen=True)
class TrackSpec:
    """An open (non-periodic) model railway: plan pieces from the track-frame origin along +x,
    a bridge on one straight piece, the train car, and the drawing dimensions."""

    pieces: tuple[Piece, ...]
    bridge: Bridge
    car: CarSpec = field(default_factory=CarSpec)
    damping: float = 0.05
    """Viscous damping (N s/m) along the track (rolling resistance of the train)."""
    gauge: float = 0.032
    """Distance (m) between the rail centres."""
    rail_height: float = 0.010
    """Height (m) of the rail tops (the centreline) above the track frame (table surface)."""
    sleeper_spacing: float = 0.025
    arc_chord_angle: float = math.radians(7.5)
    """Largest angle (rad) of the chords that draw the rails on arcs."""

    def __post_init__(self):
        if not self.pieces:
            raise ValueError("a track needs at least one piece")
        for i, p in enumerate(self.pieces):
            if isinstance(p, LineSegment):
                if not p.length > 0:
                    raise ValueError(f"piece {i}: line length must be positive, got {p.length}")
            elif isinstance(p, CircularArc):
                if not (p.radius > 0 and p.angle != 0 and abs(p.angle) < 2 * math.pi):
                    raise ValueError(f"piece {i}: arc needs radius > 0 and 0 < |angle| < 2 pi")
            else:
                raise ValueError(f"piece {i}: expected LineSegment or CircularArc, got {p!r}")
        b = self.bridge
        if not (b.ramp_length > 0 and b.deck_length >= 0 and b.height > 0):
            raise ValueError("bridge needs ramp_length > 0, deck_length >= 0, height > 0")
        i = self.piece_index(b.start)
        s0 = self.piece_starts[i]
        if not (isinstance(self.pieces[i], LineSegment) and b.start >= s0
                and b.end <= s0 + self.pieces[i].length):
            raise ValueError(f"the bridge [{b.start}, {b.end}] must lie on one straight piece")
        if not (self.damping >= 0 and self.gauge > 0 and self.rail_height > 0):
            raise ValueError("need damping >= 0, gauge > 0, rail_height > 0")
        c = self.car
        if not (c.mass > 0 and c.length > 0 and c.width > 0 and c.body_height > 0
                and c.wheel_radius > 0 and c.clearance >= 0 and c.wheel_friction >= 0):
            raise ValueError("car dimensions and mass must be positive")

    # ---- plan view ---------------------------------------------------------------------

    @functools.cached_property
    def piece_starts(self) -> np.ndarray:
        """Arc length at the start of each piece."""
        return np.concatenate([[0.0], np.cumsum([p.length for p in self.pieces])[:-1]])

    @functools.cached_property
    def _start_poses(self) -> list[tuple[np.ndarray, float]]:
        """(plan point, heading) at the start of each piece, in the track frame."""
        poses, p, psi = [], np.zeros(2), 0.0
        for piece in self.pieces:
            poses.append((p.copy(), psi))
            p, psi = _plan_point(piece, p, psi, piece.length)
        return poses

    @property
    def length(self) -> float:
        return float(sum(p.length for p in self.pieces))

    def piece_index(self, s: float) -> int:
        """Index of the piece holding arc length s (clamped to the track)."""
        return min(max(bisect.bisect_right(self._piece_start_list, s) - 1, 0), len(self.pieces) - 1)

    @functools.cached_property
    def _piece_start_list(self) -> list[float]:
        return [float(x) for x in self.piece_starts]

    @functools.cached_property
    def _length(self) -> float:
        return self.length

    @functools.cached_property
    def _knot_list(self) -> list[tuple[float, float]]:
        return [(float(a), float(h)) for a, h in self.bridge.knots()]

    @functools.cached_property
    def _knot_s(self) -> list[float]:
        return [a for a, _ in self._knot_list]

    def _plan_floats(self, s: float) -> tuple[float, float, float, float]:
        """(x, y, psi, kappa) of the plan view at arc length s (clamped), in plain floats: the
        monitor evaluates it at every update."""
        s = min(max(float(s), 0.0), self._length)
        i = self.piece_index(s)
        (px, py), psi0 = self._start_poses[i]
        u = s - self._piece_start_list[i]
        piece = self.pieces[i]
        if isinstance(piece, LineSegment):
            return px + u * math.cos(psi0), py + u * math.sin(psi0), psi0, 0.0
        r = math.copysign(piece.radius, piece.angle)        # signed radius
        psi = psi0 + u / r
        return (px - r * math.sin(psi0) + r * math.sin(psi),
                py + r * math.cos(psi0) - r * math.cos(psi), psi, 1.0 / r)

    def plan(self, s: float) -> tuple[np.ndarray, float, float]:
        """(x, y) point, heading psi and signed curvature of the plan view at arc length s."""
        x, y, psi, kappa = self._plan_floats(s)
        return np.array([x, y]), psi, kappa

    # ---- bridge profile ----------------------------------------------------------------

    def _profile(self, s: float) -> tuple[float, float]:
        """(h(s), dh/ds): bridge height and grade (the right derivative at the knots)."""
        k = self._knot_list
        if not k[0][0] <= s < k[-1][0]:
            return 0.0, 0.0
        j = bisect.bisect_right(self._knot_s, s) - 1
        (s0, h0), (s1, h1) = k[j], k[j + 1]
        grade = (h1 - h0) / (s1 - s0)
        return h0 + grade * (s - s0), grade

    def height(self, s: float) -> float:
        """Bridge height h(s) above the plain track (0 off the bridge)."""
        return self._profile(float(s))[0]

    def grade(self, s: float) -> float:
        """dh/ds (the right derivative at the knots)."""
        return self._profile(float(s))[1]

    # ---- 3-D centreline in the track frame ----------------------------------------------

    def geometry(self, s: float) -> np.ndarray:
        """(4, 3): centreline point (rail-top centre), unit tangent t (3-D, along the grade),
        lateral n (horizontal, to the left) and rail normal b = t x n (perpendicular to t,
        upward) at s, track frame; one pass for the per-update needs of the monitor."""
        x, y, psi, _ = self._plan_floats(s)
        h, g = self._profile(min(max(float(s), 0.0), self._length))
        c, si = math.cos(psi), math.sin(psi)
        w = 1.0 / math.hypot(1.0, g)
        return np.array([[x, y, self.rail_height + h],
                         [c * w, si * w, g * w],
                         [-si, c, 0.0],
                         [-g * c * w, -g * si * w, w]])

    def position(self, s: float) -> np.ndarray:
        """Centreline point (rail-top centre) at arc length s, track frame."""
        return self.geometry(s)[0]

    def frame(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit tangent t (3-D, along the grade), lateral n (horizontal, to the left) and
        rail normal b = t x n (perpendicular to t, upward) at s, track frame."""
        _, t, n, b = self.geometry(s)
        return t, n, b

    def project(self, xy: Sequence[float]) -> float:
        """Arc length of the plan-view point nearest to the (x, y) of a track-frame point."""
        q = np.asarray(xy, float)[:2]
        best, best_s = np.inf, 0.0
        for i, (piece, (p0, psi0)) in enumerate(zip(self.pieces, self._start_poses)):
            if isinstance(piece, LineSegment):
                d = np.array([math.cos(psi0), math.sin(psi0)])
                u = float(np.clip((q - p0) @ d, 0.0, piece.length))
            else:
                sgn = math.copysign(1.0, piece.angle)
                c = p0 + piece.radius * sgn * np.array([-math.sin(psi0), math.cos(psi0)])
                r = q - c
                # Angle swept from the start radius, in the direction of travel.
                a0 = math.atan2(p0[1] - c[1], p0[0] - c[0])
                a = math.atan2(r[1], r[0])
                swept = ((a - a0) * sgn) % (2 * math.pi)
                total = abs(piece.angle)
                if swept > total:  # outside the arc: the nearer end
                    swept = total if swept - total < 2 * math.pi - swept else 0.0
                u = swept * piece.radius
            point, _ = _plan_point(piece, p0, psi0, u)
            dist = float(np.sum((point - q) ** 2))
            if dist < best:
                best, best_s = dist, self.piece_starts[i] + u
        return float(best_s)


def _plan_point(piece: Piece, p0: np.ndarray, psi0: float, u: float) -> tuple[np.ndarray, float]:
    """Plan point and heading a distance u into ``piece`` that starts at (p0, psi0)."""
    if isinstance(piece, LineSegment):
        return p0 + u * np.array([math.cos(psi0), math.sin(psi0)]), psi0
    sgn = math.copysign(1.0, piece.angle)
    r = piece.radius
    psi = psi0 + sgn * u / r
    centre = p0 + r * sgn * np.array([-math.sin(psi0), math.cos(psi0)])
    return centre + r * sgn * np.array([math.sin(psi), -math.cos(psi)]), psi


DEFAULT_TRACK = TrackSpec(
    pieces=(
        LineSegment(0.06),
        CircularArc(0.15, math.pi / 2),
        LineSegment(0.36),
        CircularArc(0.15, math.pi / 2),
        LineSegment(0.06),
    ),
    bridge=Bridge(start=0.06 + 0.15 * math.pi / 2 + 0.02, ramp_length=0.13, deck_length=0.06,
                  height=0.035),
)
"""The track of the experiment (see the module docstring for its numbers)."""

DEFAULT_PLACEMENT = (-0.03, -0.33, 0.75)
"""Where ``railway.dmd.yaml`` welds the track frame (world, no rotation; a test checks it)."""


# --------------------------------------------------------------------------------------------
# The centreline in the world.
# --------------------------------------------------------------------------------------------

class RailwayTrack:
    """A :class:`TrackSpec` placed in the world (pose X_WT of its track frame)."""

    def __init__(self, spec: TrackSpec = DEFAULT_TRACK, X_WT: RigidTransform | None = None):
        self.spec = spec
        self.X_WT = RigidTransform() if X_WT is None else RigidTransform(X_WT)
        self._R = self.X_WT.rotation().matrix()
        self._p = self.X_WT.translation()
        self._X_TW = self.X_WT.inverse()
        self._coupling_offset = self._R @ (spec.car.coupling_height * _UP)
        self._identity = bool(np.array_equal(self._R, np.eye(3)))

    @classmethod
    def from_plant(cls, plant, spec: TrackSpec = DEFAULT_TRACK,
                   model: str = MODEL_NAME) -> "RailwayTrack":
        """Reads the track frame's pose from a finalized plant (the track body must be welded
        to the world)."""
        if not plant.HasModelInstanceNamed(model):
            raise ValueError(f"the plant has no model instance {model!r} (the railway)")
        instance = plant.GetModelInstanceByName(model)
        if not plant.HasBodyNamed(TRACK_BODY, instance):
            raise ValueError(f"model {model!r} has no body {TRACK_BODY!r}")
        body = plant.GetBodyByName(TRACK_BODY, instance)
        if not plant.IsAnchored(body):
            raise ValueError(f"the railway's {TRACK_BODY!r} body is not welded to the world")
        X_WT = plant.EvalBodyPoseInWorld(plant.CreateDefaultContext(), body)
        return cls(spec, X_WT)

    @property
    def length(self) -> float:
        return self.spec.length

    def geometry(self, s: float) -> np.ndarray:
        """(5, 3) in world: centreline point, t, n, b (see :meth:`TrackSpec.geometry`) and the
        coupling point (where the hand grips a car that sits on the rails at s)."""
        g = np.empty((5, 3))
        g[:4] = self.spec.geometry(s)
        if not self._identity:
            g[:4] = g[:4] @ self._R.T
        g[0] += self._p
        g[4] = g[0] + self._coupling_offset
        return g

    def position(self, s: float) -> np.ndarray:
        """World centreline point (rail-top centre) at arc length s."""
        return self.geometry(s)[0]

    def coupling_point(self, s: float) -> np.ndarray:
        """Where the coupling (the hand's grip) is when the car sits on the rails at s."""
        return self.geometry(s)[4]

    def frame(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World tangent, lateral (left) and rail-normal (up) unit vectors at s."""
        _, t, n, b, _ = self.geometry(s)
        return t, n, b

    def tangent(self, s: float) -> np.ndarray:
        return self.frame(s)[0]

    def project(self, p_W: Sequence[float]) -> float:
        """Arc length of the centreline point nearest (in plan) to the world point p_W."""
        return self.spec.project(self._X_TW @ np.asarray(p_W, float))

    def sample(self, num: int = 200, coupling: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(s (num,), points (num, 3)) along the centreline, or along the coupling path."""
        s = np.linspace(0.0, self.length, num)
        f = self.coupling_point if coupling else self.position
        return s, np.array([f(si) for si in s])
