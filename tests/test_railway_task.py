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
from pydrake.systems.framework import LeafSystem

from hsmm_drake.scenes.railway_task import (GRASP_FRAME, MARKER, RailwayConfig, RailwayRig, learn,
                                            railway_scenario, run_railway, start_positions,
                                            time_at_arc_length, track)
from hsmm_drake.scenes.robot_task import hold
from hsmm_drake.scenes.wam import build_wam_diagram


@pytest.fixture(scope="module")
def config():
    return RailwayConfig()


@pytest.fixture(scope="module")
def skill(config):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return learn(config)


@pytest.fixture(scope="module")
def runs(skill, config):
    out = {}
    for w in ("gmm", "thsmm"):
        normal = run_railway(skill, config, w)
        start = time_at_arc_length(normal, config.hold_s)
        meshcat = Meshcat() if w == "thsmm" else None     # record the run that derails
        out[w] = {"normal": normal, "held": run_railway(skill, config, w, start, config.hold_duration, meshcat)}
    return out


def test_start_pose_puts_the_tip_on_the_coupling():
    from hsmm_drake.models import find_frame

    built = build_wam_diagram(railway_scenario())
    context = built.plant.CreateDefaultContext()
    tip = find_frame(built.plant, GRASP_FRAME).CalcPoseInWorld(context)
    assert np.allclose(tip.translation(), track().coupling_point(0.0), atol=1e-6)
    assert tip.rotation().matrix()[2, 2] < -0.999      # the pusher points down
    assert len(start_positions()) == 7


class _NoForce(LeafSystem):
    """A force source that reads the plant's state and pushes nothing."""

    def __init__(self, plant):
        super().__init__()
        self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            lambda context, output: output.set_value([]))


def test_extra_force_sources_are_merged_with_the_perturbation(config):
    rig = RailwayRig(config)
    extra = []

    def sources(builder, plant):
        extra.append(builder.AddSystem(_NoForce(plant)))
        extra.append(_NoForce(plant))          # not added: the builder adds it
        return extra

    built = build_wam_diagram(railway_scenario([hold(0.01, 0.02)]), extra_force_sources=sources,
                              **rig.hooks())
    assert built.force_sources == extra and set(built.monitors) >= {"track", "train_log"}
    names = {s.get_name(): s for s in built.diagram.GetSystems()}
    assert names["force_multiplexer"].num_input_ports() == 3      # perturbation + 2 sources
    built.simulate(0.05)
    with pytest.raises(ValueError, match="not a Drake System"):
        build_wam_diagram(railway_scenario(), extra_force_sources=lambda builder, plant: [object()])


def test_rig_needs_its_grasp_first(config):
    with pytest.raises(RuntimeError, match="grasp"):
        RailwayRig(config).monitors(None, None)


def test_demonstrations_guide_the_train_over_the_bridge(skill):
    assert len(skill.demos) == 2 and skill.hsmm.n_states == 8
    railway = track()
    for demo in skill.raw_demos:
        assert np.linalg.norm(demo[0] - railway.coupling_point(0.0)) < 1e-3
        assert np.linalg.norm(demo[-1] - railway.coupling_point(railway.length)) < 0.01
        assert demo[:, 2].max() > railway.coupling_point(railway.length / 2)[2] - 0.005  # over the deck
    assert np.all(skill.systems.max_symmetric_eigenvalues() < 0)


@pytest.mark.parametrize("weighting", ["gmm", "thsmm"])
def test_without_perturbation_the_train_stays_on_its_track(runs, weighting):
    result = runs[weighting]["normal"]["track"]
    assert not result["derailed"]
    assert result["completed"]                          # the train reached the end of its track
    assert result["max_lateral_load"] < 0.5 * result["lateral_limit"]


def test_after_a_hold_gmm_keeps_the_path_and_the_train(runs):
    normal, held = runs["gmm"]["normal"]["track"], runs["gmm"]["held"]["track"]
    assert not held["derailed"] and held["completed"]
    assert held["max_lateral_deviation"] < normal["max_lateral_deviation"] + 0.005


def test_after_a_hold_thsmm_takes_a_shortcut_and_derails(runs, config):
    held = runs["thsmm"]["held"]
    result = held["track"]
    assert result["derailed"]
    release = held["hold"][0] + held["hold"][1]
    assert release <= result["derailment_time"] <= release + 3.0   # soon after the release
    assert result["max_lateral_deviation"] > 3 * runs["thsmm"]["normal"]["track"]["max_lateral_deviation"]


def test_the_recording_shows_the_derailment(runs):
    """The red marker exists in the exported HTML and is animated visible from the derailment on."""
    html = runs["thsmm"]["held"]["meshcat"].StaticHtml()
    messages = []
    for chunk in re.findall(r"[A-Za-z0-9+/]{40,}={0,2}", html):
        try:
            messages.append(base64.b64decode(chunk + "=" * (-len(chunk) % 4)))
        except ValueError:
            continue
    path = MARKER.encode()
    assert any(b"set_object" in m and path in m for m in messages)
    assert any(b"set_animation" in m and path in m and b".visible" in m for m in messages)
