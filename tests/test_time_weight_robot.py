"""The time-space knob learned from a held kinesthetic demonstration on the WAM (the paper's future
work): the melody's teacher catches up, so time; the railway's teacher resumes, so space; and the
estimated knob reproduces the paper's outcomes under a 1.1 s hold."""

from __future__ import annotations

import warnings

import pytest

from hsmm_drake.mechanism import WeightingChoice
from hsmm_drake.scenes import robot_task
from hsmm_drake.scenes.melody import MelodyTask
from hsmm_drake.scenes.railway_task import RailwayTask


@pytest.fixture(scope="module", params=["melody", "railway"])
def estimated(request):
    task = MelodyTask() if request.param == "melody" else RailwayTask()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        skill = robot_task.learn(task)
        estimate, _ = robot_task.estimate_task_time_weight(task, skill)
    return task, skill, estimate


def test_the_estimate_is_time_for_the_melody_and_space_for_the_railway(estimated):
    task, _, estimate = estimated
    if task.name == "melody":
        assert estimate.time > 0.8
    else:
        assert estimate.time < 0.2
    low, high = estimate.interval
    assert low <= estimate.time <= high


def test_the_estimated_knob_gives_the_papers_outcome_under_a_hold(estimated):
    task, skill, estimate = estimated
    choice = WeightingChoice("timespace", (("time", estimate.time),))
    normal = robot_task.run(task, skill, choice)
    start, duration = task.default_hold(normal)
    held = robot_task.run(task, skill, choice, start, duration)
    if task.name == "melody":
        key = "leave_white_to_reach_red"
        assert abs(held.timing[key] - normal.timing[key]) <= 0.5
    else:
        assert not held.track["derailed"]
