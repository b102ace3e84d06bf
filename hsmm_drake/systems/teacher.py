"""Kinesthetic teaching: a person guides the gravity-compensated WAM through the task.

In section IV of the paper, each task is shown twice by kinesthetic teaching: a person moves the
gravity-compensated arm through the task, and each demonstration is the recorded 3-D path of the
end effector.

Here the controller is off (gravity compensation only) and the teacher's hand is a spring-damper
that pulls the end-effector point E along a reference path and grips the tool's orientation:

    F = k (p_ref(t) - p_E) + c (v_ref(t) - v_E),    T = k_R e_R - d_R w_E,

where p_ref is a C2 cubic spline from the start position through the via points of a
:class:`TeacherPath` (at rest at both ends), e_R = vee(skew(R_0 R^T)) keeps the orientation
R_0 the tool had at the start. Each demonstration varies the via points and the segment
durations randomly, as two human demonstrations differ. This module holds the path (data), the
reference and the hand (a LeafSystem); :class:`hsmm_drake.scenes.teacher.KinestheticTeacher`
runs the demonstrations on the WAM station and returns them as the learning takes them.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.framework import AbstractParameterIndex, LeafSystem, ValueProducer
from pydrake.trajectories import PiecewisePolynomial

from hsmm_drake.models import find_frame
from hsmm_drake.systems._forces import forces_at_point


@dataclass
class TeacherPath:
    """The path a teacher shows: via points (world, m) reached at given times (s)."""

    via_points: list[list[float]]
    """(P, 3) points visited after the start position of the end effector."""
    times: list[float]
    """(P,) arrival times, strictly increasing, the first > 0."""
    position_noise: float = 0.01
    """Std (m) of the per-demonstration displacement of each via point."""
    timing_noise: float = 0.08
    """Relative std of each segment's duration between demonstrations (clipped at +-3 std)."""
    rest: float = 0.3
    """Time (s) the hand rests at the last point before the recording stops."""

    def validate(self) -> None:
        points, times = np.asarray(self.via_points, float), np.asarray(self.times, float)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
            raise ValueError(f"via_points must be a (P, 3) array, got shape {points.shape}")
        if times.shape != (len(points),):
            raise ValueError(f"times needs one value per via point ({len(points)}), got "
                             f"shape {times.shape}")
        if not (np.all(np.isfinite(points)) and np.all(np.isfinite(times))):
            raise ValueError("via_points and times must be finite")
        if times[0] <= 0 or np.any(np.diff(times) <= 0):
            raise ValueError(f"times must be strictly increasing and start > 0, got {self.times}")
        if not (0 <= self.timing_noise < 1 / 3 and self.position_noise >= 0 and self.rest >= 0):
            raise ValueError("need 0 <= timing_noise < 1/3, position_noise >= 0, rest >= 0")


class Reference:
    """p_ref(t), v_ref(t): a cubic spline at rest at both ends, held after its end."""

    def __init__(self, times, points):
        times = np.asarray(times, float)
        points = np.asarray(points, float)
        self._spline = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            times, points.T, np.zeros((3, 1)), np.zeros((3, 1)))
        self._velocity = self._spline.derivative(1)
        self.start_time, self.end_time = float(times[0]), float(times[-1])

    def position(self, t: float) -> np.ndarray:
        return self._spline.value(min(max(t, self.start_time), self.end_time))[:, 0]

    def velocity(self, t: float) -> np.ndarray:
        if t <= self.start_time or t >= self.end_time:
            return np.zeros(3)
        return self._velocity.value(t)[:, 0]

    def positions(self, times) -> np.ndarray:
        """(N, 3) positions at ``times``."""
        return np.array([self.position(t) for t in times])


RECOVERIES = ("catch_up", "resume")


@dataclass
class TeacherHold:
    """Someone holds the teacher's hand for a while; then the teacher shows how the task recovers.

    ``"resume"``: the teacher carries on from where the hand was stopped, the rest of the task
    delayed by the hold (a train on its track). ``"catch_up"``: the teacher returns to the task's
    schedule, moving within ``catch_up_time`` from where the hand was stopped to where the task
    should be by then (a melody keeps its rhythm), skipping what lies between.
    """

    start: float
    """Time (s) of the demonstration at which the hand is held."""
    duration: float = 1.1
    """How long (s) it is held (the paper's robot holds lasted 1.1 +- 0.1 s)."""
    recover: str = "catch_up"
    catch_up_time: float = 0.4
    """catch_up: how long (s) the teacher takes to rejoin the schedule."""

    def validate(self) -> None:
        for name in ("start", "duration", "catch_up_time"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value) and value >= 0):
                raise ValueError(f"TeacherHold.{name} must be a finite number >= 0, got {value!r}")
        if self.duration <= 0:
            raise ValueError(f"TeacherHold.duration must be > 0, got {self.duration!r}")
        if self.recover not in RECOVERIES:
            raise ValueError(f"TeacherHold.recover must be one of {RECOVERIES}, got {self.recover!r}")


class HeldReference:
    """A :class:`Reference` held still over [start, start + duration), then resumed or caught up."""

    def __init__(self, reference: Reference, hold: TeacherHold):
        hold.validate()
        self._reference, self._hold = reference, hold
        self.start_time = reference.start_time
        self.end_time = reference.end_time + (hold.duration if hold.recover == "resume" else 0.0)

    def position(self, t: float) -> np.ndarray:
        ref, h = self._reference, self._hold
        release = h.start + h.duration
        if t < h.start:
            return ref.position(t)
        held = ref.position(h.start)
        if t < release:
            return held
        if h.recover == "resume":
            return ref.position(t - h.duration)
        s = 1.0 if h.catch_up_time <= 0 else min(1.0, (t - release) / h.catch_up_time)
        s = s * s * (3.0 - 2.0 * s)                        # smoothstep: at rest on both ends
        return (1.0 - s) * held + s * ref.position(t)

    def velocity(self, t: float, dt: float = 1e-4) -> np.ndarray:
        return (self.position(t + dt) - self.position(t - dt)) / (2.0 * dt)

    def positions(self, times) -> np.ndarray:
        return np.array([self.position(t) for t in times])


class GuidingHand(LeafSystem):
    """The teacher's hand on the end effector (a spatial-force source for the plant).

    Input ports: body_poses, body_spatial_velocities (from the scene plant).
    Output ports: spatial_forces (``list[ExternallyAppliedSpatialForce]``), force (3).
    Parameter: the :class:`Reference` to follow (set per context with :meth:`set_reference`;
    without one the hand applies no force). State: the grip orientation, set at initialization.
    """

    def __init__(self, plant: MultibodyPlant, end_effector_frame: str | Frame,
                 stiffness: float = 2000.0, damping: float = 60.0,
                 rotational_stiffness: float = 3.0, rotational_damping: float = 0.1):
        super().__init__()
        if not (stiffness > 0 and damping >= 0 and rotational_stiffness >= 0
                and rotational_damping >= 0):
            raise ValueError("hand gains must be >= 0 (stiffness > 0)")
        frame = (end_effector_frame if isinstance(end_effector_frame, Frame)
                 else find_frame(plant, end_effector_frame))
        self._body = frame.body().index()
        self._i = int(self._body)
        X_BE = frame.GetFixedPoseInBodyFrame()
        self._p_BE = X_BE.translation().copy()
        self._R_BE = X_BE.rotation().matrix().copy()
        self._k, self._c = float(stiffness), float(damping)
        self._kr, self._dr = float(rotational_stiffness), float(rotational_damping)
        self._poses_port = self.DeclareAbstractInputPort(
            "body_poses",
            AbstractValue.Make(plant.get_body_poses_output_port().Allocate().get_value()))
        self._velocities_port = self.DeclareAbstractInputPort(
            "body_spatial_velocities",
            AbstractValue.Make(plant.get_body_spatial_velocities_output_port().Allocate()
                               .get_value()))
        self._reference = self.DeclareAbstractParameter(AbstractValue.Make(None))
        self._grip = self.DeclareDiscreteState(np.eye(3).ravel())
        self.DeclareInitializationDiscreteUpdateEvent(self._latch_grip)
        self._wrench = self.DeclareCacheEntry(
            "wrench", ValueProducer(allocate=AbstractValue.Make(np.zeros(6)).Clone,
                                    calc=self._calc_wrench),
            prerequisites_of_calc={self.time_ticket(), self.xd_ticket(),
                                   self.abstract_parameter_ticket(
                                       AbstractParameterIndex(self._reference)),
                                   self.input_port_ticket(self._poses_port.get_index()),
                                   self.input_port_ticket(self._velocities_port.get_index())})
        self._forces_port = self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial_forces, prerequisites_of_calc={self._wrench.ticket()})
        self._force_port = self.DeclareVectorOutputPort(
            "force", 3, lambda context, output: output.SetFromVector(
                self._wrench.Eval(context)[3:]),
            prerequisites_of_calc={self._wrench.ticket()})

    def set_reference(self, context, reference: Reference | None) -> None:
        """Sets the path the hand follows in ``context`` (this system's context)."""
        context.get_mutable_abstract_parameter(self._reference).set_value(reference)

    def get_reference(self, context) -> Reference | None:
        return context.get_abstract_parameter(self._reference).get_value()

    def get_spatial_forces_output_port(self):
        return self._forces_port

    def get_force_output_port(self):
        return self._force_port

    def _pose(self, context):
        X_WB = self._poses_port.Eval(context)[self._i]
        R_WB = X_WB.rotation().matrix()
        return X_WB.translation() + R_WB @ self._p_BE, R_WB @ self._R_BE, R_WB

    def _latch_grip(self, context, discrete_state):
        _, R_WE, _ = self._pose(context)
        discrete_state.set_value(self._grip, R_WE.ravel())

    def _calc_wrench(self, context, abstract_value):
        reference = self.get_reference(context)
        wrench = np.zeros(6)
        if reference is not None:
            t = context.get_time()
            p, R, R_WB = self._pose(context)
            V_WB = self._velocities_port.Eval(context)[self._i]
            w = V_WB.rotational()
            v = V_WB.translational() + np.cross(w, R_WB @ self._p_BE)
            wrench[3:] = (self._k * (reference.position(t) - p)
                          + self._c * (reference.velocity(t) - v))
            S = context.get_discrete_state(self._grip).get_value().reshape(3, 3) @ R.T
            e_R = 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])
            wrench[:3] = self._kr * e_R - self._dr * w
        abstract_value.set_value(wrench)

    def _calc_spatial_forces(self, context, output):
        wrench = self._wrench.Eval(context)
        output.set_value(forces_at_point(self._body, self._p_BE, wrench[3:], wrench[:3]))
