"""System tests of the WAM scene: scenario loading, wiring, and the closed-loop behaviour."""

import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.framework import LeafSystem

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from hsmm_drake.models import models_dir
from hsmm_drake.scenes.station import (WamScenario, add_force_sources, controller_of, load_wam_scenario,
                                       make_perturbation_source, make_wam_station, plant_of, visualizer_of)
from hsmm_drake.systems.controller import CompliantControllerConfig
from hsmm_drake.systems.perturbation import PerturbationConfig

from helpers import PointAttractor

START = np.array([0.1242, 0.0, 1.2045])  # the pusher tip in the ready pose
TARGET = START + np.array([0.10, 0.25, -0.20])
H = 0.002




class ConstantWeighter(LeafSystem):
    """A stand-in weighter: input position (3), output weights (K) held in state."""

    def __init__(self, weights):
        super().__init__()
        self.DeclareVectorInputPort("position", 3)
        self.DeclareStateOutputPort("weights", self.DeclareDiscreteState(np.asarray(weights)))


class TwoAttractorBank(LeafSystem):
    """A stand-in bank: velocity = sum_k h_k (A_k x + b_k) with A_k = -I, b_k = x*_k."""

    def __init__(self, targets, n_weights=2):
        super().__init__()
        self._targets = np.asarray(targets, float)
        self._x = self.DeclareVectorInputPort("position", 3)
        self._h = self.DeclareVectorInputPort("weights", n_weights)
        self.DeclareVectorOutputPort("velocity_command", 3, self._calc_velocity)

    def _calc_velocity(self, context, output):
        h = self._h.Eval(context)
        output.SetFromVector(h @ (self._targets - self._x.Eval(context)[None, :]))


class Built:
    """A station wired as a user would: a velocity field (or weighter + bank) on the tip
    position, the scenario's perturbations, loggers."""

    def __init__(self, scenario, velocity_field=None, weighter=None, bank=None, meshcat=None):
        builder = DiagramBuilder()
        self.station = station = builder.AddNamedSystem("station", make_wam_station(scenario, meshcat))
        self.plant, self.controller = plant_of(station), controller_of(station)
        tip = station.GetOutputPort("wam.tip_position")
        if weighter is not None:
            w, b = builder.AddSystem(weighter), builder.AddSystem(bank)
            builder.Connect(tip, w.GetInputPort("position"))
            builder.Connect(tip, b.GetInputPort("position"))
            builder.Connect(w.GetOutputPort("weights"), b.GetInputPort("weights"))
            command = b.GetOutputPort("velocity_command")
        elif velocity_field is not None:
            f = builder.AddSystem(velocity_field)
            builder.Connect(tip, f.GetInputPort("position"))
            command = f.GetOutputPort("velocity_command")
        else:
            command = builder.AddSystem(ConstantVectorSource(np.zeros(3))).get_output_port()
        builder.Connect(command, station.GetInputPort("velocity_command"))
        self.perturbation = make_perturbation_source(station, scenario)
        add_force_sources(builder, station, [self.perturbation])
        h = scenario.control_period
        self.logs = {"x": LogVectorOutput(tip, builder, h),
                     "state": LogVectorOutput(station.GetOutputPort("wam.state"), builder, h),
                     "torque": LogVectorOutput(station.GetOutputPort("wam.torque_commanded"), builder, h)}
        if self.perturbation is not None:
            self.logs["force"] = LogVectorOutput(self.perturbation.get_force_output_port(), builder, h)
        self.diagram = builder.Build()

    def simulate(self, duration):
        simulator = Simulator(self.diagram)
        simulator.Initialize()
        visualizer = visualizer_of(self.station)
        if visualizer is not None:
            visualizer.StartRecording()
        simulator.AdvanceTo(duration)
        if visualizer is not None:
            visualizer.StopRecording()
            visualizer.PublishRecording()
        return simulator


def run(scenario, duration, **kwargs):
    built = Built(scenario, **kwargs)
    context = built.simulate(duration).get_context()
    logs = {name: log.FindLog(context).data().T for name, log in built.logs.items()}
    logs["t"] = built.logs["x"].FindLog(context).sample_times()
    return built, logs


def assert_stable(built, logs):
    plant = built.plant
    state, torque = logs["state"], logs["torque"]
    assert np.all(np.isfinite(state)) and np.all(np.isfinite(torque))
    q = state[:, :7]
    assert np.all(q >= plant.GetPositionLowerLimits() - 1e-3)
    assert np.all(q <= plant.GetPositionUpperLimits() + 1e-3)
    assert np.all(np.abs(torque) <= plant.GetEffortUpperLimits() + 1e-9)


def distance_to_segment(x, a, b):
    d = (b - a) / np.linalg.norm(b - a)
    s = np.clip((x - a) @ d, 0.0, np.linalg.norm(b - a))
    return np.linalg.norm(x - a - np.outer(s, d), axis=1)


SCENARIO_YAML = """
plant_config:
  time_step: 0.002
  discrete_contact_approximation: sap
control_period: 0.002
initial_positions: [0, 0.6, 0, 1.6, 0, 0.9, 0]
controller:
  virtual_mass: 2.5
  velocity_gain: 30.0
perturbations:
- {kind: hold, start: 1.0, duration: 1.1, stiffness: 6000}
- {kind: push, start: 3.0, duration: 0.5, direction: [0, 1, 0], magnitude: 30}
directives:
- add_frame:
    name: goal
    X_PF:
      base_frame: world
      translation: [0.3, 0.1, 1.0]
"""


def test_scenario_loads_from_yaml():
    scenario = load_wam_scenario(data=SCENARIO_YAML)
    assert isinstance(scenario.plant_config, MultibodyPlantConfig)
    assert scenario.plant_config.discrete_contact_approximation == "sap"
    assert scenario.controller.virtual_mass == 2.5
    assert scenario.controller.posture_stiffness == CompliantControllerConfig().posture_stiffness
    assert [p.kind for p in scenario.perturbations] == ["hold", "push"]
    assert scenario.perturbations[0].stiffness == 6000
    assert scenario.perturbations[1].direction == [0, 1, 0]
    built = Built(scenario)
    assert built.plant.HasFrameNamed("goal")
    assert built.perturbation is not None
    assert built.controller.config.virtual_mass == 2.5
    with pytest.raises(ValueError, match="exactly one"):
        load_wam_scenario()


def test_scenario_yaml_chooses_grasps_and_camera():
    scenario = load_wam_scenario(data="""
camera_position: [1.0, -0.4, 1.3]
camera_target: [0.0, 0.0, 0.9]
grasps:
- {hand: pusher::tip, object: table::table, stiffness: 100.0}
""")
    assert scenario.grasps[0].stiffness == 100.0 and scenario.grasps[0].damping == 3.0
    station = make_wam_station(scenario)
    from hsmm_drake.scenes.station import grasps_of

    assert len(grasps_of(station)) == 1
    with pytest.raises(ValueError, match="grasp 0"):
        make_wam_station(load_wam_scenario(data="grasps: [{hand: pusher::tip}]"))


def test_scenario_file_in_models_loads():
    scenario = load_wam_scenario(str(models_dir() / "scenes" / "wam_perturbed.scenario.yaml"))
    assert [p.kind for p in scenario.perturbations] == ["hold", "push"]
    assert Built(scenario).perturbation is not None
    same = load_wam_scenario("package://hsmm_drake/scenes/wam_perturbed.scenario.yaml")
    assert same.perturbations[1].magnitude == 30.0


@pytest.mark.parametrize("yaml, message", [
    ("perturbations: [{kind: poke, start: 1, duration: 1}]", "unknown kind"),
    ("perturbations: [{kind: hold, start: 1, duration: -1}]", "duration"),
    ("perturbations: [{kind: hold, start: 1, duration: 2}, {kind: hold, start: 2}]", "overlap"),
    ("control_period: 0", "control_period"),
    ("initial_positions: [0, 1]", "initial_positions"),
    ("end_effector_frame: pusher::nowhere", "nowhere"),
    ("arm_model: robot", "robot"),
])
def test_bad_scenario_raises(yaml, message):
    with pytest.raises(ValueError, match=message):
        make_wam_station(load_wam_scenario(data=yaml))


def test_malformed_model_file_raises(tmp_path):
    bad = tmp_path / "bad.dmd.yaml"
    bad.write_text("directives:\n- add_model: {name: x, file: package://hsmm_drake/none.urdf}\n")
    with pytest.raises(ValueError, match="none.urdf"):
        make_wam_station(WamScenario(model_file=str(bad)))
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='r'><link name='a'><inertial></link></robot>")
    bad.write_text(f"directives:\n- add_model: {{name: wam, file: {broken}}}\n")
    with pytest.raises(ValueError, match="cannot"):
        make_wam_station(WamScenario(model_file=str(bad)))


def test_controller_plant_matches_scene_arm():
    station = make_wam_station(WamScenario())
    plant, arm_plant = plant_of(station), controller_of(station).plant
    pc, ac = plant.CreateDefaultContext(), arm_plant.CreateDefaultContext()
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = rng.uniform(-1, 1, 7)
        plant.SetPositions(pc, q)
        arm_plant.SetPositions(ac, q)
        np.testing.assert_allclose(arm_plant.CalcGravityGeneralizedForces(ac),
                                   plant.CalcGravityGeneralizedForces(pc), atol=1e-12)
        np.testing.assert_allclose(arm_plant.CalcMassMatrix(ac), plant.CalcMassMatrix(pc),
                                   atol=1e-12)
        np.testing.assert_allclose(
            arm_plant.GetFrameByName("tip").CalcPoseInWorld(ac).GetAsMatrix4(),
            plant.GetFrameByName("tip").CalcPoseInWorld(pc).GetAsMatrix4(), atol=1e-12)


def test_arm_welded_to_world_with_rotation(tmp_path):
    """The controller's plant follows whatever weld the scene uses (here a turned base)."""
    scene = tmp_path / "turned.dmd.yaml"
    scene.write_text("""directives:
- add_model: {name: wam, file: package://hsmm_drake/wam7/wam7.urdf}
- add_weld:
    parent: world
    child: wam::base_link
    X_PC: {translation: [0.2, -0.1, 0.5], rotation: !Rpy {deg: [0, 0, 90]}}
""")
    scenario = WamScenario(model_file=str(scene), arm_attached_models=[],
                           end_effector_frame="wam::tool_plate",
                           initial_positions=[0, 0.6, 0, 1.6, 0, 0.9, 0])
    station = make_wam_station(scenario)
    scene_plant, arm_plant = plant_of(station), controller_of(station).plant
    pc = scene_plant.CreateDefaultContext()
    ac = arm_plant.CreateDefaultContext()
    for plant, context in ((scene_plant, pc), (arm_plant, ac)):
        plant.SetPositions(context, [0.3, 0.6, 0, 1.6, 0, 0.9, 0])
    np.testing.assert_allclose(
        arm_plant.GetFrameByName("tool_plate").CalcPoseInWorld(ac).GetAsMatrix4(),
        scene_plant.GetFrameByName("tool_plate").CalcPoseInWorld(pc).GetAsMatrix4(), atol=1e-12)
    np.testing.assert_allclose(arm_plant.CalcGravityGeneralizedForces(ac),
                               scene_plant.CalcGravityGeneralizedForces(pc), atol=1e-12)
    _, logs = run(scenario, 1.0)
    assert np.linalg.norm(logs["x"] - logs["x"][0], axis=1).max() < 1e-3


def test_gravity_compensation_alone_holds_pose():
    q = [0.4, 0.9, -0.3, 1.3, 0.5, 0.6, 0.2]
    scenario = WamScenario(initial_positions=q,
                           controller=CompliantControllerConfig.gravity_compensation_only())
    _, logs = run(scenario, 2.0)
    drift = np.linalg.norm(logs["x"] - logs["x"][0], axis=1).max()
    assert drift < 1e-3
    sagging = WamScenario(initial_positions=q, controller=CompliantControllerConfig
                          .gravity_compensation_only().with_changes(compensate_gravity=False))
    _, logs = run(sagging, 0.5)
    assert np.linalg.norm(logs["x"][-1] - logs["x"][0]) > 0.05


def test_closed_loop_follows_straight_reach_and_settles():
    built, logs = run(WamScenario(), 6.0, velocity_field=PointAttractor(TARGET, 1.0))
    x = logs["x"]
    np.testing.assert_allclose(x[0], START, atol=1e-3)
    assert distance_to_segment(x, x[0], TARGET).max() < 0.02
    assert np.linalg.norm(x[-1] - TARGET) < 0.003
    speed = np.linalg.norm(np.diff(x[-100:], axis=0), axis=1) / H
    assert speed.max() < 0.01
    assert_stable(built, logs)


def test_hold_stops_the_arm_and_motion_resumes():
    hold = PerturbationConfig(kind="hold", start=0.5, duration=1.1)
    built, logs = run(WamScenario(perturbations=[hold]), 5.0,
                      velocity_field=PointAttractor(TARGET, 1.0))
    t, x, force = logs["t"], logs["x"], logs["force"]
    during = (t >= hold.start) & (t < hold.end)
    grab = x[np.argmax(during)]
    assert np.linalg.norm(x[during] - grab, axis=1).max() < 0.01
    assert np.linalg.norm(force[during], axis=1).max() <= 30.0  # a hand can stop it
    after = np.searchsorted(t, hold.end + 0.5)
    assert np.linalg.norm(x[after] - grab) > 0.03  # resumed
    assert np.linalg.norm(x[-1] - TARGET) < 0.01
    assert_stable(built, logs)


def test_push_of_30N_in_random_direction_is_stable():
    rng = np.random.default_rng(7)
    direction = rng.normal(size=3)
    push = PerturbationConfig(kind="push", start=0.5, duration=0.5, direction=list(direction),
                              magnitude=30.0)
    built, logs = run(WamScenario(perturbations=[push]), 2.5,
                      velocity_field=PointAttractor(TARGET, 1.0))
    assert_stable(built, logs)
    during = (logs["t"] >= 0.5) & (logs["t"] < 1.0)
    np.testing.assert_allclose(np.linalg.norm(logs["force"][during], axis=1), 30.0)


def test_twenty_random_pushes_in_one_run_are_stable():
    rng = np.random.default_rng(11)
    pushes = [PerturbationConfig(kind="push", start=0.2 + 0.45 * i,
                                 duration=float(rng.uniform(0.1, 0.4)),
                                 direction=list(rng.normal(size=3)),
                                 magnitude=float(rng.uniform(5.0, 30.0))) for i in range(20)]
    built, logs = run(WamScenario(perturbations=pushes), 9.5,
                      velocity_field=PointAttractor(TARGET, 1.0))
    assert_stable(built, logs)
    assert np.linalg.norm(logs["force"], axis=1).max() > 25.0


def test_weighter_and_bank_plug_in():
    targets = [TARGET, START + [0.1, -0.2, -0.1]]
    built, logs = run(WamScenario(), 4.0, weighter=ConstantWeighter([0.5, 0.5]),
                      bank=TwoAttractorBank(targets))
    np.testing.assert_allclose(logs["x"][-1], np.mean(targets, axis=0), atol=0.01)


def test_station_ports_follow_the_naming_convention():
    station = make_wam_station(WamScenario())
    inputs = {station.get_input_port(i).get_name() for i in range(station.num_input_ports())}
    outputs = {station.get_output_port(i).get_name() for i in range(station.num_output_ports())}
    assert inputs == {"velocity_command", "applied_spatial_force"}
    assert outputs >= {"wam.state", "wam.tip_position", "wam.tip_velocity", "wam.torque_commanded",
                       "plant_state", "body_poses", "body_spatial_velocities", "query_object",
                       "contact_results"}
    assert station.GetOutputPort("wam.state").size() == 14
    assert not station.HasDirectFeedthrough(station.GetInputPort("velocity_command").get_index(),
                                            station.GetOutputPort("wam.tip_position").get_index())


def test_the_controller_keeps_its_plant_context_in_its_own_context():
    """Two simulations of one station do not share the controller's plant context."""
    built = Built(WamScenario(), velocity_field=PointAttractor(TARGET, 1.0))
    a, b = Simulator(built.diagram), Simulator(built.diagram)
    for sim in (a, b):
        sim.Initialize()
    a.AdvanceTo(0.5)
    controller = built.controller
    ctx_a = controller.GetMyContextFromRoot(a.get_context())
    ctx_b = controller.GetMyContextFromRoot(b.get_context())
    pa = controller.get_measured_position_output_port().Eval(ctx_a)
    pb = controller.get_measured_position_output_port().Eval(ctx_b)
    assert np.linalg.norm(pa - pb) > 1e-3               # a moved, b did not
    np.testing.assert_allclose(pb, START, atol=1e-3)


def test_wiring_errors_name_the_problem():
    builder = DiagramBuilder()
    station = builder.AddSystem(make_wam_station(WamScenario()))
    with pytest.raises(ValueError, match="not a Drake System"):
        add_force_sources(builder, station, [object()])
    with pytest.raises(ValueError, match="no output port 'spatial_forces'"):
        add_force_sources(builder, station, [ConstantWeighter([1.0])])
    with pytest.raises(ValueError, match="camera"):
        make_wam_station(WamScenario(camera_position=[1, 0, 1]))


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat()


def test_meshcat_recording_exports_html(meshcat, tmp_path):
    built = Built(WamScenario(camera_position=[1.2, 0.0, 1.4], camera_target=[0.0, 0.0, 0.9]),
                  meshcat=meshcat, velocity_field=PointAttractor(TARGET, 1.0))
    built.simulate(1.0)
    html = meshcat.StaticHtml()
    (tmp_path / "wam.html").write_text(html)
    assert "<html" in html.lower() and len(html) < 6e6
    assert meshcat.HasPath("/drake/visualizer/wam")
