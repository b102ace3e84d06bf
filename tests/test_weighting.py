"""The weighting mechanisms against slow literal references and an exact expanded-state filter."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from hsmm_drake import _kernels
from hsmm_drake.weighting import (MECHANISMS, GeneralizedWeighting, GMMWeighting, HMMWeighting, HSMMWeighting,
                                  TimeWeighting, make_weighting)

from helpers import left_right_hsmm, random_model, sample_points
from probes import _fitted
from literal import (densities, expanded_filter, gmm_literal, hmm_literal, hsmm_alpha_literal,
                     hsmm_occupancy_literal, normalize_rows, time_literal)

TOL = 1e-9
cases = st.tuples(st.integers(0, 2**31 - 1), st.integers(2, 8), st.integers(1, 3), st.integers(1, 60),
                  st.booleans())


def _setup(case, T=30):
    seed, K, D, dmax, terminal = case
    rng = np.random.default_rng(seed)
    g, pi, A, pmf = random_model(rng, K, D, dmax, terminal=terminal)
    X = sample_points(rng, g, T)
    return g, pi, A, pmf, X, densities(X, g.means, g.covars)


@settings(max_examples=30, deadline=None)
@given(cases)
def test_hsmm_paper_form_matches_literal_eq5(case):
    g, pi, A, pmf, X, dens = _setup(case)
    for transition_only in (False, True):
        fast = HSMMWeighting(g, pi, A, pmf, transition_only=transition_only, form="paper").run(X)
        ref = normalize_rows(hsmm_alpha_literal(pi, A, pmf, dens, transition_only))
        np.testing.assert_allclose(fast, ref, atol=TOL, rtol=0)


@settings(max_examples=30, deadline=None)
@given(cases)
def test_hsmm_occupancy_matches_literal_and_exact_expanded_filter(case):
    g, pi, A, pmf, X, dens = _setup(case)
    for transition_only in (False, True):
        fast = HSMMWeighting(g, pi, A, pmf, transition_only=transition_only, form="occupancy").run(X)
        exact_occ, exact_ends = expanded_filter(pi, A, pmf, dens, transition_only)
        literal = normalize_rows(hsmm_occupancy_literal(pi, A, pmf, dens, transition_only))
        np.testing.assert_allclose(fast, exact_occ, atol=1e-12, rtol=0)
        np.testing.assert_allclose(fast, literal, atol=TOL, rtol=0)
        paper = HSMMWeighting(g, pi, A, pmf, transition_only=transition_only, form="paper").run(X)
        np.testing.assert_allclose(paper, exact_ends, atol=1e-12, rtol=0)


@settings(max_examples=25, deadline=None)
@given(cases, st.floats(0, 1), st.floats(0, 1), st.sampled_from(["paper", "occupancy"]))
def test_generalized_matches_literal_eq6_for_continuous_weights(case, w1, w2, form):
    g, pi, A, pmf, X, dens = _setup(case, T=25)
    fast = GeneralizedWeighting(g, pi, A, pmf, w1, w2, form=form).run(X)
    if form == "paper":
        ref = hsmm_alpha_literal(pi, A, pmf, dens, w1=w1, w2=w2)
    else:
        ref = hsmm_occupancy_literal(pi, A, pmf, dens, w1=w1, w2=w2)
    np.testing.assert_allclose(fast, normalize_rows(ref), atol=TOL, rtol=0)


@settings(max_examples=20, deadline=None)
@given(cases, st.sampled_from(["paper", "occupancy"]))
def test_generalized_corners_equal_gmm_hsmm_thsmm(case, form):
    g, pi, A, pmf, X, _ = _setup(case, T=40)
    gmm = GMMWeighting(g).run(X)
    hsmm = HSMMWeighting(g, pi, A, pmf, form=form).run(X)
    thsmm = HSMMWeighting(g, pi, A, pmf, transition_only=True, form=form).run(X)
    for (w1, w2), ref in (((1, 0), gmm), ((1, 1), hsmm), ((0, 1), thsmm)):
        got = GeneralizedWeighting(g, pi, A, pmf, w1, w2, form=form).run(X)
        np.testing.assert_allclose(got, ref, atol=1e-12, rtol=0)


@settings(max_examples=30, deadline=None)
@given(cases)
def test_hmm_gmm_time_match_literal(case):
    g, pi, A, pmf, X, dens = _setup(case)
    K = g.n_states
    a = A.copy()
    a[a.sum(axis=1) == 0, -1] = 1.0
    a = 0.3 * np.eye(K) + 0.7 * a / a.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(HMMWeighting(g, pi, a).run(X), hmm_literal(pi, a, dens), atol=TOL, rtol=0)
    np.testing.assert_allclose(HMMWeighting(g, pi, a, transition_only=True).run(X),
                               hmm_literal(pi, a, dens, transition_only=True), atol=TOL, rtol=0)
    np.testing.assert_allclose(GMMWeighting(g).run(X), gmm_literal(dens), atol=TOL, rtol=0)
    tw = TimeWeighting(K, g.n_dims, n_steps=25.0, sigma=1.7)
    np.testing.assert_allclose(tw.run(X), time_literal(len(X), K, 25.0, 1.7), atol=TOL, rtol=0)


def test_literal_eq5_as_printed_forces_first_segment_to_end_at_step_one():
    """Why the first-segment term: read literally, eq. (5) leaves state 0 at the second step."""
    model = left_right_hsmm(K=3, seed=1)
    X = model.sample(random_state=3)[0][:12]
    dens = densities(X, model.means_, model.covars_)
    pmf = model.duration_pmf()
    printed = normalize_rows(hsmm_alpha_literal(model.startprob_, model.transmat_, pmf, dens, first_segment=False))
    assert printed[1].argmax() == 1          # jumped to the next state after one step
    ours = make_weighting("hsmm", model, form="occupancy").run(X)
    assert np.all(ours.argmax(axis=1) == 0)


def test_paper_form_falls_back_to_occupancy_while_no_segment_can_end():
    model = left_right_hsmm(K=3, seed=2)
    model.duration_vars_[:] = 1.0           # narrow durations: no segment can end in the first steps
    X = model.sample(random_state=1)[0]
    paper = make_weighting("hsmm", model, form="paper").run(X)
    occ = make_weighting("hsmm", model, form="occupancy").run(X)
    assert np.all(np.isfinite(paper))
    np.testing.assert_allclose(paper[:3], occ[:3])


@pytest.mark.parametrize("name", MECHANISMS)
def test_weights_stay_a_distribution_far_away_and_during_a_long_hold(name):
    model = left_right_hsmm(K=4, seed=5)
    opts = {"generalized": {"w1": 0.6, "w2": 0.7}, "timespace": {"time": 0.5}}.get(name, {})
    w = make_weighting(name, model, **opts)
    sd = np.sqrt(np.linalg.eigvalsh(model.covars_).max())
    far = model.means_.mean(axis=0) + 1e3 * sd * np.array([1.0, -1.0])
    H = w.run(np.vstack([model.means_[0], far, far, model.means_[1], np.repeat(model.means_[:1], 10_000, axis=0)]))
    assert np.all(np.isfinite(H)) and np.all(H >= 0)
    np.testing.assert_allclose(H.sum(axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("form", ["paper", "occupancy"])
def test_generalized_hold_far_away_for_continuous_weights(form):
    model = left_right_hsmm(K=3, seed=6)
    w = make_weighting("generalized", model, w1=0.3, w2=0.9, form=form)
    far = np.array([3e3, -2e3])
    H = w.run(np.vstack([model.means_[0]] * 5 + [far] * 3000))
    assert np.all(np.isfinite(H)) and np.allclose(H.sum(axis=1), 1.0)


def test_gmm_weights_are_frozen_when_the_position_is():
    model = left_right_hsmm()
    H = make_weighting("gmm", model).run(np.repeat(model.means_[1:2] + 0.3, 50, axis=0))
    assert np.ptp(H, axis=0).max() == 0.0


def test_make_weighting_rejects_unknown_names_and_options():
    model = left_right_hsmm()
    with pytest.raises(ValueError, match="valid names: time, gmm, hmm, thmm, hsmm, thsmm, generalized"):
        make_weighting("dmp", model)
    with pytest.raises(ValueError, match="unknown options.*'colour'"):
        make_weighting("gmm", model, colour="red")
    with pytest.raises(ValueError, match="valid forms"):
        make_weighting("hsmm", model, form="ends")
    with pytest.raises(ValueError, match="needs w1 and w2"):
        make_weighting("generalized", model, w1=0.5)


@pytest.mark.parametrize("w1,w2", [(-0.1, 0.5), (0.5, 1.5), (float("nan"), 0.5)])
def test_generalized_rejects_weights_outside_unit_interval(w1, w2):
    with pytest.raises(ValueError, match="must be a number in \\[0, 1\\]"):
        make_weighting("generalized", left_right_hsmm(), w1=w1, w2=w2)


@pytest.mark.parametrize("name", MECHANISMS)
def test_step_rejects_positions_of_the_wrong_size_or_nan(name):
    opts = {"generalized": {"w1": 1, "w2": 1}, "timespace": {"time": 0.5}}.get(name, {})
    w = make_weighting(name, left_right_hsmm(), **opts)
    with pytest.raises(ValueError, match="position must have shape \\(2,\\)"):
        w.step(np.zeros(3))
    with pytest.raises(ValueError, match="NaN or inf"):
        w.step(np.array([0.0, np.nan]))


def test_hsmm_weightings_need_an_hsmm_and_hmm_weightings_accept_one():
    from hsmm_drake.learning import GaussianMixture
    X = left_right_hsmm().sample(random_state=0)[0]
    gmm = GaussianMixture(3).fit([X])
    with pytest.raises(ValueError, match="needs a GaussianHSMM"):
        make_weighting("hsmm", gmm)
    with pytest.raises(ValueError, match="needs a GaussianHMM or GaussianHSMM"):
        make_weighting("thmm", gmm)
    assert make_weighting("time", gmm).run(X).shape == (len(X), 3)


def test_duration_scale_stretches_the_timeline():
    model = left_right_hsmm(K=3, seed=4)
    X = np.zeros((300, 2))
    slow = make_weighting("thsmm", model, duration_scale=2.0).run(X)
    fast = make_weighting("thsmm", model).run(X)
    first_switch = lambda H: np.argmax(H.argmax(axis=1) > 0)
    assert abs(first_switch(slow) - 2 * first_switch(fast)) <= 2


@settings(max_examples=30, deadline=None)
@given(cases, st.booleans())
def test_compiled_kernels_equal_numpy_kernels(case, ends_at):
    g, pi, A, pmf, X, _ = _setup(case, T=5)
    pred = pi[:, None] * pmf
    log_b = g.log_pdf(X[:1])[0]
    np.testing.assert_allclose(_kernels.log_gauss(X[0], g.means, g._chol_inv, g._log_norm), log_b, atol=1e-10)
    for lb in (log_b, None):
        new_a, h_a = _kernels.hsmm_step(pred, lb, A, pmf, ends_at)
        new_b, h_b = _kernels.hsmm_step_numpy(pred, lb, A, pmf, ends_at)
        np.testing.assert_allclose(new_a, new_b, atol=1e-14)
        np.testing.assert_allclose(h_a, h_b, atol=1e-14)
    state = np.append(pi, 1.0)
    a = 0.5 * np.eye(len(pi)) + 0.5 * np.full((len(pi),) * 2, 1 / len(pi))
    np.testing.assert_allclose(_kernels.hmm_advance(state, log_b, True, pi, a),
                               _kernels.hmm_advance_numpy(state, log_b, True, pi, a), atol=1e-14)


@pytest.mark.parametrize("name", MECHANISMS)
def test_positions_whose_quadratic_forms_overflow_still_give_weights(name):
    """|x| = 1e160: every density underflows; the weights take their limit, the nearest state(s)."""
    model = left_right_hsmm(K=4, seed=5)
    opts = {"generalized": {"w1": 0.6, "w2": 0.7}, "timespace": {"time": 0.5}}.get(name, {})
    w = make_weighting(name, model, **opts)
    H = w.run(np.array([[1e160, -1e160], [1e160, 1e160], model.means_[0], [-1e200, 3e180]]))
    assert np.all(np.isfinite(H)) and np.all(H >= 0)
    np.testing.assert_allclose(H.sum(axis=1), 1.0, atol=1e-12)
    if name == "gmm":
        sd = np.sqrt(np.diagonal(model.covars_, axis1=1, axis2=2))
        q = np.sum(((np.array([1e160, -1e160]) / 1e160 - model.means_ / 1e160) / sd) ** 2, axis=1)
        assert H[0].argmax() == np.argmin(q)


FITTED = _fitted()           # a model learned by EM (states of unequal, correlated covariances)
far_walks = st.tuples(st.integers(0, 2**31 - 1), st.floats(100.0, 250.0), st.sampled_from(["occupancy", "paper"]),
                      st.booleans())


@settings(max_examples=40, deadline=None)
@given(far_walks)
def test_hsmm_weights_stay_a_distribution_on_long_walks_far_from_the_data(walk):
    """|x| ~ 1e100-1e250 for 150 steps: the far-field stand-ins of the log-densities (about -1e300)
    swallow the log-occupancies, and an unoccupied state nearer than every occupied one used to get
    e = exp(700) / (a tiny normaliser) = inf, then inf x 0 = NaN (after some 10-70 steps)."""
    seed, exponent, form, jumps = walk
    rng = np.random.default_rng(seed)
    model = FITTED if seed % 2 else left_right_hsmm(K=4, seed=seed % 7)
    steps = rng.normal(size=(150, 2)) * 10.0 ** exponent
    X = steps if jumps else np.cumsum(steps, axis=0)
    for name in ("hsmm", "thsmm"):
        H = make_weighting(name, model, form=form).run(X)
        assert np.all(np.isfinite(H)) and np.all(H >= 0), (name, np.argwhere(~np.isfinite(H))[:1])
        np.testing.assert_allclose(H.sum(axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("ends_at", [False, True])
def test_hsmm_step_is_finite_where_occupancies_are_zero_or_subnormal(ends_at):
    """The twins agree, stay finite and leave their input alone when x is explained only by an
    unoccupied state, or by one whose occupancy is subnormal (1e-320), far (-2000 nats) from the rest."""
    K, dm = 3, 5
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    pmf = np.full((K, dm), 1.0 / dm)
    for occupancy_0 in (0.0, 1e-320):
        pred = np.zeros((K, dm))
        pred[0, 2], pred[1] = occupancy_0, 0.2
        before = pred.copy()
        for log_b in (np.array([0.0, -2000.0, -2000.0]), np.array([-1e300, -1.5e300, -np.inf]),
                      np.array([-1e300, -np.inf, -np.inf])):
            new_a, h_a = _kernels.hsmm_step(pred, log_b, A, pmf, ends_at)
            new_b, h_b = _kernels.hsmm_step_numpy(pred, log_b, A, pmf, ends_at)
            for new, h in ((new_a, h_a), (new_b, h_b)):
                assert np.all(np.isfinite(new)) and np.all(np.isfinite(h)), (occupancy_0, log_b, h)
                assert h.sum() == pytest.approx(1.0) and new.sum() == pytest.approx(1.0)
            np.testing.assert_allclose(new_a, new_b, atol=1e-14)
            np.testing.assert_allclose(h_a, h_b, atol=1e-14)
            np.testing.assert_array_equal(pred, before)
