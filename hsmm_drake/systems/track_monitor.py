"""The hand's grip on the model train, and the judge of whether the train stays on its rails.

:func:`add_grasp` gives the railway task its compliant grasp: the end effector holds the car's
``coupling`` point (its roof centre) through an isotropic spring-damper, a Drake
``LinearBushingRollPitchYaw`` between the hand frame H and the coupling frame C with force
stiffness k and damping c on all three axes and no torque terms:

    f = k (p_H - p_C) + c (rate of p_H - p_C seen from the bushing frame)   (force on the car),

and -f on the hand, both acting at the point midway between H and C. The rate is the relative
velocity of H and C less the part due to the rotation of the bushing frame (the average of
the two frames' rotations); for the centimetre stretches of the task that part is a few
hundredths of a newton. A force element of the plant costs the simulation nothing measurable,
where the same spring as a Python force source cost 40 us of a 2 ms step
(tests/benchmarks/bench_railway.py). The bushing computes the roll-pitch-yaw of C in H even
without torque terms, and Drake stops with an error at pitch +-90 deg (gimbal lock): the pusher
would have to tilt by a right angle from pointing down, far beyond the task's motions.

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
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import LinearBushingRollPitchYaw
from pydrake.systems.framework import EventStatus, LeafSystem, ValueProducer

from hsmm_drake.models import find_frame
from hsmm_drake.systems._context import own_context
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


def add_grasp(plant: MultibodyPlant, hand: str = DEFAULT_HAND,
              car: str = f"{MODEL_NAME}::{COUPLING_FRAME}", stiffness: float = 150.0,
              damping: float = 3.0) -> LinearBushingRollPitchYaw:
    """Adds the grasp (see the module docstring) to ``plant`` before it is finalized.

    Args:
        plant: the scene plant, not finalized yet.
        hand: frame (scoped ``model::name`` or unique name) the hand grips with.
        car: frame of the car where it is held (default its ``coupling`` frame).
        stiffness: k (N/m), > 0.
        damping: c (N s/m), >= 0.
    Returns the bushing (frame A = hand, frame C = car); give it to :class:`TrackMonitor`.
    """
    if not (np.isfinite(stiffness) and stiffness > 0):
        raise ValueError(f"stiffness must be positive, got {stiffness}")
    if not (np.isfinite(damping) and damping >= 0):
        raise ValueError(f"damping must be non-negative, got {damping}")
    if plant.is_finalized():
        raise ValueError("plant: add the grasp before the plant is finalized "
                         "(a GraspConfig of the WamScenario does it)")
    hand_frame = _frame(plant, hand, "hand")
    car_frame = _frame(plant, car, "car")
    if hand_frame.body().index() == car_frame.body().index():
        raise ValueError(f"hand {hand!r} and car {car!r} are on the same body")
    zero = np.zeros(3)
    return plant.AddForceElement(LinearBushingRollPitchYaw(
        hand_frame, car_frame, zero, zero, np.full(3, float(stiffness)), np.full(3, float(damping))))


def grasp_force_in_world(grasp: LinearBushingRollPitchYaw, plant_context) -> np.ndarray:
    """f (3,): the grasp's force on the car, world frame (Drake gives it in the car's frame C)."""
    R_WC = grasp.frameC().CalcRotationMatrixInWorld(plant_context).matrix()
    return R_WC @ grasp.CalcBushingSpatialForceOnFrameC(plant_context).translational()


def nadal_ratio(flange_angle: float, friction: float) -> float:
    """Nadal's limit L/V = (tan(delta) - mu) / (1 + mu tan(delta)), delta in rad."""
    tan = math.tan(flange_angle)
    return (tan - friction) / (1.0 + friction * tan)


# Layout of the "record" discrete state.
_T, _S, _PX, _PY, _PZ, _MAX_DLAT, _MAX_DVERT, _MAX_LAT, _MAX_LIFT, _ONSET = range(10)


class TrackMonitor(LeafSystem):
    """Deviation of the hand from the track, rail loads of the grasp, and derailment.

    Input ports:
        ``plant_state``: the plant's full state [q; v]; s is the position of the car's track
            joint (``railway::track_joint``).
        ``hand_position`` (3), only without ``grasp``: the hand's grip point, world;
            optional: unconnected, ``deviation`` is NaN.
        ``grasp_force`` (3), only without ``grasp``: the grasp's force on the car, world;
            optional: unconnected, it is zero.
        With ``grasp`` (the railway task), both are measured from ``plant_state``.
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
                 period: float = 0.002, terminate_on_derailment: bool = False,
                 grasp: LinearBushingRollPitchYaw | None = None):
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
            grasp: the bushing of :func:`add_grasp` in ``plant``: the monitor then measures the
                hand position (the bushing's frame A) and the grasp force on the car itself,
                from ``plant_state``, and has no ``hand_position`` / ``grasp_force`` inputs.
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
        instance = self._car.model_instance()
        if not plant.HasJointNamed(TRACK_JOINT, instance):
            raise ValueError(f"car {car!r}: its model instance "
                             f"{plant.GetModelInstanceName(instance)!r} has no joint "
                             f"{TRACK_JOINT!r} that carries it along the track")
        joint = plant.GetJointByName(TRACK_JOINT, instance)
        self._s_index = joint.position_start()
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

        self._state = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        prerequisites = {self.input_port_ticket(self._state.get_index())}
        self._grasp = grasp
        if grasp is None:
            self._hand = self.DeclareVectorInputPort("hand_position", 3)
            self._force = self.DeclareVectorInputPort("grasp_force", 3)
            prerequisites |= {self.input_port_ticket(self._hand.get_index()),
                              self.input_port_ticket(self._force.get_index())}
        else:
            if not isinstance(grasp, LinearBushingRollPitchYaw) or \
                    grasp.GetParentPlant() is not plant:
                raise ValueError("grasp: expected the LinearBushingRollPitchYaw that add_grasp "
                                 "added to this plant")
            self._plant, self._plant_context = plant, plant.CreateDefaultContext()
            self._hand_frame = grasp.frameA()
        self._measured = self.DeclareCacheEntry(
            "measurements", ValueProducer(allocate=AbstractValue.Make(()).Clone,
                                          calc=self._calc_measurements),
            prerequisites_of_calc=prerequisites)
        self._derailed = self.DeclareDiscreteState(1)
        record = np.zeros(10)
        record[[_T, _S, _PX, _PY, _PZ, _ONSET]] = np.nan
        self._record = self.DeclareDiscreteState(record)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        measured = {self._measured.ticket()}
        self.DeclareVectorOutputPort(
            "deviation", 2, lambda ctx, out: out.SetFromVector(self._measured.Eval(ctx)[2]),
            prerequisites_of_calc=measured)
        self.DeclareVectorOutputPort(
            "rail_load", 2, lambda ctx, out: out.SetFromVector(self._measured.Eval(ctx)[3]),
            prerequisites_of_calc=measured)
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

    def _hand_and_force(self, context, x):
        """(p_H or None, f): the hand's grip point and the grasp's force on the car, world;
        x is the plant state."""
        if self._grasp is not None:
            pc = self._plant_context
            self._plant.SetPositionsAndVelocities(pc, x)
            return (self._hand_frame.CalcPoseInWorld(pc).translation(),
                    grasp_force_in_world(self._grasp, pc))
        hand = self._hand.Eval(context) if self._hand.HasValue(context) else None
        force = self._force.Eval(context) if self._force.HasValue(context) else np.zeros(3)
        return hand, force

    def _calc_measurements(self, context, value):
        """(s, b, deviation, rail load): everything the outputs and the update need, once per
        input change; deviation is NaN without a hand position."""
        x = self._state.Eval(context)
        s = float(x[self._s_index])
        _, _, n, b, q = self._track.geometry(s)
        hand, f = self._hand_and_force(context, x)
        nb = np.array((n, b))
        deviation = np.full(2, np.nan) if hand is None else nb @ (hand - q)
        value.set_value((s, b, deviation, nb @ f))

    def _violated(self, load, b) -> bool:
        V = self._weight * float(self._up @ b) - load[1]      # wheel_load(lift, s)
        return bool(V <= 0.0 or abs(load[0]) > self._ratio * V)

    def _update(self, context, discrete_state):
        s, b, dev, load = self._measured.Eval(context)
        record = context.get_discrete_state(self._record).get_value().tolist()
        derailed = context.get_discrete_state(self._derailed).get_value()[0] > 0.5
        lateral, lift = float(load[0]), float(load[1])
        if not math.isnan(dev[0]):
            record[_MAX_DLAT] = max(record[_MAX_DLAT], abs(float(dev[0])))
            record[_MAX_DVERT] = max(record[_MAX_DVERT], abs(float(dev[1])))
        record[_MAX_LAT] = max(record[_MAX_LAT], abs(lateral))
        record[_MAX_LIFT] = max(record[_MAX_LIFT], lift)
        status = EventStatus.Succeeded()
        if not derailed:
            if self._violated(load, b):
                t = context.get_time()
                if math.isnan(record[_ONSET]):
                    record[_ONSET] = t
                if t - record[_ONSET] >= self._min_duration - 1e-9:
                    record[_T], record[_S] = t, s
                    record[_PX:_PZ + 1] = self._track.position(s).tolist()
                    discrete_state.set_value(self._derailed, [1.0])
                    if self._terminate:
                        status = EventStatus.ReachedTermination(
                            self, f"the train derailed at t = {t:.3f} s, s = {s:.3f} m")
            else:
                record[_ONSET] = math.nan
        discrete_state.set_value(self._record, record)
        return status

    # ---- results ------------------------------------------------------------------------

    def derailment(self, context) -> tuple[float, float, np.ndarray] | None:
        """None, or (time, arc length, world centreline point) of the first derailment.
        ``context``: this system's context or the root (diagram) context."""
        ctx = own_context(self, context)
        if ctx.get_discrete_state(self._derailed).get_value()[0] < 0.5:
            return None
        r = ctx.get_discrete_state(self._record).get_value()
        return float(r[_T]), float(r[_S]), r[[_PX, _PY, _PZ]].copy()

    def max_deviation(self, context) -> np.ndarray:
        """Running maxima of |lateral| and |vertical| deviation (m) over the updates so far."""
        r = own_context(self, context).get_discrete_state(self._record).get_value()
        return r[[_MAX_DLAT, _MAX_DVERT]].copy()

    def max_rail_load(self, context) -> np.ndarray:
        """Running maxima of |lateral load| and of the lift (N) over the updates so far."""
        r = own_context(self, context).get_discrete_state(self._record).get_value()
        return r[[_MAX_LAT, _MAX_LIFT]].copy()
