"""System test of the melody task (Sec. IV): tHSMM keeps the rhythm after a hold, GMM is late."""

import warnings

import numpy as np
import pytest

from hsmm_drake.scenes import robot_task
from hsmm_drake.scenes.melody import BUTTONS, KEY, MelodyResult, MelodyTask


@pytest.fixture(scope="module")
def melody():
    task = MelodyTask()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        skill = robot_task.learn(task)
    runs = {}
    for w in ("thsmm", "gmm"):
        normal = robot_task.run(task, skill, w)
        runs[w] = (normal, robot_task.run(task, skill, w, *task.default_hold(normal)))
    return skill, task.config, runs


def test_demonstrations_and_model(melody):
    skill, config, _ = melody
    assert len(skill.demos) == 2 and skill.hsmm.n_states == 11
    assert np.all(skill.systems.max_symmetric_eigenvalues() <= -config.eps * (1 - 1e-6))


def test_both_weightings_play_the_melody_in_order_with_the_demonstrated_interval(melody):
    _, _, runs = melody
    for w, (normal, _) in runs.items():
        assert isinstance(normal, MelodyResult)
        timing = normal.timing
        assert [n for _, n in timing["presses"]] == list(BUTTONS), w
        assert timing[KEY] == pytest.approx(2.5, abs=0.5), w


def test_after_a_hold_thsmm_keeps_the_interval_and_gmm_is_delayed_by_about_the_hold(melody):
    _, config, runs = melody
    thsmm_normal, thsmm_held = (r.timing for r in runs["thsmm"])
    gmm_normal, gmm_held = (r.timing for r in runs["gmm"])
    assert thsmm_held["order_correct"] and gmm_held["order_correct"]
    assert abs(thsmm_held[KEY] - thsmm_normal[KEY]) < 0.5
    delay = gmm_held[KEY] - gmm_normal[KEY]
    assert delay == pytest.approx(config.hold_duration, abs=0.4)


def test_weights_during_the_hold(melody):
    """GMM's weights freeze while the arm is held; tHSMM's go on with time."""
    _, config, runs = melody
    for w, moving in (("gmm", False), ("thsmm", True)):
        held = runs[w][1]
        t, H = held.weight_times, held.weights
        start, duration = held.hold
        inside = (t > start + 0.1) & (t < start + duration - 0.05)
        change = np.abs(np.diff(H[inside], axis=0)).sum()
        assert (change > 0.5) == moving, (w, change)
