"""The WAM model against the published facts (reference/wam-facts.md) and the scene files."""

import os

import numpy as np
import pytest
from pydrake.multibody.parsing import LoadModelDirectives, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import JointActuatorIndex
from pydrake.systems.framework import DiagramBuilder

from hsmm_drake import models

# Standard DH (a, alpha, d) of Barrett's manual, Table 5; frame 0 is 0.346 m above the mount.
DH = [(0, -np.pi / 2, 0), (0, np.pi / 2, 0), (0.045, -np.pi / 2, 0.55),
      (-0.045, np.pi / 2, 0), (0, -np.pi / 2, 0.30), (0, np.pi / 2, 0), (0, 0, 0.06)]
LOWER = [-2.6, -2.0, -2.8, -0.9, -4.76, -1.6, -3.0]
UPPER = [2.6, 2.0, 2.8, 3.1, 1.24, 1.6, 3.0]
EFFORT = [60, 80, 50, 25, 6.5, 6.5, 1.3]
VELOCITY = [2, 2, 2, 2, 4, 4, 4]
REFLECTED = [0.2052, 0.1888, 0.0669, 0.0346, 0.00323, 0.00323, 0.000317]
DAMPING = [1.27, 1.15, 0.41, 0.23, 0.016, 0.016, 0.0027]
LINK_MASSES = {"shoulder_yaw_link": 10.76768767, "shoulder_pitch_link": 3.87493756,
               "upper_arm_link": 1.80228141, "forearm_link": 2.40016804,
               "wrist_yaw_link": 0.12376019, "wrist_pitch_link": 0.41797364,
               "wrist_palm_link": 0.06864753}
MOVING_MASS = 19.4555
SHOULDER_HEIGHT = 0.346


def dh_transform(a, alpha, d, theta):
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                     [0, sa, ca, d], [0, 0, 0, 1]])


def dh_tool_plate(q):
    """Pose of the tool plate in the base (mount) frame from the DH table."""
    T = np.eye(4)
    T[2, 3] = SHOULDER_HEIGHT
    for (a, alpha, d), theta in zip(DH, q):
        T = T @ dh_transform(a, alpha, d, theta)
    return T


@pytest.fixture(scope="module")
def arm():
    plant = MultibodyPlant(0.0)
    wam = models.make_parser(plant).AddModelsFromUrl(models.WAM_URL)[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", wam))
    plant.Finalize()
    return plant, wam, plant.CreateDefaultContext()


def test_model_parses_as_seven_dof_arm(arm):
    plant, wam, _ = arm
    assert plant.num_positions() == plant.num_velocities() == plant.num_actuators() == 7
    names = [plant.get_joint(j).name() for j in plant.GetJointIndices(wam)
             if plant.get_joint(j).num_velocities() == 1]
    assert names == [f"wam_joint_{i}" for i in range(1, 8)]
    assert plant.HasFrameNamed("tool_plate", wam)


def test_moving_mass_matches_ac02_within_one_percent(arm):
    plant, wam, _ = arm
    bodies = [plant.get_body(b) for b in plant.GetBodyIndices(wam)]
    masses = {b.name(): b.default_mass() for b in bodies}
    for name, mass in LINK_MASSES.items():
        assert masses[name] == pytest.approx(mass, rel=1e-9)
    moving = sum(m for name, m in masses.items() if name != "base_link")
    assert moving == pytest.approx(MOVING_MASS, rel=0.01)
    assert sum(masses.values()) == pytest.approx(29.4, rel=0.01)


def test_forward_kinematics_reproduces_dh_table(arm):
    plant, wam, context = arm
    rng = np.random.default_rng(3)
    base, tool = plant.GetFrameByName("base_link", wam), plant.GetFrameByName("tool_plate", wam)
    for _ in range(50):
        q = rng.uniform(LOWER, UPPER)
        plant.SetPositions(context, q)
        X = plant.CalcRelativeTransform(context, base, tool).GetAsMatrix4()
        np.testing.assert_allclose(X, dh_tool_plate(q), atol=1e-12)


def test_reach_matches_published_values(arm):
    plant, wam, context = arm
    base, tool = plant.GetFrameByName("base_link", wam), plant.GetFrameByName("tool_plate", wam)
    wrist = plant.GetFrameByName("wrist_pitch_link", wam)
    shoulder = np.array([0, 0, SHOULDER_HEIGHT])
    best_tool = best_wrist = 0.0
    for q4 in np.linspace(LOWER[3], UPPER[3], 801):
        plant.SetPositions(context, [0, 0, 0, q4, 0, 0, 0])
        p_tool = plant.CalcRelativeTransform(context, base, tool).translation()
        p_wrist = plant.CalcRelativeTransform(context, base, wrist).translation()
        best_tool = max(best_tool, np.linalg.norm(p_tool - shoulder))
        best_wrist = max(best_wrist, np.linalg.norm(p_wrist - shoulder))
    assert best_tool == pytest.approx(0.915, rel=0.01)
    assert best_wrist == pytest.approx(0.855, rel=0.01)
    plant.SetPositions(context, np.zeros(7))
    top = plant.CalcRelativeTransform(context, base, tool).translation()
    np.testing.assert_allclose(top, [0, 0, 1.256], atol=1e-9)


def test_limits_actuators_and_damping_as_published(arm):
    plant, _, _ = arm
    np.testing.assert_array_equal(plant.GetPositionLowerLimits(), LOWER)
    np.testing.assert_array_equal(plant.GetPositionUpperLimits(), UPPER)
    np.testing.assert_array_equal(plant.GetEffortUpperLimits(), EFFORT)
    np.testing.assert_array_equal(plant.GetVelocityUpperLimits(), VELOCITY)
    reflected = [plant.get_joint_actuator(JointActuatorIndex(i)).default_reflected_inertia()
                 for i in range(7)]
    np.testing.assert_allclose(reflected, REFLECTED, rtol=0.005)
    damping = [plant.get_joint_actuator(JointActuatorIndex(i)).joint().default_damping()
               for i in range(7)]
    np.testing.assert_allclose(damping, DAMPING)


def test_mass_matrix_includes_reflected_rotor_inertia(arm):
    plant, _, context = arm
    plant.SetPositions(context, [0, 0.6, 0, 1.6, 0, 0.9, 0])
    M = plant.CalcMassMatrix(context)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    assert M[0, 0] > REFLECTED[0] and M[6, 6] > REFLECTED[6]


@pytest.fixture(scope="module")
def scene():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.002)
    parser = models.make_parser(plant)
    ProcessModelDirectives(LoadModelDirectives(models.resolve_url(models.WAM_ON_TABLE_URL)),
                           plant, parser)
    plant.Finalize()
    diagram = builder.Build()
    return plant, scene_graph, diagram, diagram.CreateDefaultContext()


def test_scene_places_arm_on_table(scene):
    plant, _, diagram, context = scene
    pc = plant.GetMyContextFromRoot(context)
    for name in ("table", "wam", "pusher"):
        assert plant.HasModelInstanceNamed(name)
    base = plant.GetBodyByName("base_link").EvalPoseInWorld(pc)
    np.testing.assert_allclose(base.translation(), [-0.5, 0, 0.75])
    assert plant.num_positions() == 7
    np.testing.assert_allclose(plant.GetPositions(pc), [0, 0.6, 0, 1.6, 0, 0.9, 0])
    tip = plant.GetFrameByName("tip").CalcPoseInWorld(pc)
    tool = plant.GetFrameByName("tool_plate").CalcPoseInWorld(pc)
    np.testing.assert_allclose(tool.inverse().multiply(tip.translation()), [0, 0, 0.12],
                               atol=1e-12)


@pytest.mark.parametrize("q", [[0, 0, 0, 0, 0, 0, 0], [0, 0.6, 0, 1.6, 0, 0.9, 0],
                               [0, -1.95, 0, 3.05, 0, 0, 0], [0, -2.0, 0, 3.13, 0, 0, 0]])
def test_no_collision_in_standard_poses(scene, q):
    plant, scene_graph, _, context = scene
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q)
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    assert query.ComputePointPairPenetration() == []


def test_models_dir_and_urls(monkeypatch, tmp_path):
    assert (models.models_dir() / "package.xml").is_file()
    assert os.path.isfile(models.resolve_url(models.WAM_URL))
    assert models.resolve_url("/a/plain/path.urdf") == "/a/plain/path.urdf"
    with pytest.raises(ValueError, match="unknown package"):
        models.resolve_url("package://no_such_package/x.urdf")
    monkeypatch.setenv(models.ENV_VAR, str(tmp_path))
    with pytest.raises(FileNotFoundError, match="package.xml"):
        models.models_dir()


def test_model_is_self_contained_and_original():
    """No meshes or references to other packages: primitives only."""
    text = open(models.resolve_url(models.WAM_URL)).read()
    assert "<mesh" not in text and "package://" not in text
