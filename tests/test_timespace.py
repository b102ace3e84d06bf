"""The time-space knob (weighting "timespace") and its estimation from held demonstrations."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsmm_drake import _clock_kernel
from hsmm_drake.data import load_lasa
from hsmm_drake.learning.time_weight import detect_holds, estimate_time_weight, time_weight_prior
from hsmm_drake.skill import Skill
from hsmm_drake.weighting import make_weighting

from helpers import left_right_hsmm, random_model

BENCHMARKS = Path(__file__).resolve().parent / "benchmarks"


@pytest.fixture(scope="module")
def sshape():
    demos, dt = load_lasa("Sshape", 200)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return Skill.fit(demos, dt, 6, stability="via_points", order=1)


def _path_skill(seed, n_demos=3, T=120, K=5):
    """A random smooth path that cannot cross itself (a graph y = f(x)), 60 mm long, and its skill."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, T)
    a = rng.normal(size=3) * np.array([1.0, 0.5, 0.3])
    base = 60 * np.column_stack([t, 0.5 * sum(a[k] * np.sin((k + 1) * np.pi * t) for k in range(3))])
    base -= base[-1]
    demos = []
    for _ in range(n_demos):
        warp = t ** (1 + 0.1 * rng.normal())
        d = np.column_stack([np.interp(warp, t, base[:, j]) for j in range(2)])
        demos.append(d + (1 - t)[:, None] * rng.normal(size=2) - d[-1] + base[-1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return Skill.fit(demos, 0.02, n_states=K, order=1)


def _held_demo(skill, lam, first, length, n, rng, start=None):
    """A demonstration of the skill itself with knob lam, held still over steps first..first+length-1."""
    span = np.linalg.norm(np.ptp(np.vstack(skill.demos), axis=0))
    hold = [(first, first + length - 1)]
    X, _ = skill.rollout(skill.weighting("timespace", time=lam), start, n, hold=hold)
    X = X + 0.005 * span * rng.normal(size=X.shape)
    X[first:first + length] = X[first - 1] + 0.0005 * span * rng.normal(size=(length, X.shape[1]))
    return X, hold


# -- the filter -------------------------------------------------------------------------------------


@pytest.mark.parametrize(("lam", "corner"), [(0.0, "gmm"), (1.0, "thsmm")])
def test_the_corners_are_gmm_and_thsmm_exactly(lam, corner):
    model = left_right_hsmm(K=4)
    X = np.random.default_rng(0).normal(size=(120, 2)) + model.means_[1]
    np.testing.assert_array_equal(make_weighting("timespace", model, time=lam).run(X),
                                  make_weighting(corner, model).run(X))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), K=st.integers(2, 7), dmax=st.integers(3, 40))
def test_compiled_and_numpy_kernels_agree_and_conserve_the_clock(seed, K, dmax):
    rng = np.random.default_rng(seed)
    gaussians, pi, A, pmf = random_model(rng, K, 2, dmax, terminal=True, positive_pmf=False)
    from hsmm_drake.learning import GaussianHSMM
    model = GaussianHSMM.from_params(pi, A, gaussians.means, gaussians.covars, np.full(K, dmax / 2),
                                     np.full(K, dmax), dmax=dmax)
    w = make_weighting("timespace", model, time=rng.random(K))
    pred = rng.random((K, dmax))
    pred /= pred.sum()
    log_b = rng.normal(scale=30.0, size=K)
    args = (w.time, w._behind_of, w._free_of, w.clock.transmat, w.clock.pmf)
    fast = _clock_kernel.timespace_step(pred, log_b, *args)
    slow = _clock_kernel.timespace_step_numpy(pred, log_b, *args)
    np.testing.assert_allclose(fast[0], slow[0], atol=1e-14)
    np.testing.assert_allclose(fast[1], slow[1], atol=1e-14)
    assert fast[0].sum() == pytest.approx(1.0, abs=1e-12) and np.all(fast[0] >= 0)
    assert fast[1].sum() == pytest.approx(1.0, abs=1e-12) and np.all(fast[1] >= 0)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), K=st.integers(3, 8), hold=st.integers(5, 150))
def test_during_a_hold_the_clock_and_then_the_weights_move_further_with_lam(seed, K, hold):
    """Monotone by construction: held near the first state from the start, the clock's phase is
    non-decreasing in lam after any number of steps (it ticks at rate lam + (1 - lam) free), and
    so is the weights' phase once the first state's duration has run out (the clock is then
    ahead of the held position, and the weights mix the two in proportion to lam)."""
    rng = np.random.default_rng(seed)
    model = left_right_hsmm(K=K, seed=seed, dmax=80)
    x = model.means_[0] + 0.1 * rng.normal(size=2)
    clock, weights = [], []
    for lam in np.linspace(0.0, 1.0, 11):
        w = make_weighting("timespace", model, time=lam)
        state = w.initial_state()
        for _ in range(hold):
            state, h = w.advance(state, x)
        clock.append(state.reshape(K, -1).sum(axis=1) @ w.phases)
        weights.append(h @ w.phases)
    assert np.all(np.diff(clock) >= -1e-9)
    first_duration = model.duration_means_[0] + 3 * np.sqrt(model.duration_vars_[0])
    if hold > first_duration:
        assert np.all(np.diff(weights) >= -1e-9)


def test_time_weight_must_be_in_the_unit_interval():
    model = left_right_hsmm(K=3)
    for bad in (-0.1, 1.5, np.nan, [0.2, 0.3]):
        with pytest.raises(ValueError, match="time must be a number in"):
            make_weighting("timespace", model, time=bad)
    with pytest.raises(ValueError, match="needs time=lam"):
        make_weighting("timespace", model)


def test_the_drake_weighter_runs_the_knob_as_the_numpy_rollout(sshape):
    from hsmm_drake.scenes.s_shape import reproduce
    w = sshape.weighting("timespace", time=np.array([0, 0, 0.3, 0.6, 1, 1.0]))
    X, H = reproduce(sshape, w, 260, [(95, 160)])
    Xn, Hn = sshape.rollout(w, n_steps=260, hold=[(95, 160)])
    np.testing.assert_array_equal(Xn, X)
    np.testing.assert_array_equal(Hn, H)


def test_per_state_knob_keeps_the_path_first_and_the_rhythm_after(sshape):
    """First half space-driven, second half time-driven: a hold in the first half delays the rest
    of the task by the hold; a hold in the second half is caught up."""
    from hsmm_drake.metrics import timing_lag
    lam = np.array([0, 0, 0, 1, 1, 1.0])

    def lag(hold):
        Xn, _ = sshape.rollout(sshape.weighting("timespace", time=lam), n_steps=400)
        Xp, _ = sshape.rollout(sshape.weighting("timespace", time=lam), n_steps=400, hold=[hold])
        return timing_lag(Xp, Xn, Xn, hold)

    assert lag((40, 100)) > 0.9
    assert lag((130, 190)) < 0.5


def test_knob_is_monotone_on_the_s_shape_experiment():
    sys.path.insert(0, str(BENCHMARKS))
    try:
        from bench_knob import evaluate
    finally:
        sys.path.remove(str(BENCHMARKS))
    result = evaluate(("Sshape", True))
    assert result["skip_monotone"] and result["lag_monotone"] and result["rmse_bounded"]
    assert result["skip"][0] == 0.0 and result["skip"][-1] > 0.5          # GMM resumes, tHSMM skips
    assert result["lag"][0] > 0.9 and result["lag"][-1] < 0.1


# -- estimation -----------------------------------------------------------------------------------


def test_holds_are_detected_where_the_demonstration_pauses():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 200)
    x = np.column_stack([t, np.sin(3 * t)]) * 50
    x[80:121] = x[79]
    x += 0.05 * rng.normal(size=x.shape)
    assert detect_holds(x) == [(80, 120)]
    assert detect_holds(np.column_stack([t, t]) * 50) == []


@pytest.mark.parametrize("seed", range(10))
def test_a_single_time_weight_is_recovered_within_0_1(seed):
    skill = _path_skill(seed)
    rng = np.random.default_rng(100 + seed)
    for lam in (0.0, 0.25, 0.5, 0.75, 1.0):
        held = [_held_demo(skill, lam, first, 35, 180, rng, skill.demos[j][0]) for j, first in enumerate((35, 65))]
        estimate = estimate_time_weight(skill, [x for x, _ in held], grid=11)
        assert abs(estimate.time - lam) <= 0.1, (seed, lam, estimate.time)
        for (found,), ((first, last),) in zip(estimate.holds, [h for _, h in held]):
            assert abs(found[0] - first) <= 2 and abs(found[1] - last) <= 2       # detected, to noise
        low, high = estimate.interval
        assert low <= estimate.time <= high


def test_a_per_state_profile_is_recovered_where_holds_probe_it():
    skill = _path_skill(3, K=4)
    lam = np.array([0.0, 0.0, 1.0, 1.0])
    rng = np.random.default_rng(7)
    _, H = skill.rollout("gmm")
    centres = [int(np.flatnonzero(H.argmax(axis=1) == i).mean()) for i in range(4)]
    held = [_held_demo(skill, lam, max(5, centres[i] - 5), 30, 170, rng) for i in (1, 2)]
    estimate = estimate_time_weight(skill, [x for x, _ in held], per_state=True, sweeps=1)
    assert abs(estimate.time[1] - 0.0) <= 0.1 and abs(estimate.time[2] - 1.0) <= 0.1, estimate.time


def test_the_estimator_names_bad_input(sshape):
    with pytest.raises(ValueError, match="have no hold"):
        estimate_time_weight(sshape, [sshape.demos[0]])
    with pytest.raises(ValueError, match="must be a finite"):
        estimate_time_weight(sshape, [np.zeros((10, 3))])
    with pytest.raises(ValueError, match="one entry per demonstration"):
        estimate_time_weight(sshape, [sshape.demos[0]], holds=[])


def test_the_prior_reads_timing_against_path_consistency():
    t = np.linspace(0, 1, 150)
    rng = np.random.default_rng(1)
    path = lambda s: np.column_stack([s, np.sin(2 * np.pi * s)]) * 40        # noqa: E731
    same_time = [path(t) + rng.normal(scale=2.0, size=2) * np.sin(np.pi * t)[:, None] for _ in range(4)]
    same_path = [path(t ** (1 + 0.4 * rng.normal())) for _ in range(4)]
    assert time_weight_prior(same_time)["time"] > 0.5 > time_weight_prior(same_path)["time"]
