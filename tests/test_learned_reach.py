"""The closed loop on the WAM follows a velocity field learned with the package (issue: the WAM).

A straight reach is taught kinesthetically, learned (HSMM + stable linear systems) and reproduced
with the weighter and the bank in the loop; the arm follows the demonstrated line and settles.
"""

import warnings

import numpy as np
import pytest

from hsmm_drake.scenes import robot_task
from hsmm_drake.scenes.robot_task import RobotTask, TaskConfig, learn_skill
from hsmm_drake.scenes.station import WamScenario
from hsmm_drake.systems.teacher import TeacherPath

START = np.array([0.124, 0.0, 1.205])       # the pusher tip in the scenario's default pose
TARGET = np.array([0.10, -0.25, 0.95])


def _distance_to_segment(X, a, b):
    u = (b - a) / np.linalg.norm(b - a)
    s = np.clip((X - a) @ u, 0.0, np.linalg.norm(b - a))
    return np.linalg.norm(X - (a + s[:, None] * u), axis=1)


class Reach(RobotTask):
    """The smallest task: a straight reach, with nothing to monitor (the protocol's defaults)."""

    name = "reach"

    def scenario(self, perturbations=()):
        return WamScenario(perturbations=list(perturbations))

    def teacher_path(self):
        return TeacherPath(via_points=[TARGET.tolist()], times=[2.0], position_noise=0.003, timing_noise=0.03,
                           rest=0.8)

    @property
    def run_duration(self):
        return 4.0


@pytest.fixture(scope="module")
def reach():
    task = Reach(TaskConfig(n_states=3, eps=1.0, seed=1, attractors="segment_ends"))
    raw, period = robot_task.record_demonstrations(task)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        skill = learn_skill((raw, period), n_states=3, downsample=10, eps=1.0)
    results = {}
    for name in ("w1=1,w2=0", "w1=1,w2=1", "w1=0,w2=1"):
        result = robot_task.run(task, skill, name)
        results[result.weighting] = result.positions
    assert set(results) == {"gmm", "hsmm", "thsmm"}
    return raw, results


def test_demonstrations_are_straight_reaches(reach):
    raw, _ = reach
    start = raw[0][0]
    for demo in raw:
        assert _distance_to_segment(demo, start, TARGET).max() < 0.01


@pytest.mark.parametrize("name", ["gmm", "hsmm", "thsmm"])
def test_reproduction_follows_the_learned_field_within_2_cm_and_settles(reach, name):
    raw, results = reach
    X = results[name]
    end = np.mean([d[-1] for d in raw], axis=0)
    assert np.all(np.isfinite(X))
    assert _distance_to_segment(X, raw[0][0], end).max() < 0.02
    assert np.linalg.norm(X[-1] - end) < 0.01
    assert np.linalg.norm(X[-1] - X[-50]) < 1e-3        # settled: < 1 mm in the last 0.1 s
