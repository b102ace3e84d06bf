"""System test of the model railway task (Sec. IV, Fig. 3 bottom), at small scale.

Learns once from two kinesthetic demonstrations (the train in the hand), then reproduces the
task with GMM (w1 = 1, w2 = 0) and tHSMM (w1 = 0, w2 = 1), once without perturbation and once
with a 1.1 s hold that begins when the normal run's car is at ``RailwayConfig.hold_s`` (in
the first curve). As in the paper: without perturbation both keep the train on its track;
after the hold GMM keeps the path and the train, tHSMM takes a shortcut and derails it.
"""

import base64
import re
import warnings

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from hsmm_drake.scenes import robot_task
from hsmm_drake.scenes.railway_task import (GRASP_FRAME, MARKER, RailwayResult, RailwayTask, start_positions,
                                            track)
from hsmm_drake.scenes.station import (add_force_sources, grasps_of, make_perturbation_source,
                                       make_wam_station, plant_of)


@pytest.fixture(scope="module")
def task():
    return RailwayTask()


@pytest.fixture(scope="module")
def demos(task):
    return robot_task.record_demonstrations(task)


@pytest.fixture(scope="module")
def skill(task, demos):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return robot_task.learn(task, demos)


@pytest.fixture(scope="module")
def runs(skill, task):
    out = {}
    for w in ("gmm", "thsmm"):
        normal = robot_task.run(task, skill, w)
        start, duration = task.default_hold(normal)
        meshcat = Meshcat() if w == "thsmm" else None     # record the run that derails
        out[w] = {"normal": normal, "held": robot_task.run(task, skill, w, start, duration, meshcat),
                  "meshcat": meshcat}
    return out


def test_start_pose_puts_the_tip_on_the_coupling(task):
    from hsmm_drake.models import find_frame

    station = make_wam_station(task.scenario())
    plant = plant_of(station)
    context = plant.CreateDefaultContext()
    tip = find_frame(plant, GRASP_FRAME).CalcPoseInWorld(context)
    assert np.allclose(tip.translation(), track().coupling_point(0.0), atol=1e-6)
    assert tip.rotation().matrix()[2, 2] < -0.999      # the pusher points down
    assert len(start_positions()) == 7
    assert len(grasps_of(station)) == 1 and station.HasOutputPort("railway.state")


class _NoForce(LeafSystem):
    """A force source that reads the plant's state and pushes nothing."""

    def __init__(self, plant):
        super().__init__()
        self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            lambda context, output: output.set_value([]))


def test_force_sources_are_merged_with_the_perturbation(task):
    scenario = task.scenario([robot_task.hold(0.01, 0.02)])
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_wam_station(scenario))
    plant = plant_of(station)
    added = builder.AddSystem(_NoForce(plant))
    sources = add_force_sources(builder, station, [make_perturbation_source(station, scenario), added,
                                                   _NoForce(plant), None])
    assert len(sources) == 3
    names = {s.get_name(): s for s in builder.GetSystems()}
    assert names["force_multiplexer"].num_input_ports() == 3      # perturbation + 2 sources


def test_demonstrations_guide_the_train_over_the_bridge(skill, demos):
    assert len(skill.demos) == 2 and skill.hsmm.n_states == 8
    railway = track()
    for demo in demos.positions:
        assert np.linalg.norm(demo[0] - railway.coupling_point(0.0)) < 1e-3
        assert np.linalg.norm(demo[-1] - railway.coupling_point(railway.length)) < 0.01
        assert demo[:, 2].max() > railway.coupling_point(railway.length / 2)[2] - 0.005  # over the deck
    assert np.all(skill.systems.max_symmetric_eigenvalues() < 0)


def test_results_are_typed_and_serializable(runs):
    import json

    result = runs["gmm"]["held"]
    assert isinstance(result, RailwayResult) and result.weighting == "gmm"
    assert result.label == "GMM (w1=1, w2=0)" and result.hold is not None
    json.dumps(result.metrics())
    assert "on track" in result.summary()


@pytest.mark.parametrize("weighting", ["gmm", "thsmm"])
def test_without_perturbation_the_train_stays_on_its_track(runs, weighting):
    result = runs[weighting]["normal"].track
    assert not result["derailed"]
    assert result["completed"]                          # the train reached the end of its track
    assert result["max_lateral_load"] < 0.5 * result["lateral_limit"]


def test_after_a_hold_gmm_keeps_the_path_and_the_train(runs):
    normal, held = runs["gmm"]["normal"].track, runs["gmm"]["held"].track
    assert not held["derailed"] and held["completed"]
    assert held["max_lateral_deviation"] < normal["max_lateral_deviation"] + 0.005


def test_after_a_hold_thsmm_takes_a_shortcut_and_derails(runs):
    held = runs["thsmm"]["held"]
    result = held.track
    assert result["derailed"]
    release = held.hold[0] + held.hold[1]
    assert release <= result["derailment_time"] <= release + 3.0   # soon after the release
    assert result["max_lateral_deviation"] > 3 * runs["thsmm"]["normal"].track["max_lateral_deviation"]


def test_the_recording_shows_the_derailment(runs):
    """The red marker exists in the exported HTML and is animated visible from the derailment on."""
    html = runs["thsmm"]["meshcat"].StaticHtml()
    messages = []
    for chunk in re.findall(r"[A-Za-z0-9+/]{40,}={0,2}", html):
        try:
            messages.append(base64.b64decode(chunk + "=" * (-len(chunk) % 4)))
        except ValueError:
            continue
    path = MARKER.encode()
    assert any(b"set_object" in m and path in m for m in messages)
    assert any(b"set_animation" in m and path in m and b".visible" in m for m in messages)
