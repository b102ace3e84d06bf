"""The hand's grip on the model train, and the judge of whether the train stays on its rails.

:class:`GraspCoupling` is the compliant grasp of the railway task: the end effector holds the
car's ``coupling`` point (its roof centre) through an isotropic spring-damper

    f = k (p_H - p_C) + c (v_H - v_C)        (force on the car at C; -f on the hand at H),

emitted as a pair of equal and opposite ``ExternallyAppliedSpatialForce`` s (no free length is
needed, unlike ``LinearSpringDamper``, and the force is available to the monitor).

:class:`TrackMonitor` measures, at the car's arc length s on the centreline (see
:mod:`hsmm_drake.railway`; t the tangent, n the horizontal normal to the left, b = t x n the
rail normal, up):

- ``deviation`` = [(p_H - q(s)) . n, (p_H - q(s)) . b]: lateral and vertical offset of the hand
  from the coupling path q(s) = centreline(s) + coupling height (the along-track lead or lag
  of the hand is not a deviation);
- ``rail_load`` = [L, U] = [f . n, f . b]: the load the grasp puts on the rails across the track
  (lateral, to the left) and its lifting part (upward);
- ``derailed``: 1 from the first derailment on (latched in discrete state).

Derailment model (Nadal's flange-climb limit)
---------------------------------------------
The rails carry the train's weight W = m g (m = every body on the track joint, 0.3001 kg for
the default train, W = 2.944 N). The vertical wheel load is what the weight and the grasp leave
on the rails, V = W (z . b) - U (W cos(grade) - lift). A wheel flange of angle delta, with
friction mu between flange and rail, starts to climb the rail when the lateral load exceeds

    L / V > lambda = (tan(delta) - mu) / (1 + mu tan(delta))      (Nadal, 1908).

With delta = 65 deg and mu = 0.3 (dry steel on steel, the classic design values) lambda = 1.122,
so the default train derails on level track under a lateral pull of 3.30 N (22 mm of grasp
stretch at the default 150 N/m); it derails as well when the grasp lifts it by more than its
weight (V <= 0: the wheels unload). The criterion must hold for ``min_duration`` (default
10 ms, five updates) before the derailment is declared: a flange needs some travel to climb
the rail head, and a single damper spike should not count (practical derailment criteria,
too, judge L/V over a short window rather than at one instant).

Not included: the centripetal load of the curves (m v^2 / R = 0.02 N at 0.1 m/s on R = 0.15 m)
and overturning. A point load at the roof (0.05 m above the rails, half gauge 0.016 m) would tip
a free car at L = 0.32 W, before the flange climbs; but a hand that grips the car also holds its
roll (the simulated car cannot roll either), so the lateral load ends in the flanges and the
flange-climb limit is the one that applies.

The simulated train stays on its joint whatever the load (the curvilinear joint is
kinematic); the monitor's verdict says where and when a real one would have left the rails.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.systems.framework import EventStatus, LeafSystem

from hsmm_drake.models import find_frame
from hsmm_drake.railway import (CAR_BODY, COUPLING_FRAME, MODEL_NAME, TRACK_JOINT,
                                RailwayTrack)

DEFAULT_HAND = "tool_plate"
"""The WAM's last link (its tool flange, ``wam::tool_plate``); give ``"pusher::tip"`` to grip
at the controlled point of the WAM scenes instead."""


def _frame(plant: MultibodyPlant, name: str, what: str):
    try:
        return find_frame(plant, name)
    except ValueError as err:
        raise ValueError(f"{what}: unknown body or frame {name!r} ({err})") from None


class GraspCoupling(LeafSystem):
    """A hand holding the train car through a spring-damper (see the module docstring).

    Input ports: ``body_poses``, ``body_spatial_velocities`` (the plant's outputs).
    Output ports: ``spatial_forces`` (list of two ``ExternallyAppliedSpatialForce``: f on the
    car at the coupling point, -f on the hand body at the hand point), ``grasp_force`` (3, f in
    world), ``hand_position`` (3, world), ``coupling_position`` (3, world).
    """

    def __init__(self, plant: MultibodyPlant, hand: str = DEFAULT_HAND,
                 car: str = f"{MODEL_NAME}::{COUPLING_FRAME}", stiffness: float = 150.0,
                 damping: float = 3.0):
        """
        Args:
            plant: the finalized scene plant.
            hand: body or frame (scoped ``model::name`` or unique name) the hand grips with;
                the force acts at its origin.
            car: body or frame of the car where it is held (default its ``coupling`` frame).
            stiffness: k (N/m), > 0.
            damping: c (N s/m), >= 0.
        """
        super().__init__()
        if not (np.isfinite(stiffness) and stiffness > 0):
            raise ValueError(f"stiffness must be positive, got {stiffness}")
        if not (np.isfinite(damping) and damping >= 0):
            raise ValueError(f"damping must be non-negative, got {damping}")
        hand_frame = _frame(plant, hand, "hand")
        car_frame = _frame(plant, car, "car")
        if hand_frame.body().index() == car_frame.body().index():
            raise ValueError(f"hand {hand!r} and car {car!r} are on the same body")
        self._k, self._c = float(stiffness), float(damping)
        self._hand_body, self._car_body = hand_frame.body(), car_frame.body()
        self._p_hand = hand_frame.GetFixedPoseInBodyFrame().translation().copy()
        self._p_car = car_frame.GetFixedPoseInBodyFrame().translation().copy()

        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", AbstractValue.Make([SpatialVelocity()]))
        both = {self.input_port_ticket(self._poses.get_index()),
                self.input_port_ticket(self._velocities.get_index())}
        poses = {self.input_port_ticket(self._poses.get_index())}
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial_forces, prerequisites_of_calc=both)
        self.DeclareVectorOutputPort("grasp_force", 3, self._calc_grasp_force,
                                     prerequisites_of_calc=both)
        self.DeclareVectorOutputPort(
            "hand_position", 3,
            lambda ctx, out: out.SetFromVector(self._points(ctx)[0]),
            prerequisites_of_calc=poses)
        self.DeclareVectorOutputPort(
            "coupling_position", 3,
            lambda ctx, out: out.SetFromVector(self._points(ctx)[1]),
            prerequisites_of_calc=poses)

    @property
    def stiffness(self) -> float:
        return self._k

    @property
    def damping(self) -> float:
        return self._c

    def _points(self, context):
        poses = self._poses.Eval(context)
        X_H = poses[int(self._hand_body.index())]
        X_C = poses[int(self._car_body.index())]
        return X_H @ self._p_hand, X_C @ self._p_car, X_H, X_C

    def force(self, context) -> np.ndarray:
        """f (3,): the force of the hand on the car, world frame."""
        p_H, p_C, X_H, X_C = self._points(context)
        V = self._velocities.Eval(context)
        V_H, V_C = V[int(self._hand_body.index())], V[int(self._car_body.index())]
        # Velocities of the grip points: v_Bo + w x (R p_BoQ).
        v_H = V_H.translational() + np.cross(V_H.rotational(), X_H.rotation() @ self._p_hand)
        v_C = V_C.translational() + np.cross(V_C.rotational(), X_C.rotation() @ self._p_car)
        return self._k * (p_H - p_C) + self._c * (v_H - v_C)

    def _calc_grasp_force(self, context, output):
        output.SetFromVector(self.force(context))

    def _calc_spatial_forces(self, context, output):
        f = self.force(context)
        on_car = ExternallyAppliedSpatialForce()
        on_car.body_index = self._car_body.index()
        on_car.p_BoBq_B = self._p_car
        on_car.F_Bq_W = SpatialForce(np.zeros(3), f)
        on_hand = ExternallyAppliedSpatialForce()
        on_hand.body_index = self._hand_body.index()
        on_hand.p_BoBq_B = self._p_hand
        on_hand.F_Bq_W = SpatialForce(np.zeros(3), -f)
        output.set_value([on_car, on_hand])


def nadal_ratio(flange_angle: float, friction: float) -> float:
    """Nadal's limit L/V = (tan(delta) - mu) / (1 + mu tan(delta)), delta in rad."""
    tan = math.tan(flange_angle)
    return (tan - friction) / (1.0 + friction * tan)


# Layout of the "record" discrete state.
_T, _S, _PX, _PY, _PZ, _MAX_DLAT, _MAX_DVERT, _MAX_LAT, _MAX_LIFT, _ONSET = range(10)


class TrackMonitor(LeafSystem):
    """Deviation of the hand from the track, rail loads of the grasp, and derailment.

    Input ports:
        ``body_poses``: the plant's body poses (for the car's position, hence s).
        ``hand_position`` (3): the hand's grip point, world (e.g. ``GraspCoupling``'s
            ``hand_position``); optional: unconnected, ``deviation`` is NaN.
        ``grasp_force`` (3): the grasp's force on the car, world (``GraspCoupling``'s
            ``grasp_force``); optional: unconnected, it is zero.
    Output ports:
        ``deviation`` (2): [lateral, vertical] offset (m) of the hand from the coupling path.
        ``rail_load`` (2): [lateral, lift] (N) load of the grasp across the rails.
        ``derailed`` (1): 0 or 1, latched by a periodic update (a state output: it shows the
            verdict of the last update).
    """

    def __init__(self, plant: MultibodyPlant, track: RailwayTrack | None = None, *,
                 car: str = f"{MODEL_NAME}::{CAR_BODY}",
                 flange_angle: float = math.radians(65.0), friction: float = 0.3,
                 limit_ratio: float | None = None, min_duration: float = 0.01,
                 period: float = 0.002, terminate_on_derailment: bool = False):
        """
        Args:
            plant: the finalized scene plant holding the railway.
            track: the centreline; default :meth:`RailwayTrack.from_plant` (the default spec,
                placed where the plant has the ``railway`` model).
            car: the car body (scoped or unique name).
            flange_angle: delta (rad), in (0, pi/2).
            friction: mu between flange and rail, >= 0, with tan(delta) > mu.
            limit_ratio: L/V limit to use instead of Nadal's (> 0).
            min_duration: how long (s, >= 0) the limit must be exceeded to derail.
            period: update period (s, > 0); use the plant's time step.
            terminate_on_derailment: end the simulation at the first derailment.
        """
        super().__init__()
        if not (0.0 < flange_angle < math.pi / 2):
            raise ValueError(f"flange_angle must be in (0, pi/2) rad, got {flange_angle}")
        if not (np.isfinite(friction) and friction >= 0):
            raise ValueError(f"friction must be non-negative, got {friction}")
        ratio = nadal_ratio(flange_angle, friction) if limit_ratio is None else limit_ratio
        if not (np.isfinite(ratio) and ratio > 0):
            raise ValueError(f"the derailment limit L/V must be positive, got {ratio} "
                             "(need tan(flange_angle) > friction, or limit_ratio > 0)")
        if not (np.isfinite(min_duration) and min_duration >= 0):
            raise ValueError(f"min_duration must be non-negative, got {min_duration}")
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"period must be positive, got {period}")
        self._car = _frame(plant, car, "car").body()
        self._track = track if track is not None else RailwayTrack.from_plant(plant)
        mass = self._car.default_mass()
        instance = self._car.model_instance()
        if plant.HasJointNamed(TRACK_JOINT, instance):
            joint = plant.GetJointByName(TRACK_JOINT, instance)
            mass = sum(plant.get_body(b).default_mass()
                       for b in plant.GetBodiesKinematicallyAffectedBy([joint.index()]))
        g = float(np.linalg.norm(plant.gravity_field().gravity_vector()))
        if not mass * g > 0:
            raise ValueError(f"the train's weight must be positive, got {mass} kg x {g} m/s^2")
        self._weight = mass * g
        self._ratio = float(ratio)
        self._min_duration = float(min_duration)
        self._terminate = bool(terminate_on_derailment)
        self._coupling_height = self._track.spec.car.coupling_height
        self._up = self._track.X_WT.rotation().matrix() @ np.array([0.0, 0.0, 1.0])

        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        self._hand = self.DeclareVectorInputPort("hand_position", 3)
        self._force = self.DeclareVectorInputPort("grasp_force", 3)
        self._derailed = self.DeclareDiscreteState(1)
        record = np.zeros(10)
        record[[_T, _S, _PX, _PY, _PZ, _ONSET]] = np.nan
        self._record = self.DeclareDiscreteState(record)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        ticket = self.input_port_ticket
        self.DeclareVectorOutputPort(
            "deviation", 2, lambda ctx, out: out.SetFromVector(self._deviation(ctx)),
            prerequisites_of_calc={ticket(self._poses.get_index()),
                                   ticket(self._hand.get_index())})
        self.DeclareVectorOutputPort(
            "rail_load", 2, lambda ctx, out: out.SetFromVector(self._rail_load(ctx)),
            prerequisites_of_calc={ticket(self._poses.get_index()),
                                   ticket(self._force.get_index())})
        self.DeclareStateOutputPort("derailed", self._derailed)

    # ---- parameters ---------------------------------------------------------------------

    @property
    def track(self) -> RailwayTrack:
        return self._track

    @property
    def weight(self) -> float:
        """W (N): the weight of the train on the rails."""
        return self._weight

    @property
    def limit_ratio(self) -> float:
        """lambda: the largest L/V before the flange climbs."""
        return self._ratio

    def lateral_limit(self, lift: float = 0.0, s: float | None = None) -> float:
        """The lateral load (N) that derails the train under ``lift`` (N) at arc length s
        (default: level track)."""
        return self._ratio * self.wheel_load(lift, s)

    def wheel_load(self, lift: float = 0.0, s: float | None = None) -> float:
        """V (N): the vertical load left on the wheels, W (z . b) - lift."""
        cos = 1.0 if s is None else float(self._up @ self._track.frame(s)[2])
        return self._weight * cos - lift

    # ---- evaluation ---------------------------------------------------------------------

    def _car_state(self, context):
        p_car = self._poses.Eval(context)[int(self._car.index())].translation()
        s = self._track.project(p_car)
        return s, self._track.frame(s)

    def _deviation(self, context) -> np.ndarray:
        if not self._hand.HasValue(context):
            return np.full(2, np.nan)
        s, (_, n, b) = self._car_state(context)
        d = self._hand.Eval(context) - self._track.coupling_point(s)
        return np.array([d @ n, d @ b])

    def _rail_load(self, context) -> np.ndarray:
        if not self._force.HasValue(context):
            return np.zeros(2)
        _, (_, n, b) = self._car_state(context)
        f = self._force.Eval(context)
        return np.array([f @ n, f @ b])

    def _violated(self, s: float, load: np.ndarray) -> bool:
        V = self.wheel_load(load[1], s)
        return bool(V <= 0.0 or abs(load[0]) > self._ratio * V)

    def _update(self, context, discrete_state):
        record = context.get_discrete_state(self._record).get_value().copy()
        derailed = context.get_discrete_state(self._derailed).get_value()[0] > 0.5
        s, _ = self._car_state(context)
        load = self._rail_load(context)
        dev = self._deviation(context)
        if np.all(np.isfinite(dev)):
            record[_MAX_DLAT] = max(record[_MAX_DLAT], abs(dev[0]))
            record[_MAX_DVERT] = max(record[_MAX_DVERT], abs(dev[1]))
        record[_MAX_LAT] = max(record[_MAX_LAT], abs(load[0]))
        record[_MAX_LIFT] = max(record[_MAX_LIFT], load[1])
        t = context.get_time()
        status = EventStatus.Succeeded()
        if not derailed:
            if self._violated(s, load):
                if np.isnan(record[_ONSET]):
                    record[_ONSET] = t
                if t - record[_ONSET] >= self._min_duration - 1e-9:
                    record[_T], record[_S] = t, s
                    record[[_PX, _PY, _PZ]] = self._track.position(s)
                    discrete_state.set_value(self._derailed, [1.0])
                    if self._terminate:
                        status = EventStatus.ReachedTermination(
                            self, f"the train derailed at t = {t:.3f} s, s = {s:.3f} m")
            else:
                record[_ONSET] = np.nan
        discrete_state.set_value(self._record, record)
        return status

    # ---- results ------------------------------------------------------------------------

    def _my_context(self, context):
        try:
            self.ValidateContext(context)
            return context
        except (RuntimeError, ValueError):
            return self.GetMyContextFromRoot(context)

    def derailment(self, context) -> tuple[float, float, np.ndarray] | None:
        """None, or (time, arc length, world centreline point) of the first derailment.
        ``context``: this system's context or the root (diagram) context."""
        ctx = self._my_context(context)
        if ctx.get_discrete_state(self._derailed).get_value()[0] < 0.5:
            return None
        r = ctx.get_discrete_state(self._record).get_value()
        return float(r[_T]), float(r[_S]), r[[_PX, _PY, _PZ]].copy()

    def max_deviation(self, context) -> np.ndarray:
        """Running maxima of |lateral| and |vertical| deviation (m) over the updates so far."""
        r = self._my_context(context).get_discrete_state(self._record).get_value()
        return r[[_MAX_DLAT, _MAX_DVERT]].copy()

    def max_rail_load(self, context) -> np.ndarray:
        """Running maxima of |lateral load| and of the lift (N) over the updates so far."""
        r = self._my_context(context).get_discrete_state(self._record).get_value()
        return r[[_MAX_LAT, _MAX_LIFT]].copy()
