"""External forces on the end effector: a person holding it, pushing it, resisting it, or moving it.

The forces reach the plant through its applied-spatial-force input only; neither the controller
nor the weighter sees them, exactly as in the paper, where the user "temporarily holds the
end-effector of the robot" and the robot does not detect the perturbation.

- ``hold`` on [start, start + duration): the hand grabs the end-effector point E where it is at
  ``start`` (the anchor p_a, kept in discrete state) and holds it with a stiff spring-damper,
  F = k (p_a - p_E) - c v_E.
- ``push`` on [start, start + duration): a constant force F = magnitude * direction / |direction|.
- ``slow_down`` on [start, start + duration): a viscous drag, F = -c v_E (a person resisting the
  motion), with c = ``damping``.
- ``displacement`` on [start, start + duration): the hand grabs E where it is at ``start`` (p_a,
  latched as for a hold) and moves it along a straight line to p_a + ``offset``, at constant
  speed over the duration, with the hold's spring-damper, F = k (p_a + r(t) offset - p_E) - c v_E,
  r(t) = (t - start) / duration; then it lets go. A hold is a displacement with a zero offset.

Forces of simultaneous perturbations add up; holds and displacements (one hand) must not overlap.
"""

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.framework import LeafSystem, ValueProducer

from hsmm_drake.models import find_frame
from hsmm_drake.systems._forces import forces_at_point

KINDS = ("hold", "push", "slow_down", "displacement")
ANCHORED = ("hold", "displacement")
"""The kinds in which a hand grabs the end effector (at most one at a time)."""


@dataclass
class PerturbationConfig:
    """One perturbation of the end effector (SI units; loadable from YAML)."""

    kind: str = "hold"
    """"hold" (a hand anchors the end effector), "push" (a constant force), "slow_down" (a
    viscous drag) or "displacement" (a hand moves the end effector by ``offset``, then lets go)."""
    start: float = 0.0
    """Time (s) the perturbation begins."""
    duration: float = 1.0
    """How long (s) it lasts."""
    stiffness: float = 5000.0
    """hold, displacement: spring constant k (N/m) of the hand."""
    damping: float = 40.0
    """hold, displacement: damping c (N s/m) of the hand; slow_down: the drag coefficient."""
    direction: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0])
    """push: direction of the force in world (normalized internally)."""
    magnitude: float = 0.0
    """push: force magnitude (N)."""
    offset: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    """displacement: where the hand takes the end effector, from where it is at ``start`` (m,
    world)."""

    @property
    def end(self) -> float:
        return self.start + self.duration


def validate_perturbations(perturbations: Sequence[PerturbationConfig]) -> None:
    """Raises ValueError naming the first bad perturbation (kind, interval, gains, overlap)."""
    holds = []
    for i, p in enumerate(perturbations):
        name = f"perturbation {i} ({p.kind!r})"
        if p.kind not in KINDS:
            raise ValueError(f"{name}: unknown kind, expected one of {KINDS}")
        for field_name in ("start", "duration", "stiffness", "damping", "magnitude"):
            value = getattr(p, field_name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise TypeError(f"{name}: {field_name} must be a number, got {type(value).__name__} {value!r}")
            if not np.isfinite(value):
                raise ValueError(f"{name}: {field_name} must be finite, got {value!r}")
        if not (np.isfinite(p.start) and p.start >= 0):
            raise ValueError(f"{name}: start must be a finite time >= 0, got {p.start}")
        if not (np.isfinite(p.duration) and p.duration > 0):
            raise ValueError(f"{name}: duration must be finite and > 0, got {p.duration}")
        if p.kind in ANCHORED:
            if not (np.isfinite(p.stiffness) and np.isfinite(p.damping) and p.stiffness > 0 and p.damping >= 0):
                raise ValueError(f"{name}: needs a finite stiffness > 0 and a finite damping >= 0, got "
                                 f"stiffness {p.stiffness!r}, damping {p.damping!r}")
            offset = np.asarray(p.offset, dtype=float)
            if offset.shape != (3,) or not np.all(np.isfinite(offset)):
                raise ValueError(f"{name}: offset must be a finite 3-vector, got {p.offset}")
            holds.append((p.start, p.end, i))
        elif p.kind == "slow_down":
            if not (np.isfinite(p.damping) and p.damping > 0):
                raise ValueError(f"{name}: slow_down needs damping > 0 (N s/m), got {p.damping}")
        else:
            d = np.asarray(p.direction, dtype=float)
            if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-12:
                raise ValueError(f"{name}: direction must be a nonzero 3-vector, got {p.direction}")
            if not (np.isfinite(p.magnitude) and p.magnitude >= 0):
                raise ValueError(f"{name}: magnitude must be finite and >= 0, got {p.magnitude}")
    holds.sort()
    for (s0, e0, i0), (s1, _, i1) in zip(holds, holds[1:]):
        if s1 < e0:
            raise ValueError(f"hold/displacement intervals of perturbations {i0} and {i1} overlap")


class PerturbationForceSource(LeafSystem):
    """Emits the perturbation force on the end-effector body of the scene plant.

    Input ports:
        body_poses: the plant's ``get_body_poses_output_port()``.
        body_spatial_velocities: the plant's ``get_body_spatial_velocities_output_port()``.
    Output ports:
        spatial_forces: ``list[ExternallyAppliedSpatialForce]`` for the plant's applied spatial
            force input (empty when no perturbation is active).
        force (3): the total force on the end effector, in world (for logging).
    State: one anchor per hold or displacement, latched at the first update at or after its
    start.

    Args:
        plant: the finalized scene plant.
        end_effector_frame: scoped name (``"pusher::tip"``) or frame; the force acts at its
            origin.
        perturbations: the schedule, validated by :func:`validate_perturbations`.
        period: (s) of the update that latches the hold anchors (the control period).
    """

    def __init__(self, plant: MultibodyPlant, end_effector_frame: str | Frame,
                 perturbations: Sequence[PerturbationConfig] = (), period: float = 0.002):
        super().__init__()
        validate_perturbations(perturbations)
        if not period > 0:
            raise ValueError(f"period must be positive, got {period}")
        frame = (end_effector_frame if isinstance(end_effector_frame, Frame)
                 else find_frame(plant, end_effector_frame))
        body = frame.body()
        self._body = body.index()
        self._body_index = int(body.index())
        self._p_BE = frame.GetFixedPoseInBodyFrame().translation().copy()
        self._holds = [p for p in perturbations if p.kind in ANCHORED]
        self._hold_table = np.array([[p.start, p.end, p.stiffness, p.damping]
                                     for p in self._holds]).reshape(-1, 4)
        self._hold_offsets = np.array([np.asarray(p.offset, float) if p.kind == "displacement"
                                       else np.zeros(3) for p in self._holds]).reshape(-1, 3)
        drags = [p for p in perturbations if p.kind == "slow_down"]
        self._drag_table = np.array([[p.start, p.end, p.damping] for p in drags]).reshape(-1, 3)
        pushes = [p for p in perturbations if p.kind == "push"]
        self._push_times = np.array([[p.start, p.end] for p in pushes]).reshape(-1, 2)
        self._push_forces = np.array(
            [p.magnitude * np.asarray(p.direction, float) / np.linalg.norm(p.direction)
             for p in pushes]).reshape(-1, 3)
        self._period = float(period)

        self._poses_port = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make(plant.get_body_poses_output_port().Allocate()
                                             .get_value()))
        self._velocities_port = self.DeclareAbstractInputPort(
            "body_spatial_velocities",
            AbstractValue.Make(plant.get_body_spatial_velocities_output_port().Allocate()
                               .get_value()))
        n_holds = len(self._holds)
        self._anchors = self.DeclareDiscreteState(max(3 * n_holds, 1))
        self._latched = self.DeclareDiscreteState(max(n_holds, 1))
        if n_holds:
            self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._latch_anchors)
        self._force = self.DeclareCacheEntry(
            "force", ValueProducer(allocate=AbstractValue.Make(np.zeros(3)).Clone,
                                   calc=self._calc_force),
            prerequisites_of_calc={self.time_ticket(), self.xd_ticket(),
                                   self.input_port_ticket(self._poses_port.get_index()),
                                   self.input_port_ticket(self._velocities_port.get_index())})
        self._forces_port = self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial_forces, prerequisites_of_calc={self._force.ticket()})
        self._force_port = self.DeclareVectorOutputPort(
            "force", 3, self._calc_force_output, prerequisites_of_calc={self._force.ticket()})

    def get_body_poses_input_port(self):
        return self._poses_port

    def get_body_spatial_velocities_input_port(self):
        return self._velocities_port

    def get_spatial_forces_output_port(self):
        return self._forces_port

    def get_force_output_port(self):
        return self._force_port

    # ------------------------------------------------------------ helpers

    def _point_position(self, context):
        X_WB = self._poses_port.Eval(context)[self._body_index]
        return X_WB.multiply(self._p_BE)

    def _point_velocity(self, context):
        X_WB = self._poses_port.Eval(context)[self._body_index]
        V_WB = self._velocities_port.Eval(context)[self._body_index]
        r = X_WB.rotation().multiply(self._p_BE)
        return V_WB.translational() + np.cross(V_WB.rotational(), r)

    def _active_hold(self, t):
        for i, (start, end, _, _) in enumerate(self._hold_table):
            if start <= t < end:
                return i
        return None

    # ------------------------------------------------------------ callbacks

    def _latch_anchors(self, context, discrete_state):
        i = self._active_hold(context.get_time())
        if i is None or context.get_discrete_state(self._latched).get_value()[i]:
            return
        anchors = context.get_discrete_state(self._anchors).get_value().copy()
        anchors[3 * i:3 * i + 3] = self._point_position(context)
        latched = context.get_discrete_state(self._latched).get_value().copy()
        latched[i] = 1.0
        discrete_state.set_value(self._anchors, anchors)
        discrete_state.set_value(self._latched, latched)

    def _calc_force(self, context, abstract_value):
        t = context.get_time()
        F = np.zeros(3)
        for (start, end), f in zip(self._push_times, self._push_forces):
            if start <= t < end:
                F += f
        for start, end, c in self._drag_table:
            if start <= t < end:
                F -= c * self._point_velocity(context)
        i = self._active_hold(t)
        if i is not None:
            start, end, k, c = self._hold_table[i]
            p = self._point_position(context)
            if context.get_discrete_state(self._latched).get_value()[i]:
                anchor = context.get_discrete_state(self._anchors).get_value()[3 * i:3 * i + 3]
            else:  # the update that latches the anchor runs at this very instant
                anchor = p
            if self._hold_offsets[i].any():    # a displacement: the anchor moves along its offset
                anchor = anchor + (t - start) / (end - start) * self._hold_offsets[i]
            F += k * (anchor - p) - c * self._point_velocity(context)
        abstract_value.set_value(F)

    def _calc_spatial_forces(self, context, output):
        F = self._force.Eval(context)
        output.set_value(forces_at_point(self._body, self._p_BE, F))

    def _calc_force_output(self, context, output):
        output.SetFromVector(self._force.Eval(context))
