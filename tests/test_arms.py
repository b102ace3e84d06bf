"""The arm registry (hsmm_drake.station): URDFs as Drake gets them, stations on other arms, the
placement within reach and the start posture, one short closed-loop run per arm.

The Panda, UR5 and xArm7 tests need the example-robot-data wheel (the ``robots`` extra, also in
``test``); they are skipped without it. The rest runs on the package's own WAM model.
"""

import struct
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from hsmm_drake.models import find_frame
from hsmm_drake.scenes.station import (WamScenario, controller_of, load_wam_scenario, make_wam_station, plant_of,
                                       resolve_robot)
from hsmm_drake.station import arm_names, get_arm, place_arm, start_posture
from hsmm_drake.station.arms import (ARMS, DRAKE_XMLNS, ArmSpec, example_robot_data_dir, prepare_urdf, read_stl,
                                     register_arm)
from hsmm_drake.station.placement import arm_model, reachable

from helpers import PointAttractor

needs_robots = pytest.mark.skipif(example_robot_data_dir() is None,
                                  reason="example-robot-data is not installed (pip install 'hsmm_drake[robots]')")

URDF = """<robot name="two">
  <link name="world"/>
  <joint name="world_joint" type="fixed"><parent link="world"/><child link="base"/></joint>
  <link name="base"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="upper"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="finger"/>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/><axis xyz="0 0 1"/>
    <limit effort="40" lower="-1" upper="1" velocity="2"/><dynamics damping="0.5" friction="1"/></joint>
  <joint name="grip" type="prismatic"><parent link="upper"/><child link="finger"/>
    <limit effort="10" lower="0" upper="0.04" velocity="0.2"/></joint>
  <gazebo reference="base"/>
</robot>"""


# ---- the URDF as Drake gets it -------------------------------------------------------------------

def test_prepare_urdf_drops_the_world_weld_locks_joints_and_adds_transmissions():
    root = ET.fromstring(prepare_urdf(URDF, ["grip"]))
    assert "world" not in [link.get("name") for link in root.findall("link")]
    joints = {j.get("name"): j for j in root.findall("joint")}
    assert "world_joint" not in joints and joints["grip"].get("type") == "fixed"
    assert joints["shoulder"].find("dynamics").get("friction") is None
    assert joints["shoulder"].find("dynamics").get("damping") == "0.5"
    assert [t.find("joint").get("name") for t in root.findall("transmission")] == ["shoulder"]
    assert root.find("gazebo") is None
    group = root.find(f"{{{DRAKE_XMLNS}}}collision_filter_group")
    assert [m.get("link") for m in group.findall(f"{{{DRAKE_XMLNS}}}member")] == ["base", "upper"]


def test_prepared_urdf_parses_to_a_fully_actuated_arm_with_the_model_effort():
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    (model,) = Parser(plant).AddModelsFromString(prepare_urdf(URDF, ["grip"]), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", model))
    plant.Finalize()
    assert plant.num_positions() == plant.num_actuators() == 1
    assert plant.GetEffortUpperLimits().tolist() == [40.0]
    assert plant.GetVelocityUpperLimits().tolist() == [2.0]


@pytest.mark.parametrize("text, match", [
    ("<robot", "not valid XML"),
    ("<model/>", "not <robot>"),
    (URDF.replace('effort="40" ', ""), "no effort limit"),
])
def test_prepare_urdf_rejects_bad_models(text, match):
    with pytest.raises(ValueError, match=match):
        prepare_urdf(text)


def test_prepare_urdf_names_a_missing_locked_joint():
    with pytest.raises(ValueError, match="elbow"):
        prepare_urdf(URDF, ["elbow"])


def test_read_stl_binary_and_ascii(tmp_path):
    triangles = [((0, 0, 0), (1, 0, 0), (0, 1, 0)), ((1, 0, 0), (1, 1, 0), (0, 1, 0))]
    binary = tmp_path / "b.stl"
    data = b"\0" * 80 + struct.pack("<I", 2)
    for tri in triangles:
        data += struct.pack("<3f", 0, 0, 1) + b"".join(struct.pack("<3f", *v) for v in tri) + b"\0\0"
    binary.write_bytes(data)
    ascii_ = tmp_path / "a.stl"
    ascii_.write_text("solid t\n" + "".join(
        "facet normal 0 0 1\nouter loop\n" + "".join(f"vertex {x} {y} {z}\n" for x, y, z in tri)
        + "endloop\nendfacet\n" for tri in triangles) + "endsolid t\n")
    for path in (binary, ascii_):
        vertices, faces = read_stl(path)
        assert vertices.shape == (4, 3) and faces.shape == (2, 3)
        assert np.allclose(vertices[faces[0]], triangles[0])
    (tmp_path / "bad.stl").write_text("solid nothing\nendsolid\n")
    with pytest.raises(ValueError, match="STL"):
        read_stl(tmp_path / "bad.stl")


# ---- the registry ----------------------------------------------------------------------------------

def test_registry_names_and_errors():
    assert arm_names()[:4] == ["wam", "panda", "ur5", "xarm7"]
    with pytest.raises(ValueError, match="unknown robot 'kuka'.*panda"):
        get_arm("kuka")
    with pytest.raises(ValueError, match="not found"):
        get_arm("nowhere.yaml")
    with pytest.raises(ValueError, match="flange_frame"):
        register_arm(ArmSpec(name="x", urdf="a.urdf", base_frame="b"))
    with pytest.raises(ValueError, match="'wam'"):
        register_arm(ArmSpec(name="wam", urdf="a.urdf", base_frame="b", flange_frame="c"))


def test_the_wam_scenario_is_unchanged_by_the_registry():
    scenario = WamScenario()
    assert resolve_robot(scenario) is scenario
    assert scenario.robot == "wam" and scenario.arm_model == "wam"


def test_another_arm_refuses_the_wam_scene_fields(tmp_path, monkeypatch):
    monkeypatch.setenv("HSMM_DRAKE_CACHE", str(tmp_path))
    try:
        with pytest.raises(ValueError, match="brings its own scene"):
            resolve_robot(WamScenario(robot=_own_arm_yaml(tmp_path), arm_model="robot"))
    finally:
        ARMS.pop("my_wam", None)


def _own_arm_yaml(tmp_path):
    """The WAM's URDF registered as a user's own arm (rewritten like any other)."""
    path = tmp_path / "my_arm.yaml"
    path.write_text("name: my_wam\nurdf: package://hsmm_drake/wam7/wam7.urdf\nbase_frame: base_link\n"
                    "flange_frame: tool_plate\nready_posture: [0, 0.6, 0, 1.6, 0, 0.9, 0]\n"
                    "wrist_links: [wrist_yaw_link, wrist_pitch_link, wrist_palm_link]\n")
    return str(path)


def test_an_own_arm_from_yaml_builds_a_station(tmp_path, monkeypatch):
    monkeypatch.setenv("HSMM_DRAKE_CACHE", str(tmp_path))
    scenario = load_wam_scenario(data=f"robot: {_own_arm_yaml(tmp_path)}\narm_mount: [-0.45, 0.0, 0.75]\n")
    try:
        station = make_wam_station(scenario)
        plant, controller = plant_of(station), controller_of(station)
        arm = plant.GetModelInstanceByName("my_wam")
        assert plant.num_actuated_dofs(arm) == plant.num_positions(arm) == 7
        assert controller.plant.GetEffortUpperLimits().tolist() == [60, 80, 50, 25, 6.5, 6.5, 1.3]
        base = plant.GetFrameByName("base_link", arm).CalcPoseInWorld(plant.CreateDefaultContext())
        assert np.allclose(base.translation(), [-0.45, 0.0, 0.75])
        assert np.allclose(controller.config.joint_damping, 0.003 * controller.plant.GetEffortUpperLimits())
    finally:
        ARMS.pop("my_wam", None)


# ---- the other arms --------------------------------------------------------------------------------

EXPECTED = {   # joints, effort limits (N m) and velocity limits (rad/s) of the URDFs
    "panda": (7, [87, 87, 87, 87, 12, 12, 12], [2.175] * 4 + [2.61] * 3),
    "ur5": (6, [150, 150, 150, 28, 28, 28], [3.15] * 3 + [3.2] * 3),
    "xarm7": (7, [50, 50, 30, 30, 30, 20, 20], [3.14] * 7),
}


def _run(scenario, target, duration):
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_wam_station(scenario))
    field = builder.AddSystem(PointAttractor(target, 1.5))
    builder.Connect(station.GetOutputPort("wam.tip_position"), field.get_input_port())
    builder.Connect(field.get_output_port(), station.GetInputPort("velocity_command"))
    h = scenario.control_period
    tip = LogVectorOutput(station.GetOutputPort("wam.tip_position"), builder, h)
    state = LogVectorOutput(station.GetOutputPort("wam.state"), builder, h)
    torque = LogVectorOutput(station.GetOutputPort("wam.torque_commanded"), builder, h)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    return station, tip.FindLog(context).data(), state.FindLog(context).data(), torque.FindLog(context).data()


@needs_robots
@pytest.mark.parametrize("robot", ["panda", "ur5", "xarm7"])
def test_station_on_arm_reads_limits_and_reaches_a_point(robot):
    n, effort, velocity = EXPECTED[robot]
    scenario = WamScenario(robot=robot)
    start = np.array(scenario_tip(scenario))
    target = start + [0.08, 0.08, -0.06]
    station, tip, q, tau = _run(scenario, target, 2.5)
    arm = controller_of(station).plant
    assert arm.num_positions() == arm.num_actuators() == n
    assert np.allclose(arm.GetEffortUpperLimits(), effort)
    assert np.allclose(arm.GetVelocityUpperLimits(), velocity)
    # It tracks the field: within 1 cm after 2.5 s; the xArm7 lags (its URDF's joint damping of
    # 2-10 N m s/rad, which the controller leaves uncompensated as it does the WAM's 0.4-1.3).
    assert np.linalg.norm(tip[:, -1] - target) < (0.04 if robot == "xarm7" else 0.01)
    low, high = arm.GetPositionLowerLimits()[:, None], arm.GetPositionUpperLimits()[:, None]
    assert np.all(q[:n] >= low) and np.all(q[:n] <= high)
    assert np.all(np.abs(tau) <= arm.GetEffortUpperLimits()[:, None] + 1e-9)


def scenario_tip(scenario):
    station = make_wam_station(scenario)
    plant = plant_of(station)
    return find_frame(plant, "pusher::tip").CalcPoseInWorld(plant.CreateDefaultContext()).translation()


@needs_robots
def test_panda_fingers_are_locked_and_its_base_stands_at_the_mount():
    station = make_wam_station(WamScenario(robot="panda", arm_mount=[-0.4, 0.1, 0.75]))
    plant = plant_of(station)
    panda = plant.GetModelInstanceByName("panda")
    assert plant.num_positions(panda) == 7 and plant.num_actuated_dofs(panda) == 7
    base = plant.GetFrameByName("panda_link0", panda).CalcPoseInWorld(plant.CreateDefaultContext())
    assert np.allclose(base.translation(), [-0.4, 0.1, 0.75])


@needs_robots
@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_melody_is_placed_within_reach_and_starts_above_white(robot):
    from hsmm_drake.scenes.melody import MelodyTask

    task = MelodyTask(robot=robot)
    points = np.asarray(task.teacher_path().via_points)
    mount = place_arm(robot, points)
    assert reachable(robot, points, mount)
    assert -0.62 <= mount[0] < points[:, 0].min() and mount[1:] == [0.0, 0.75]
    scenario = task.scenario()
    assert scenario.arm_mount == mount
    tip = scenario_tip(scenario)
    assert np.allclose(tip, points[0] + [0, 0, task.config.start_height], atol=1e-3)
    model = arm_model(robot)
    q = np.asarray(scenario.initial_positions)
    assert np.all(q >= model.low - 1e-6) and np.all(q <= model.high + 1e-6)


@needs_robots
def test_railway_on_the_panda_starts_on_the_coupling():
    from hsmm_drake.scenes.railway_task import RailwayConfig, railway_scenario, track

    scenario = railway_scenario(RailwayConfig(robot="panda"))
    assert np.allclose(scenario_tip(scenario), track().coupling_point(0.0), atol=1e-3)


@needs_robots
def test_start_posture_names_an_unreachable_point():
    with pytest.raises(ValueError, match="no posture"):
        start_posture("panda", [-0.4, 0.0, 0.75], [2.0, 0.0, 0.8])


# ---- the command line ------------------------------------------------------------------------------

@pytest.mark.parametrize("command", ["melody", "railway", "live"])
def test_cli_robot_option(command, capsys):
    from hsmm_drake.cli import build_parser, main

    assert build_parser().parse_args([command, "--robot", "panda"]).robot == "panda"
    assert build_parser().parse_args([command]).robot == "wam"
    with pytest.raises(SystemExit) as exit_:
        main([command, "--robot", "kuka"])
    assert exit_.value.code == 2
    assert "unknown robot 'kuka'" in capsys.readouterr().err


def test_cli_refuses_a_model_of_another_arm(tmp_path, capsys):
    from hsmm_drake.cli import main
    from hsmm_drake.skill import Skill

    t = np.linspace(0, 1, 40)[:, None]
    demos = [np.hstack([t, t ** 2, 0 * t]) + 0.01 * k for k in range(2)]
    path = Skill.fit(demos, 0.05, 2, order=1).save(tmp_path / "m.npz", {"task": "melody", "robot": "panda"})
    assert main(["melody", "--model", str(path), "--runs", "0", "--no-html", "--out", str(tmp_path)]) == 2
    assert "learned on the panda arm, not on wam" in capsys.readouterr().err
    from hsmm_drake.cli._common import check_model_file

    second = Skill.fit(demos, 0.05, 2).save(tmp_path / "m2.npz", {"task": "melody"})
    assert check_model_file("--model", second, task="melody", n_dims=3).order == 2   # a second-order skill runs too


def test_the_wam_at_another_mount():
    station = make_wam_station(WamScenario(arm_mount=[-0.45, 0.05, 0.75]))
    plant = plant_of(station)
    base = plant.GetFrameByName("base_link", plant.GetModelInstanceByName("wam"))
    assert np.allclose(base.CalcPoseInWorld(plant.CreateDefaultContext()).translation(), [-0.45, 0.05, 0.75])


@needs_robots
@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_a_learned_reach_on_the_arm(robot):
    """A straight reach taught kinesthetically on the arm, learned and reproduced (tHSMM) with the
    weighter and the bank in the loop: the arm follows the taught line and settles at its end."""
    import warnings

    from hsmm_drake.scenes import robot_task
    from hsmm_drake.scenes.robot_task import RobotTask, TaskConfig, learn_skill
    from hsmm_drake.systems.teacher import TeacherPath

    start = np.asarray(scenario_tip(WamScenario(robot=robot)))
    target = start + [0.05, -0.15, -0.12]

    class Reach(RobotTask):
        name = "reach"

        def scenario(self, perturbations=()):
            return WamScenario(robot=robot, perturbations=list(perturbations))

        def teacher_path(self):
            return TeacherPath(via_points=[target.tolist()], times=[2.0], position_noise=0.003, timing_noise=0.03,
                               rest=0.8)

        @property
        def run_duration(self):
            return 4.0

    task = Reach(TaskConfig(n_states=3, eps=1.0, seed=1, attractors="segment_ends", robot=robot))
    raw, period = robot_task.record_demonstrations(task)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        skill = learn_skill((raw, period), n_states=3, downsample=10, eps=1.0)
    X = robot_task.run(task, skill, "thsmm").positions
    end = np.mean([d[-1] for d in raw], axis=0)
    a, b = raw[0][0], end
    u = (b - a) / np.linalg.norm(b - a)
    s = np.clip((X - a) @ u, 0.0, np.linalg.norm(b - a))
    assert np.linalg.norm(X - (a + s[:, None] * u), axis=1).max() < 0.02
    assert np.linalg.norm(X[-1] - end) < 0.01
