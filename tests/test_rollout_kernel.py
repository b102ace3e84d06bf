"""The compiled rollout loop gives the Python loop's numbers, and hands over to it where it must."""

import numpy as np
import pytest

from hsmm_drake import _rollout_kernel
from hsmm_drake.shapes import make_shape
from hsmm_drake.skill import Skill

pytestmark = pytest.mark.skipif(_rollout_kernel._compiled is None, reason="numba is not installed")

COMPILED = ("time", "gmm", "hmm", "thmm", "hsmm", "thsmm")


@pytest.fixture(scope="module", params=[1, 2], ids=["order1", "order2"])
def skill(request):
    demos, dt = make_shape("crossing", n_demos=3, n_samples=80, dt=0.025)
    return Skill.fit(demos, dt, 5, order=request.param, banks="per_weighting", stability="via_points")


def python_loop(monkeypatch, function, *args, **kwargs):
    with monkeypatch.context() as m:
        m.setattr(_rollout_kernel, "ENABLED", False)
        return function(*args, **kwargs)


@pytest.mark.parametrize("name", COMPILED)
def test_compiled_rollouts_equal_the_python_loop(skill, name, monkeypatch):
    rng = np.random.default_rng(COMPILED.index(name))
    for hold in (None, [(10, 30)], [(1, 5), (50, 60)]):
        x0 = skill.start + rng.normal(scale=2.0, size=skill.n_positions)
        X, H = skill.rollout(name, x0, 150, hold=hold)
        Xp, Hp = python_loop(monkeypatch, skill.rollout, name, x0, 150, hold=hold)
        np.testing.assert_array_equal(X, Xp)
        np.testing.assert_array_equal(H, Hp)
    w = skill.weighting(name)                        # the filter is left where the loop left it
    skill.rollout(w, None, 40)
    state = w._state.copy()
    python_loop(monkeypatch, skill.rollout, w, None, 40)
    np.testing.assert_array_equal(state, w._state)


def test_compiled_paths_are_the_ones_used(skill, monkeypatch):
    calls = []
    original = _rollout_kernel._compiled

    def counting(*args):
        calls.append(args[0])
        return original(*args)

    monkeypatch.setattr(_rollout_kernel, "_compiled", counting)
    for name in COMPILED:
        skill.rollout(name, None, 20)
    assert sorted(set(calls)) == [0, 1, 2, 3]
    calls.clear()
    skill.rollout(skill.weighting("generalized", w1=0.5, w2=1.0), None, 20)   # not compiled: the Python loop
    assert calls == []


def test_the_arrival_check_and_the_replayed_weights_agree(skill, monkeypatch):
    fast = skill.arrival_check(demos=skill.demos)
    slow = python_loop(monkeypatch, skill.arrival_check, demos=skill.demos)
    assert fast == slow
    states = [np.hstack([d, np.gradient(d, skill.dt, axis=0)])[:, :skill.systems.n_dims] for d in skill.demos]
    for name in COMPILED:
        w = skill.weighting(name)
        for z in states:
            np.testing.assert_array_equal(_rollout_kernel.weights_along(w, z), w.run(z))


def test_far_away_the_python_loop_takes_over(skill, monkeypatch):
    """So far from every Gaussian that every log-density is -inf, the compiled loop gives up and
    the Python loop's far-field weights take over; a NaN start is refused as before."""
    far = skill.start + 1e155
    X, H = skill.rollout("gmm", far, 5)
    Xp, Hp = python_loop(monkeypatch, skill.rollout, "gmm", far, 5)
    np.testing.assert_array_equal(X, Xp)
    np.testing.assert_array_equal(H, Hp)
    assert np.all(np.isfinite(H)) and np.allclose(H.sum(axis=1), 1.0)
    with pytest.raises(ValueError, match="finite|NaN"):
        skill.rollout("hmm", np.full(skill.n_positions, np.nan), 5)
