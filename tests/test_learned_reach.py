"""The closed loop on the WAM follows a velocity field learned with the package (issue: the WAM).

A straight reach is taught kinesthetically, learned (HSMM + stable linear systems) and reproduced
with the weighter and the bank in the loop; the arm follows the demonstrated line and settles.
"""

import warnings

import numpy as np
import pytest

from hsmm_drake.scenes.robot_task import learn_skill, reproduce
from hsmm_drake.scenes.wam import WamScenario
from hsmm_drake.systems.teacher import KinestheticTeacher, TeacherPath

START = np.array([0.124, 0.0, 1.205])       # the pusher tip in the scenario's default pose
TARGET = np.array([0.10, -0.25, 0.95])


def _distance_to_segment(X, a, b):
    u = (b - a) / np.linalg.norm(b - a)
    s = np.clip((X - a) @ u, 0.0, np.linalg.norm(b - a))
    return np.linalg.norm(X - (a + s[:, None] * u), axis=1)


@pytest.fixture(scope="module")
def reach():
    scenario = WamScenario()
    teacher = KinestheticTeacher(TeacherPath(via_points=[TARGET.tolist()], times=[2.0], position_noise=0.003,
                                             timing_noise=0.03, rest=0.8), seed=1)
    raw, period = teacher.record(scenario, n_demos=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        skill = learn_skill(raw, period, n_states=3, downsample=10, eps=1.0)
    results = {}
    for name, (w1, w2) in (("gmm", (1.0, 0.0)), ("hsmm", (1.0, 1.0)), ("thsmm", (0.0, 1.0))):
        built, sim = reproduce(skill, scenario, w1, w2, 4.0)
        results[name] = built.end_effector_positions(sim)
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
