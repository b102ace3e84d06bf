"""The model railway: track definition, URDF, centreline, grasp coupling and derailment monitor."""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.multibody.parsing import ModelDirectives, ProcessModelDirectives
from pydrake.multibody.plant import (AddMultibodyPlant, ExternallyAppliedSpatialForce,
                                     MultibodyPlant, MultibodyPlantConfig)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from hsmm_drake import railway as rw
from hsmm_drake.scenes import railway_task
from hsmm_drake.models import WAM_ON_TABLE_URL, make_parser, models_dir
from hsmm_drake.systems.track_monitor import (TrackMonitor, add_grasp, grasp_force_in_world,
                                              nadal_ratio)

SPEC = rw.DEFAULT_TRACK


def _scene_plant(with_wam=False, time_step=0.0, finalize=True):
    plant = MultibodyPlant(time_step)
    if with_wam:
        from pydrake.multibody.parsing import LoadModelDirectives

        from hsmm_drake.models import resolve_url
        base = list(LoadModelDirectives(resolve_url(WAM_ON_TABLE_URL)).directives)
    else:
        base = railway_task.table_directives()
    ProcessModelDirectives(ModelDirectives(directives=base + railway_task.railway_directives()), plant,
                           make_parser(plant))
    if finalize:
        plant.Finalize()
    return plant


@pytest.fixture(scope="module")
def plant():
    return _scene_plant()


@pytest.fixture(scope="module")
def track(plant):
    return rw.RailwayTrack.from_plant(plant)


def _set_train(plant, context, s, lift=0.0):
    q = plant.GetPositions(context)
    q[plant.GetJointByName(rw.TRACK_JOINT).position_start()] = s
    q[plant.GetJointByName(rw.LIFT_JOINT).position_start()] = lift
    plant.SetPositions(context, q)


# ---- model file and geometry --------------------------------------------------------------

def test_committed_urdf_is_generated_from_the_spec():
    path = models_dir() / "railway" / "track.urdf"
    assert path.read_text() == rw.track_urdf(SPEC), "regenerate: python -m hsmm_drake.railway"


def test_urdf_parses_with_a_curvilinear_joint(plant):
    joint = plant.GetJointByName(rw.TRACK_JOINT)
    assert joint.type_name() == "curvilinear"
    assert joint.num_positions() == 1
    assert joint.position_lower_limits()[0] == 0.0
    assert joint.position_upper_limits()[0] == pytest.approx(SPEC.length)
    assert joint.default_damping_vector()[0] == pytest.approx(SPEC.damping)
    assert plant.GetJointByName(rw.LIFT_JOINT).type_name() == "prismatic"
    assert plant.num_positions() == 2 and plant.num_actuators() == 0
    coupling = plant.GetFrameByName(rw.COUPLING_FRAME)
    assert coupling.body().name() == rw.CAR_BODY
    mass = plant.GetBodyByName(rw.CAR_BODY).default_mass()
    assert 0.2 <= mass <= 0.5
    assert plant.IsAnchored(plant.GetBodyByName(rw.TRACK_BODY))


def test_placement_matches_the_directives(track):
    assert np.allclose(track.X_WT.translation(), rw.DEFAULT_PLACEMENT)
    assert np.allclose(track.X_WT.rotation().matrix(), np.eye(3))
    assert np.allclose(railway_task.track().X_WT.GetAsMatrix4(), track.X_WT.GetAsMatrix4())


def test_centreline_matches_forward_kinematics(plant, track):
    context = plant.CreateDefaultContext()
    car = plant.GetBodyByName(rw.CAR_BODY)
    coupling = plant.GetFrameByName(rw.COUPLING_FRAME)
    world = plant.world_frame()
    for s in np.linspace(0.0, SPEC.length, 41):
        _set_train(plant, context, s, SPEC.height(s))
        X = plant.EvalBodyPoseInWorld(context, car)
        assert np.linalg.norm(X.translation() - track.position(s)) < 1e-3
        assert np.allclose(X.translation(), track.position(s), atol=1e-9)
        p_C = plant.CalcPointsPositions(context, coupling, np.zeros(3), world)[:, 0]
        assert np.allclose(p_C, track.coupling_point(s), atol=1e-9)
        heading = X.rotation().matrix()[:, 0]
        t, n, b = track.frame(s)
        assert np.allclose(heading[:2] / np.linalg.norm(heading[:2]),
                           t[:2] / np.linalg.norm(t[:2]), atol=1e-9)
        assert np.allclose(X.rotation().matrix()[:, 1], n, atol=1e-9)


def test_frame_and_projection(track):
    rng = np.random.default_rng(0)
    for s in rng.uniform(0, SPEC.length, 50):
        t, n, b = track.frame(s)
        assert np.allclose([t @ t, n @ n, b @ b], 1) and abs(t @ n) < 1e-12
        assert abs(n[2]) < 1e-12 and b[2] > 0.9
        assert np.allclose(b, np.cross(t, n), atol=1e-14)
        g = track.geometry(s)
        assert np.array_equal(g[1:4], np.array([t, n, b])) and np.array_equal(g[0], track.position(s))
        assert np.allclose(g[4] - g[0], [0, 0, SPEC.car.coupling_height], atol=1e-15)
        assert track.project(track.position(s)) == pytest.approx(s, abs=1e-9)
        # Sideways and vertical offsets project back to the same arc length (plan projection).
        off = track.position(s) + 0.03 * n + [0.0, 0.0, 0.05]
        assert track.project(off) == pytest.approx(s, abs=1e-6)
    # Numerical tangent = analytic one (plan and grade).
    for s in (0.03, 0.2, 0.4, 0.5, 0.6, 0.8):
        d = (track.position(s + 1e-6) - track.position(s - 1e-6)) / 2e-6
        assert np.allclose(d / np.linalg.norm(d), track.tangent(s), atol=1e-5)


def test_track_fits_the_workspace_with_curves_and_a_bridge(track):
    assert 0.8 <= SPEC.length <= 1.2
    s, points = track.sample(400)
    _, grip = track.sample(400, coupling=True)
    for pts in (points, grip):
        assert pts[:, 0].min() >= -0.1 and pts[:, 0].max() <= 0.35
        assert np.abs(pts[:, 1]).max() <= 0.35
    assert grip[:, 2].min() >= 0.80 and grip[:, 2].max() <= 1.0
    assert points[:, 2].min() >= 0.75  # on the table top
    # The WAM shoulder is at (-0.5, 0, 1.096): every grip point within 0.85 m of it.
    assert np.linalg.norm(grip - [-0.5, 0.0, 1.096], axis=1).max() < 0.85
    # A rise and a fall (the bridge), back to the plain track at both ends.
    h = np.array([SPEC.height(x) for x in s])
    assert h[0] == 0 and h[-1] == 0 and h.max() == pytest.approx(SPEC.bridge.height)
    assert SPEC.bridge.height >= 0.02
    grades = np.array([SPEC.grade(x) for x in s])
    assert grades.max() > 0.1 and grades.min() < -0.1
    # Curves: curvature changes the heading by 90 deg twice.
    arcs = [p for p in SPEC.pieces if isinstance(p, rw.CircularArc)]
    assert len(arcs) >= 1 and all(p.radius >= 0.1 for p in arcs)
    assert SPEC.plan(SPEC.length)[1] == pytest.approx(math.pi)


def test_spec_validation():
    with pytest.raises(ValueError, match="one straight piece"):
        rw.TrackSpec(pieces=(rw.LineSegment(0.1), rw.CircularArc(0.2, 1.0)),
                     bridge=rw.Bridge(start=0.05, ramp_length=0.05, deck_length=0.0,
                                      height=0.02))
    with pytest.raises(ValueError, match="line length"):
        rw.TrackSpec(pieces=(rw.LineSegment(-1.0),), bridge=SPEC.bridge)
    with pytest.raises(ValueError, match="bridge needs"):
        rw.TrackSpec(pieces=SPEC.pieces, bridge=rw.Bridge(0.4, 0.1, 0.0, -0.01))


def test_write_track_urdf(tmp_path):
    path = rw.write_track_urdf(SPEC, tmp_path / "x" / "track.urdf")
    assert path.read_text() == rw.track_urdf(SPEC)


# ---- grasp coupling -----------------------------------------------------------------------

def _grasped_plant(stiffness=100.0, damping=2.0):
    plant = _scene_plant(with_wam=True, finalize=False)
    bushing = add_grasp(plant, stiffness=stiffness, damping=damping)
    plant.Finalize()
    return plant, bushing


def _random_grasp_state(plant, seed=3):
    pc = plant.CreateDefaultContext()
    rng = np.random.default_rng(seed)
    _set_train(plant, pc, 0.4, 0.01)
    plant.SetPositions(pc, plant.GetPositions(pc) + rng.uniform(-0.05, 0.05, plant.num_positions()))
    plant.SetVelocities(pc, rng.uniform(-0.5, 0.5, plant.num_velocities()))
    return pc


def test_grasp_is_a_spring_damper_between_hand_and_coupling():
    plant, bushing = _grasped_plant(stiffness=100.0, damping=2.0)
    world = plant.world_frame()
    hand, coupling = plant.GetFrameByName("tool_plate"), plant.GetFrameByName(rw.COUPLING_FRAME)
    assert bushing.frameA().index() == hand.index() and bushing.frameC().index() == coupling.index()
    pc = _random_grasp_state(plant)
    p_H = plant.CalcPointsPositions(pc, hand, np.zeros(3), world).ravel()
    p_C = plant.CalcPointsPositions(pc, coupling, np.zeros(3), world).ravel()
    R_WA, R_WC = (f.CalcPoseInWorld(pc).rotation() for f in (hand, coupling))
    on_car = R_WC @ bushing.CalcBushingSpatialForceOnFrameC(pc).translational()
    on_hand = R_WA @ bushing.CalcBushingSpatialForceOnFrameA(pc).translational()
    np.testing.assert_allclose(on_hand, -on_car, atol=1e-12)
    np.testing.assert_allclose(grasp_force_in_world(bushing, pc), on_car, atol=1e-14)
    # Damping on the relative velocity of the grip points, less the bushing frame's rotation
    # (|w| |p_H - p_C| bounds that part).
    v = plant.GetVelocities(pc)

    def point_velocity(frame):
        return plant.CalcJacobianTranslationalVelocity(
            pc, JacobianWrtVariable.kV, frame, np.zeros(3), world, world) @ v
    v_rel = point_velocity(hand) - point_velocity(coupling)
    w = max(np.linalg.norm(f.CalcSpatialVelocityInWorld(pc).rotational()) for f in (hand, coupling))
    spring = 100.0 * (p_H - p_C)
    assert np.linalg.norm(on_car - spring - 2.0 * v_rel) <= 2.0 * w * np.linalg.norm(p_H - p_C) + 1e-12
    # At rest it is exactly the spring.
    plant.SetVelocities(pc, np.zeros(plant.num_velocities()))
    np.testing.assert_allclose(grasp_force_in_world(bushing, pc), spring, atol=1e-12)


def test_grasp_validation():
    plant = _scene_plant(with_wam=True, finalize=False)
    with pytest.raises(ValueError, match="hand"):
        add_grasp(plant, hand="no_such_link")
    with pytest.raises(ValueError, match="car"):
        add_grasp(plant, car="railway::no_such_frame")
    with pytest.raises(ValueError, match="stiffness"):
        add_grasp(plant, stiffness=0.0)
    with pytest.raises(ValueError, match="damping"):
        add_grasp(plant, damping=-1.0)
    with pytest.raises(ValueError, match="same body"):
        add_grasp(plant, hand="railway::car")
    plant.Finalize()
    with pytest.raises(ValueError, match="before the plant is finalized"):
        add_grasp(plant)


# ---- monitor: load decomposition by hand --------------------------------------------------

def test_nadal_ratio_numbers():
    lam = nadal_ratio(math.radians(65), 0.3)
    assert lam == pytest.approx((math.tan(math.radians(65)) - 0.3)
                                / (1 + 0.3 * math.tan(math.radians(65))))
    assert lam == pytest.approx(1.1224, abs=1e-4)


def _monitor_context(plant, monitor, s, hand, force, lift=0.0):
    pc = plant.CreateDefaultContext()
    _set_train(plant, pc, s, lift)
    ctx = monitor.CreateDefaultContext()
    monitor.GetInputPort("plant_state").FixValue(ctx, plant.GetPositionsAndVelocities(pc))
    monitor.GetInputPort("hand_position").FixValue(ctx, np.asarray(hand, float))
    monitor.GetInputPort("grasp_force").FixValue(ctx, np.asarray(force, float))
    return ctx


def test_monitor_decomposition_on_the_bridge_straight(plant, track):
    monitor = TrackMonitor(plant, track)
    W = 0.3001 * 9.81
    assert monitor.weight == pytest.approx(W, rel=1e-3)
    # The bridge straight runs along world +y: lateral n = -x, the plain part is level.
    s = SPEC.piece_starts[2] + 0.01
    p = track.coupling_point(s)
    assert np.allclose(track.frame(s)[1], [-1, 0, 0])
    hand = p + np.array([-0.02, 0.05, 0.003])     # 2 cm left, 5 cm ahead, 3 mm high
    force = np.array([1.0, 0.7, 0.4])
    ctx = _monitor_context(plant, monitor, s, hand, force)
    assert np.allclose(monitor.GetOutputPort("deviation").Eval(ctx), [0.02, 0.003])
    assert np.allclose(monitor.GetOutputPort("rail_load").Eval(ctx), [-1.0, 0.4])
    assert monitor.wheel_load(0.4, s) == pytest.approx(monitor.weight - 0.4)

    # On the up-ramp (grade theta): b = (0, -sin, cos), n = (-1, 0, 0).
    s = SPEC.bridge.start + 0.05
    theta = SPEC.bridge.grade
    ctx = _monitor_context(plant, monitor, s, track.coupling_point(s) + [0, 0, 0.01], force,
                           lift=SPEC.height(s))
    b = np.array([0.0, -math.sin(theta), math.cos(theta)])
    assert np.allclose(track.frame(s)[2], b)
    assert np.allclose(monitor.GetOutputPort("rail_load").Eval(ctx), [-1.0, force @ b])
    assert np.allclose(monitor.GetOutputPort("deviation").Eval(ctx), [0.0, 0.01 * b[2]])
    assert monitor.wheel_load(0.0, s) == pytest.approx(monitor.weight * math.cos(theta))
    assert monitor.lateral_limit() == pytest.approx(monitor.limit_ratio * monitor.weight)
    # No derailment before an update; ports and feedthrough as documented.
    assert monitor.GetOutputPort("derailed").Eval(ctx)[0] == 0
    assert monitor.derailment(ctx) is None
    assert not monitor.HasDirectFeedthrough(0, 2)
    assert monitor.HasDirectFeedthrough(2, 1)      # grasp_force -> rail_load


def test_monitor_measures_the_grasp_itself_when_given_it():
    plant, bushing = _grasped_plant(stiffness=150.0, damping=3.0)
    track = rw.RailwayTrack.from_plant(plant)
    monitor = TrackMonitor(plant, track, grasp=bushing)
    assert not monitor.HasInputPort("grasp_force") and not monitor.HasInputPort("hand_position")
    pc = _random_grasp_state(plant, seed=5)
    ctx = monitor.CreateDefaultContext()
    monitor.GetInputPort("plant_state").FixValue(ctx, plant.GetPositionsAndVelocities(pc))
    s = plant.GetPositions(pc)[plant.GetJointByName(rw.TRACK_JOINT).position_start()]
    _, n, b = track.frame(s)
    f = grasp_force_in_world(bushing, pc)
    p_H = plant.CalcPointsPositions(pc, plant.GetFrameByName("tool_plate"), np.zeros(3),
                                    plant.world_frame()).ravel()
    d = p_H - track.coupling_point(s)
    np.testing.assert_allclose(monitor.GetOutputPort("rail_load").Eval(ctx), [f @ n, f @ b], atol=1e-12)
    np.testing.assert_allclose(monitor.GetOutputPort("deviation").Eval(ctx), [d @ n, d @ b], atol=1e-12)
    other_plant, other = _grasped_plant()
    with pytest.raises(ValueError, match="grasp"):
        TrackMonitor(plant, track, grasp=other)


def test_monitor_latches_derailment_with_fixed_inputs(plant, track):
    monitor = TrackMonitor(plant, track, min_duration=0.01, period=0.002)
    s = 0.5
    n = track.frame(s)[1]
    force = 1.05 * monitor.lateral_limit(0.0, s) * n
    ctx = _monitor_context(plant, monitor, s, track.coupling_point(s), force,
                           lift=SPEC.height(s))
    sim = Simulator(monitor, ctx)
    sim.AdvanceTo(0.0095)
    assert monitor.derailment(ctx) is None
    sim.AdvanceTo(0.05)
    t, s_d, point = monitor.derailment(ctx)
    assert t == pytest.approx(0.01) and s_d == pytest.approx(s, abs=1e-9)
    assert np.allclose(point, track.position(s))
    assert monitor.GetOutputPort("derailed").Eval(ctx)[0] == 1
    assert np.allclose(monitor.max_rail_load(ctx), [np.linalg.norm(force), 0.0], atol=1e-9)
    # Latched: removing the load keeps the verdict.
    monitor.GetInputPort("grasp_force").FixValue(ctx, np.zeros(3))
    sim.AdvanceTo(0.1)
    assert monitor.derailment(ctx)[0] == pytest.approx(0.01)
    # Just below the limit: never.
    ctx2 = _monitor_context(plant, monitor, s, track.coupling_point(s), 0.95 * force)
    Simulator(monitor, ctx2).AdvanceTo(0.1)
    assert monitor.derailment(ctx2) is None


def test_monitor_validation(plant, track):
    with pytest.raises(ValueError, match="car"):
        TrackMonitor(plant, track, car="railway::no_such_body")
    with pytest.raises(ValueError, match="has no joint 'track_joint'"):
        TrackMonitor(plant, track, car="table::table")
    with pytest.raises(ValueError, match="limit"):
        TrackMonitor(plant, track, limit_ratio=0.0)
    with pytest.raises(ValueError, match="limit"):
        TrackMonitor(plant, track, flange_angle=math.radians(10), friction=0.3)
    with pytest.raises(ValueError, match="flange_angle"):
        TrackMonitor(plant, track, flange_angle=0.0)
    with pytest.raises(ValueError, match="friction"):
        TrackMonitor(plant, track, friction=-0.1)
    with pytest.raises(ValueError, match="period"):
        TrackMonitor(plant, track, period=0.0)
    with pytest.raises(ValueError, match="min_duration"):
        TrackMonitor(plant, track, min_duration=-1.0)
    with pytest.raises(ValueError, match="railway"):
        rw.RailwayTrack.from_plant(MultibodyPlant(0.0))


# ---- simulation: pulling the train --------------------------------------------------------

class _Puller(LeafSystem):
    """A test hand: drives the car at ``speed`` along the track with a saturated force on its
    coupling, plus an optional extra world force from ``t0`` on."""

    def __init__(self, plant, track, speed=0.15, extra=(0, 0, 0), t0=np.inf, lateral=0.0):
        super().__init__()
        self._track, self._speed = track, speed
        self._extra, self._t0, self._lateral = np.asarray(extra, float), t0, lateral
        self._car = plant.GetBodyByName(rw.CAR_BODY)
        self._p = plant.GetFrameByName(rw.COUPLING_FRAME).GetFixedPoseInBodyFrame().translation()
        self._poses = self.DeclareAbstractInputPort("body_poses",
                                                    AbstractValue.Make([RigidTransform()]))
        self._vel = self.DeclareAbstractInputPort("body_spatial_velocities",
                                                  AbstractValue.Make([SpatialVelocity()]))
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_forces)
        self.DeclareVectorOutputPort("grasp_force", 3,
                                     lambda c, o: o.SetFromVector(self.force(c)))

    def force(self, context):
        i = int(self._car.index())
        s = self._track.project(self._poses.Eval(context)[i].translation())
        t, n, _ = self._track.frame(s)
        v = self._vel.Eval(context)[i].translational() @ t
        f = float(np.clip(30.0 * (self._speed - v), -1.5, 1.5)) * t
        if context.get_time() >= self._t0:
            f = f + self._extra + self._lateral * n
        return f

    def _calc_forces(self, context, output):
        f = ExternallyAppliedSpatialForce()
        f.body_index = self._car.index()
        f.p_BoBq_B = self._p
        f.F_Bq_W = SpatialForce(np.zeros(3), self.force(context))
        output.set_value([f])


def _pull(duration, s0=0.0, terminate=False, **puller):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.002), builder)
    ProcessModelDirectives(ModelDirectives(directives=railway_task.table_directives()
                                           + railway_task.railway_directives()), plant, make_parser(plant))
    plant.Finalize()
    track = rw.RailwayTrack.from_plant(plant)
    hand = builder.AddSystem(_Puller(plant, track, **puller))
    monitor = builder.AddSystem(TrackMonitor(plant, track, terminate_on_derailment=terminate))
    builder.Connect(plant.get_body_poses_output_port(), hand.GetInputPort("body_poses"))
    builder.Connect(plant.get_body_spatial_velocities_output_port(),
                    hand.GetInputPort("body_spatial_velocities"))
    builder.Connect(hand.GetOutputPort("spatial_forces"),
                    plant.get_applied_spatial_force_input_port())
    builder.Connect(plant.get_state_output_port(), monitor.GetInputPort("plant_state"))
    builder.Connect(hand.GetOutputPort("grasp_force"), monitor.GetInputPort("grasp_force"))
    log = LogVectorOutput(plant.get_state_output_port(), builder, 0.01)
    diagram = builder.Build()
    sim = Simulator(diagram)
    _set_train(plant, plant.GetMyMutableContextFromRoot(sim.get_mutable_context()), s0)
    sim.Initialize()
    sim.AdvanceTo(duration)
    data = log.FindLog(sim.get_context()).data()
    return sim, plant, monitor, data, track


def test_tangential_pull_runs_the_train_over_the_bridge():
    sim, plant, monitor, data, track = _pull(7.0)
    s, lift = data[0], data[1]
    assert s[-1] > SPEC.bridge.end + 0.05 and np.all(np.diff(s) >= -1e-6)
    h = np.array([SPEC.height(x) for x in s])
    assert np.abs(lift - h).max() < 1e-3  # the car rides the bridge profile to 1 mm
    assert lift.max() > 0.9 * SPEC.bridge.height
    ctx = sim.get_context()
    assert monitor.derailment(ctx) is None
    lat, up = monitor.max_rail_load(ctx)
    assert lat < 1e-6 and up < 1e-6  # a pull along the tangent loads no rail across


def test_large_lateral_pull_derails_at_the_right_time_and_place():
    t0 = 1.001
    sim, plant, monitor, data, track = _pull(3.0, s0=0.02, terminate=True, t0=t0,
                                             lateral=2.0 * 3.303)
    ctx = sim.get_context()
    result = monitor.derailment(ctx)
    assert result is not None
    t, s, point = result
    assert t0 + 0.01 <= t <= t0 + 0.01 + 0.0041  # first updates after the onset + 10 ms
    assert ctx.get_time() == pytest.approx(t)      # terminate_on_derailment stopped the run
    s_now = plant.GetPositions(plant.GetMyContextFromRoot(ctx))[
        plant.GetJointByName(rw.TRACK_JOINT).position_start()]
    assert s == pytest.approx(s_now, abs=1e-6)
    assert np.allclose(point, track.position(s))
    assert 0.02 + 0.1 < s < 0.02 + 0.2  # ~1 s at 0.15 m/s: on the first curve
    assert monitor.GetOutputPort("derailed").Eval(monitor.GetMyContextFromRoot(ctx))[0] == 1


def test_small_lift_does_not_derail_but_a_lift_above_the_weight_does():
    W = 0.3001 * 9.81
    sim, plant, monitor, data, _ = _pull(1.5, s0=0.02, t0=0.5, extra=(0, 0, 0.5 * W))
    assert monitor.derailment(sim.get_context()) is None
    assert np.abs(data[1]).max() < 1e-4  # the car stays on its rails
    assert monitor.max_rail_load(sim.get_context())[1] == pytest.approx(0.5 * W, rel=1e-6)
    sim, plant, monitor, data, _ = _pull(1.5, s0=0.02, t0=0.5, extra=(0, 0, 1.2 * W))
    t, _, _ = monitor.derailment(sim.get_context())
    assert 0.51 <= t <= 0.515
    assert data[1].max() > 0.01  # and the car does rise off the rails


# ---- the railway in the WAM scene ---------------------------------------------------------

def test_railway_in_the_wam_scene():
    from pydrake.systems.analysis import Simulator

    from hsmm_drake.scenes.station import WamScenario, make_wam_station, plant_of

    station = make_wam_station(WamScenario(directives=railway_task.railway_directives()))
    plant = plant_of(station)
    assert plant.HasModelInstanceNamed("railway")
    monitor_track = rw.RailwayTrack.from_plant(plant)
    assert np.allclose(monitor_track.X_WT.translation(), rw.DEFAULT_PLACEMENT)
    context = station.CreateDefaultContext()
    station.GetInputPort("velocity_command").FixValue(context, np.zeros(3))
    sim = Simulator(station, context)
    sim.AdvanceTo(0.1)
    q = plant.GetPositions(plant.GetMyContextFromRoot(sim.get_context()), plant.GetModelInstanceByName("railway"))
    assert np.allclose(q, 0.0, atol=1e-6)  # the train rests at the start of its track
