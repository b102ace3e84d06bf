"""Kinesthetic teaching: the hand's formula, the reference path and recorded demonstrations."""

import numpy as np
import pytest
from pydrake.multibody.parsing import LoadModelDirectives, ProcessModelDirectives
from pydrake.multibody.plant import MultibodyPlant

from hsmm_drake import models
from hsmm_drake.scenes.station import WamScenario
from hsmm_drake.scenes.teacher import KinestheticTeacher
from hsmm_drake.systems.teacher import GuidingHand, Reference, TeacherPath

START = np.array([0.1242, 0.0, 1.2045])  # the pusher tip in the ready pose
PATH = TeacherPath(via_points=[list(START + [0.05, 0.15, -0.10]),
                               list(START + [0.15, 0.05, -0.20]),
                               list(START + [0.10, -0.15, -0.15])],
                   times=[1.0, 2.0, 3.0], position_noise=0.01, timing_noise=0.08, rest=0.3)


@pytest.fixture(scope="module")
def plant():
    plant = MultibodyPlant(0.002)
    ProcessModelDirectives(LoadModelDirectives(models.resolve_url(models.WAM_ON_TABLE_URL)),
                           plant, models.make_parser(plant))
    plant.Finalize()
    return plant


@pytest.fixture(scope="module")
def recorded():
    teacher = KinestheticTeacher(PATH, seed=4)
    demos, dt = teacher.record(WamScenario(), n_demos=2)
    return teacher, demos, dt


@pytest.mark.parametrize("changes, message", [
    (dict(via_points=[[0, 0]]), "via_points"),
    (dict(times=[1.0, 2.0]), "times"),
    (dict(times=[1.0, 1.0, 2.0]), "increasing"),
    (dict(times=[0.0, 1.0, 2.0]), "increasing"),
    (dict(timing_noise=0.5), "timing_noise"),
    (dict(via_points=[[0, 0, float("inf")]] * 3), "finite"),
])
def test_bad_path_raises(changes, message):
    path = TeacherPath(**{**PATH.__dict__, **changes})
    with pytest.raises(ValueError, match=message):
        path.validate()
    with pytest.raises(ValueError, match=message):
        KinestheticTeacher(path)


def test_reference_passes_via_points_and_rests_at_ends():
    points = np.vstack([START, PATH.via_points])
    ref = Reference([0.0, *PATH.times], points)
    for t, p in zip([0.0, *PATH.times], points):
        np.testing.assert_allclose(ref.position(t), p, atol=1e-12)
    np.testing.assert_allclose(ref.velocity(0.0), 0.0)
    np.testing.assert_allclose(ref.velocity(3.0), 0.0)
    np.testing.assert_allclose(ref.position(5.0), points[-1])
    assert np.linalg.norm(ref.velocity(1.5)) > 0.05
    assert ref.positions([0.0, 1.0]).shape == (2, 3)


def test_sampled_paths_vary_between_demonstrations():
    teacher = KinestheticTeacher(PATH, seed=0)
    rng = np.random.default_rng(0)
    (t1, p1), (t2, p2) = teacher.sample_path(rng), teacher.sample_path(rng)
    assert np.all(np.diff(t1) > 0) and not np.allclose(t1, t2)
    assert 0.001 < np.abs(p1 - p2).max() < 0.1


def test_hand_formula(plant):
    hand = GuidingHand(plant, "pusher::tip", stiffness=1000.0, damping=20.0,
                       rotational_stiffness=2.0, rotational_damping=0.1)
    context = hand.CreateDefaultContext()

    def feed(x):
        pc = plant.CreateDefaultContext()
        plant.SetPositionsAndVelocities(pc, x)
        hand.GetInputPort("body_poses").FixValue(context,
                                                 plant.get_body_poses_output_port().Eval(pc))
        hand.GetInputPort("body_spatial_velocities").FixValue(
            context, plant.get_body_spatial_velocities_output_port().Eval(pc))
        tip = plant.GetFrameByName("tip")
        V = tip.CalcSpatialVelocityInWorld(pc)
        return tip.CalcPoseInWorld(pc), V.translational(), V.rotational()

    x0 = np.r_[0, 0.6, 0, 1.6, 0, 0.9, 0, np.zeros(7)]
    X0, _, _ = feed(x0)
    assert hand.get_spatial_forces_output_port().Eval(context) == []  # no reference yet
    hand.ExecuteInitializationEvents(context)
    ref = Reference([0.0, *PATH.times], np.vstack([X0.translation(), PATH.via_points]))
    hand.set_reference(context, ref)
    X1, v1, w1 = feed(np.r_[0.1, 0.7, 0.1, 1.5, 0.1, 0.8, 0.1, np.full(7, 0.3)])
    context.SetTime(1.3)
    S = X0.rotation().matrix() @ X1.rotation().matrix().T
    e_R = 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])
    F = 1000.0 * (ref.position(1.3) - X1.translation()) + 20.0 * (ref.velocity(1.3) - v1)
    np.testing.assert_allclose(hand.get_force_output_port().Eval(context), F, rtol=1e-12)
    (applied,) = hand.get_spatial_forces_output_port().Eval(context)
    np.testing.assert_allclose(applied.F_Bq_W.translational(), F, rtol=1e-12)
    np.testing.assert_allclose(applied.F_Bq_W.rotational(), 2.0 * e_R - 0.1 * w1, atol=1e-12)
    assert applied.body_index == plant.GetBodyByName("tip").index()


def test_demonstrations_reproduce_teacher_path_within_1cm(recorded):
    teacher, demos, dt = recorded
    assert dt == 0.002 and len(demos) == 2
    for demo, reference, times in zip(demos, teacher.references_, teacher.via_times_):
        assert demo.ndim == 2 and demo.shape[1] == 3 and np.all(np.isfinite(demo))
        assert demo.shape[0] == pytest.approx((times[-1] + PATH.rest) / dt, abs=2)
        error = np.linalg.norm(demo - reference, axis=1)
        assert error.max() < 0.01
        np.testing.assert_allclose(demo[0], START, atol=1e-3)


def test_demonstrations_differ_naturally(recorded):
    teacher, demos, _ = recorded
    ends = [demo[-1] for demo in demos]
    assert 0.002 < np.linalg.norm(ends[0] - ends[1]) < 0.08
    assert demos[0].shape != demos[1].shape or not np.allclose(demos[0], demos[1])
    with pytest.raises(ValueError, match="n_demos"):
        teacher.record(WamScenario(), n_demos=0)
