"""Perturbation types: the point rollout against Skill.rollout and against its rules, data round
trips and validation, and the conversion to the WAM's force-source schedule."""

from types import SimpleNamespace

import numpy as np
import pytest

from hsmm_drake.perturbations import (Displacement, Hold, NoPerturbation, Push, Sequence, SlowDown,
                                      load_perturbation, perturbation_from_dict, perturbation_to_dict,
                                      perturbed_rollout, resolve_direction, step_intervals, wam_perturbations)


@pytest.fixture(scope="module")
def skill():
    import warnings

    from hsmm_drake.data import load_lasa
    from hsmm_drake.skill import Skill

    demos, dt = load_lasa("Sshape", 100)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return Skill.fit(demos, dt, n_states=4, stability="via_points", order=1)


@pytest.mark.parametrize("name, options", [("gmm", {}), ("thsmm", {}), ("hsmm", {}), ("time", {}),
                                           ("timespace", {"time": 0.4})])
def test_holds_only_equal_skill_rollout(skill, name, options):
    """A hold of onset 0.47 and duration 0.33 of a T-step movement is the paper's 95-160 at T = 200."""
    T = skill.n_steps
    holds = [Hold(0.1, 0.05), Hold(0.47, 0.33)]
    intervals = [(s.first, s.last) for s in step_intervals(Sequence(tuple(holds)), skill.dt, T)]
    assert intervals == [(11, 15), (48, 80)]
    assert [(s.first, s.last) for s in step_intervals(Hold(0.47, 0.33), 1.0, 200)] == [(95, 160)]
    X, H = skill.rollout(skill.weighting(name, **options), n_steps=2 * T, hold=intervals)
    Y, G = perturbed_rollout(skill, skill.weighting(name, **options), holds, n_steps=2 * T)
    np.testing.assert_array_equal(X, Y)
    np.testing.assert_array_equal(H, G)
    seconds = Hold(47 * skill.dt, 33 * skill.dt, unit="s")      # the same hold in seconds
    Y, _ = perturbed_rollout(skill, skill.weighting(name, **options), seconds, n_steps=2 * T)
    np.testing.assert_array_equal(skill.rollout(skill.weighting(name, **options), n_steps=2 * T,
                                                hold=[(48, 80)])[0], Y)
    Z, _ = perturbed_rollout(skill, skill.weighting(name, **options), None, n_steps=T)
    np.testing.assert_array_equal(Z, skill.rollout(skill.weighting(name, **options), n_steps=T)[0])


class _Constant:
    """A stand-in skill whose velocity command is a constant c (the weights do not matter)."""

    def __init__(self, c, dt=0.1, n_steps=100):
        self.c, self.dt, self.n_steps = np.asarray(c, float), dt, n_steps
        self.start, self.goal, self.demos, self.n_states = np.zeros(2), np.array([100.0, 0.0]), [], 1
        self.systems = SimpleNamespace(n_dims=2, velocity_one=lambda x, h: self.c.copy())

    def weighting(self, _):
        return SimpleNamespace(step=lambda x: np.ones(1))

    def systems_for(self, _):
        return self.systems


def test_point_rules_push_slow_down_displacement():
    s = _Constant([1.0, 0.0], dt=0.1, n_steps=100)              # moves 0.1 per step along +x
    free, _ = perturbed_rollout(s, None, None, n_steps=60)
    # Push: steps 21-30 add a velocity whose integral is distance x span, to the left (+y).
    X, _ = perturbed_rollout(s, None, Push(0.2, 0.1, direction="normal", distance=0.5), n_steps=60, span=4.0)
    np.testing.assert_allclose(X[:21], free[:21])
    np.testing.assert_allclose(X[30:] - free[30:], np.tile([0.0, 2.0], (30, 1)), atol=1e-12)
    np.testing.assert_allclose(X[25], free[25] + [0.0, 1.0], atol=1e-12)           # half way
    # Slow-down: at a quarter speed during steps 21-40, then on again; no sideways motion.
    X, _ = perturbed_rollout(s, None, SlowDown(0.2, 0.2, factor=0.25), n_steps=60)
    np.testing.assert_allclose(X[40:, 0], free[40:, 0] - 20 * 0.1 * 0.75)
    # Displacement: moved backwards by 1.0 in 5 steps (to the point, exactly), then released.
    X, _ = perturbed_rollout(s, None, Displacement(0.3, 0.05, direction="backward", distance=0.25),
                             n_steps=60, span=4.0)
    p0 = free[30]
    np.testing.assert_allclose(X[31:36, 0], p0[0] - np.arange(1, 6) * 0.2)
    np.testing.assert_allclose(X[35:, 0] - X[35, 0], np.arange(len(X) - 35) * 0.1, atol=1e-12)
    # A vector direction, and a hold that keeps the point.
    X, _ = perturbed_rollout(s, None, [Hold(0.1, 0.1), Push(0.5, 0.01, direction=[0.0, -2.0], distance=1.0)],
                             n_steps=60, span=3.0)
    np.testing.assert_allclose(X[20], free[10])
    np.testing.assert_allclose(X[51], free[41] + [0.0, -3.0], atol=1e-12)


def test_relative_directions():
    np.testing.assert_allclose(resolve_direction("normal", [2.0, 0.0], 2), [0.0, 1.0])
    np.testing.assert_allclose(resolve_direction("backward", [0.0, 3.0], 2), [0.0, -1.0])
    np.testing.assert_allclose(resolve_direction("normal", [1.0, 0.0, 0.0], 3), [0.0, 1.0, 0.0])
    np.testing.assert_allclose(resolve_direction([0.0, 0.0, 5.0], None, 3), [0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="entries"):
        resolve_direction([1.0, 0.0], None, 3)


def test_yaml_round_trip():
    text = """
kind: sequence
items:
- {kind: hold, onset: 0.2, duration: 0.1}
- {kind: push, onset: 0.5, duration: 0.05, direction: [1, 0], distance: 0.2}
- {kind: slow_down, onset: 0.6, duration: 0.1, factor: 0.5}
- {kind: displacement, onset: 0.8, duration: 0.05, direction: backward}
"""
    p = load_perturbation(text)
    assert isinstance(p, Sequence) and [i.kind for i in p.items] == ["hold", "push", "slow_down", "displacement"]
    assert p.items[1].direction == (1.0, 0.0) and p.onset == 0.2 and p.duration == pytest.approx(0.65)
    assert perturbation_from_dict(perturbation_to_dict(p)) == p
    assert perturbation_from_dict({"kind": "none"}) == NoPerturbation()


@pytest.mark.parametrize("data, message", [
    ({"kind": "shove", "onset": 0, "duration": 1}, r"perturbation\.kind: must be one of"),
    ({"kind": "hold", "duration": 1}, r"perturbation\.onset: missing"),
    ({"kind": "hold", "onset": -0.1, "duration": 1}, r"perturbation\.onset: must be >= 0"),
    ({"kind": "hold", "onset": 0.1, "duration": 0}, r"perturbation\.duration: must be > 0"),
    ({"kind": "hold", "onset": 0.1, "duration": 1, "unit": "ms"}, r"perturbation\.unit"),
    ({"kind": "hold", "onset": 0.1, "duration": 1, "force": 3}, r"unknown field 'force'"),
    ({"kind": "push", "onset": 0.1, "duration": 1, "direction": "up"}, r"perturbation\.direction"),
    ({"kind": "push", "onset": 0.1, "duration": 1, "direction": [0, 0]}, r"perturbation\.direction.*nonzero"),
    ({"kind": "push", "onset": 0.1, "duration": 1, "distance": "far"}, r"perturbation\.distance: must be a number"),
    ({"kind": "slow_down", "onset": 0.1, "duration": 1, "factor": 1.0}, r"perturbation\.factor: must be < 1"),
    ({"kind": "sequence", "items": []}, r"perturbation\.items"),
    ({"kind": "sequence", "items": [{"kind": "hold", "onset": 0.1, "duration": 0.3},
                                    {"kind": "push", "onset": 0.2, "duration": 0.1}]}, r"items\[0\] and items\[1\] overlap"),
    ({"kind": "sequence", "items": [{"kind": "none"}]}, r"perturbation\.items\[0\]"),
])
def test_bad_perturbations_name_the_field(data, message):
    with pytest.raises(ValueError, match=message):
        perturbation_from_dict(data)


def test_wam_schedule():
    motion = lambda t: np.array([0.0, 0.2, 0.0])          # noqa: E731 (moving along +y)
    p = Sequence((Hold(0.1, 0.1), Push(0.3, 0.05, direction="normal", force=15.0),
                  SlowDown(0.5, 0.1, damping=70.0), Displacement(0.7, 0.05, direction="backward", distance=0.1)))
    hold, push, drag, move = wam_perturbations(p, movement_duration=10.0, span=0.5, motion_at=motion)
    assert (hold.kind, hold.start, hold.duration) == ("hold", 1.0, 1.0)
    assert push.kind == "push" and push.magnitude == 15.0 and push.start == 3.0
    np.testing.assert_allclose(push.direction, [-1.0, 0.0, 0.0])                  # z x y = -x: the left
    assert (drag.kind, drag.damping, drag.duration) == ("slow_down", 70.0, 1.0)
    assert move.kind == "displacement"
    np.testing.assert_allclose(move.offset, [0.0, -0.05, 0.0])
    assert wam_perturbations(NoPerturbation(), movement_duration=1.0, span=1.0) == []
