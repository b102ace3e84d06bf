"""Learning: EM against brute force on the expanded chain, recovery, monotonicity, bad input."""

import logging
import warnings

import numpy as np
import pytest

from hsmm_drake.learning import GaussianHMM, GaussianHSMM, GaussianMixture
from hsmm_drake.learning import hmm as hmm_module
from hsmm_drake.learning import hsmm as hsmm_module

from helpers import left_right_hsmm, random_model, sample_points
from literal import densities, expanded_chain

ESTIMATORS = [lambda k: GaussianMixture(k), lambda k: GaussianHMM(k), lambda k: GaussianHSMM(k)]


def test_hsmm_forward_backward_equals_hmm_on_expanded_chain():
    rng = np.random.default_rng(0)
    g, pi, A, pmf = random_model(rng, 3, 2, 7, terminal=False)
    X = sample_points(rng, g, 20)
    log_b = g.log_pdf(X)
    got = hsmm_module.forward_backward(log_b, pi, A, pmf, right_censored=True)
    start, trans = expanded_chain(pi, A, pmf)
    K, dmax = pmf.shape
    gamma, xi, ll = hmm_module.forward_backward(np.repeat(log_b, dmax, axis=1), start, trans)
    assert got["log_likelihood"] == pytest.approx(ll, abs=1e-9)
    np.testing.assert_allclose(got["gamma"], gamma.reshape(20, K, dmax).sum(axis=2), atol=1e-10)
    # segment ends i -> j: from (i, 1) to any (j, d)
    xi4 = xi.reshape(K, dmax, K, dmax)
    np.testing.assert_allclose(got["trans"], xi4[:, 0].sum(axis=2), atol=1e-10)
    # durations: segments of j of length d start with (j, d), at t = 0 or after a segment end
    starts = xi4[:, 0].sum(axis=0) + gamma.reshape(20, K, dmax)[0]
    np.testing.assert_allclose(got["durations"], starts, atol=1e-10)


def test_hsmm_uncensored_likelihood_is_the_probability_that_the_last_segment_ends():
    rng = np.random.default_rng(1)
    g, pi, A, pmf = random_model(rng, 3, 1, 6, terminal=False)
    X = sample_points(rng, g, 15)
    log_b = g.log_pdf(X)
    censored = hsmm_module.forward_backward(log_b, pi, A, pmf, True)["log_likelihood"]
    ended = hsmm_module.forward_backward(log_b, pi, A, pmf, False)["log_likelihood"]
    start, trans = expanded_chain(pi, A, pmf)
    belief = start * np.repeat(densities(X[:1], g.means, g.covars)[0], 6)
    for x in X[1:]:
        belief = (belief @ trans) * np.repeat(densities(x[None], g.means, g.covars)[0], 6)
    assert censored == pytest.approx(np.log(belief.sum()), abs=1e-9)
    assert ended == pytest.approx(np.log(belief.reshape(3, 6)[:, 0].sum()), abs=1e-9)


def test_hsmm_em_recovers_gaussian_durations_and_scores_no_worse_than_truth():
    true = GaussianHSMM.from_params([1, 0, 0, 0], np.eye(4, k=1), [[0, 0], [1.2, 0.8], [2.2, 0], [3.0, 1.0]],
                                    np.array([0.15 * np.eye(2)] * 4), [20, 35, 15, 25], [9, 25, 4, 16], dmax=80)
    demos = [true.sample(random_state=s)[0] for s in range(25)]
    fit = GaussianHSMM(4, dmax=80).fit(demos)
    np.testing.assert_allclose(fit.duration_means_, true.duration_means_, rtol=0.10)
    assert fit.score(demos) >= true.score(demos) - 1e-6
    assert np.all(np.diag(fit.transmat_) == 0)
    history = np.array(fit.monitor_.history)
    assert np.all(np.diff(history) >= -1e-8 * np.abs(history[1:]))


@pytest.mark.parametrize("model", [GaussianHMM(3, left_to_right=False), GaussianHMM(4),
                                   GaussianHSMM(3, left_to_right=False, n_iter=15), GaussianHSMM(4)])
def test_em_log_likelihood_never_decreases(model):
    rng = np.random.default_rng(3)
    demos = [np.cumsum(rng.normal(size=(60 + 7 * m, 2)), axis=0) for m in range(3)]
    model.n_iter = 25
    model.fit(demos)
    history = np.array(model.monitor_.history)
    assert len(history) > 2
    assert np.all(np.diff(history) >= -1e-8 * np.abs(history[1:]))
    assert model.score(demos) >= history[-1] - 1e-6 * abs(history[-1])


def test_em_reports_progress_and_why_it_stopped(caplog):
    demos = [left_right_hsmm(seed=0).sample(random_state=s)[0] for s in range(3)]
    with caplog.at_level(logging.INFO, logger="hsmm_drake.learning"):
        model = GaussianHSMM(3, n_iter=2, tol=0.0).fit(demos)
    assert "HSMM EM iteration 1: log-likelihood" in caplog.text
    assert "reached n_iter=2 without converging" in model.monitor_.stop_reason
    assert not model.converged_
    model = GaussianHSMM(3, tol=1e-3).fit(demos)
    assert model.converged_ and model.monitor_.stop_reason.startswith("converged after")


def test_default_dmax_follows_footnote_3_and_warns_when_durations_press_against_it():
    demos = [left_right_hsmm(seed=0).sample(random_state=s)[0] for s in range(3)]
    model = GaussianHSMM(3).fit(demos)
    assert model.dmax_ == int(np.ceil(3 * max(len(x) for x in demos) / 3))
    with pytest.warns(RuntimeWarning, match="press against dmax=25"):
        GaussianHSMM(3, dmax=25).fit(demos)
    with pytest.raises(ValueError, match="impossible under the HSMM .*increase dmax"):
        GaussianHSMM(3, dmax=max(len(x) for x in demos) // 4).fit(demos)


def test_hmm_and_gmm_share_the_hsmm_gaussians_through_from_params_and_params():
    demos = [left_right_hsmm(seed=0).sample(random_state=s)[0] for s in range(4)]
    hsmm = GaussianHSMM(3).fit(demos)
    hmm = hsmm.to_hmm()
    np.testing.assert_array_equal(hmm.means_, hsmm.means_)
    np.testing.assert_allclose(1 / (1 - np.diag(hmm.transmat_)[:-1]), hsmm.duration_means_[:-1])
    refit = GaussianHMM.from_params(hmm.startprob_, hmm.transmat_, hsmm.means_, hsmm.covars_)
    refit.params, refit.init_params = "st", ""
    refit.fit(demos)
    np.testing.assert_array_equal(refit.means_, hsmm.means_)
    np.testing.assert_array_equal(refit.covars_, hsmm.covars_)


def test_sample_shapes_and_terminal_end():
    model = left_right_hsmm(K=3, seed=0)
    X, states = model.sample(random_state=0)
    assert X.shape == (len(states), 2) and states[0] == 0 and states[-1] == 2
    assert np.all(np.diff(states) >= 0)
    X, states = model.sample(500, random_state=1)
    assert X.shape == (500, 2)
    hmm = model.to_hmm()
    assert hmm.sample(50, random_state=0)[0].shape == (50, 2)


@pytest.mark.parametrize("make", ESTIMATORS)
def test_bad_demonstrations_raise_named_errors(make):
    good = np.random.default_rng(0).normal(size=(30, 2))
    bad_nan = good.copy()
    bad_nan[4, 1] = np.nan
    with pytest.raises(ValueError, match="demonstration 1 contains NaN or inf \\(first at sample 4, dimension 1\\)"):
        make(3).fit([good, bad_nan])
    with pytest.raises(ValueError, match="different dimensions D: \\[2, 3\\]"):
        make(3).fit([good, np.zeros((30, 3))])
    with pytest.raises(ValueError, match="demonstration 0 has 2 samples, fewer than the 3 states"):
        make(3).fit([good[:2]])
    with pytest.raises(ValueError, match="n_states must be an integer >= 1"):
        make(0).fit([good])
    with pytest.raises(ValueError, match="expected \\(N_m, D\\); use x\\[:, None\\]"):
        make(3).fit([good[:, 0]])
    with pytest.raises(ValueError, match="empty list"):
        make(3).fit([])


def test_bad_hyperparameters_raise_named_errors():
    demos = [np.random.default_rng(0).normal(size=(30, 2))]
    with pytest.raises(ValueError, match="dmax must be an integer >= 1"):
        GaussianHSMM(3, dmax=0).fit(demos)
    with pytest.raises(ValueError, match="reg must be a finite number >= 0"):
        GaussianHMM(3, reg=-1.0).fit(demos)
    with pytest.raises(ValueError, match="unknown letters \\['x'\\]"):
        GaussianHSMM(3, params="stx").fit(demos)
    with pytest.raises(ValueError, match="zero diagonal"):
        GaussianHSMM.from_params([1, 0], np.eye(2), np.zeros((2, 1)), np.ones((2, 1, 1)), [3, 3], [1, 1], dmax=5)
    with pytest.raises(ValueError, match="covars must have shape \\(2, 1, 1\\)"):
        GaussianHMM.from_params([1, 0], np.eye(2), np.zeros((2, 1)), np.ones((2, 2, 2)))


@pytest.mark.parametrize("make", ESTIMATORS)
def test_degenerate_data_is_handled_by_regularization(make):
    demos = [np.ones((40, 2)), np.ones((35, 2))]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        model = make(3).fit(demos)
    assert np.all(np.isfinite(model.means_)) and np.all(np.isfinite(model.covars_))
    assert np.isfinite(model.score(demos))


def test_a_state_no_sample_visits_keeps_its_gaussian():
    demos = [left_right_hsmm(K=2, seed=0).sample(random_state=s)[0] for s in range(3)]
    means = np.array([[0.0, 0.0], [1.0, 1.0], [500.0, 500.0]])
    hmm = GaussianHMM.from_params([0.5, 0.5, 0.0], np.full((3, 3), 1 / 3), means, np.array([0.2 * np.eye(2)] * 3))
    hmm.init_params = ""
    hmm.fit(demos)
    np.testing.assert_array_equal(hmm.means_[2], [500.0, 500.0])
    assert np.all(np.isfinite(hmm.covars_))


def test_compiled_and_numpy_forward_backward_agree():
    rng = np.random.default_rng(7)
    g, pi, A, pmf = random_model(rng, 4, 2, 9, terminal=True)
    log_b = g.log_pdf(sample_points(rng, g, 25))
    for censored in (True, False):
        a = hsmm_module.forward_backward(log_b, pi, A, pmf, censored)
        b = hsmm_module.forward_backward_numpy(log_b, pi, A, pmf, censored)
        for key in a:
            np.testing.assert_allclose(a[key], b[key], atol=1e-10, err_msg=key)


@pytest.fixture(scope="module")
def s_shape():
    from hsmm_drake.data import load_lasa
    return load_lasa("Sshape", 100)[0]


@pytest.mark.parametrize("make", [GaussianMixture, GaussianHMM, GaussianHSMM])
def test_the_same_data_in_other_units_gives_the_same_states(make, s_shape):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        unit = make(6).fit(s_shape)
        labels = np.concatenate([unit.predict_proba(x).argmax(axis=1) for x in s_shape])
        for factor in (1e-6, 1e6):
            scaled = make(6).fit([factor * x for x in s_shape])
            got = np.concatenate([scaled.predict_proba(factor * x).argmax(axis=1) for x in s_shape])
            assert np.mean(got == labels) >= 0.99, factor
            assert scaled.covariance_floor_ == pytest.approx(factor**2 * unit.covariance_floor_, rel=1e-9)
            np.testing.assert_allclose(scaled.means_, factor * unit.means_, rtol=1e-6, atol=1e-6 * factor)


def test_the_covariance_floor_is_relative_to_the_data_unless_reg_scale_is_given(s_shape):
    X = np.vstack(s_shape)
    model = GaussianMixture(3, reg=1e-3, n_iter=2).fit(s_shape)
    assert model.covariance_floor_ == pytest.approx(1e-3 * np.trace(np.cov(X.T, bias=True)) / 2)
    absolute = GaussianMixture(3, reg=1e-3, reg_scale=1.0, n_iter=2).fit(s_shape)
    assert absolute.covariance_floor_ == 1e-3
    for cov in absolute.covars_:
        assert np.linalg.eigvalsh(cov).min() >= 1e-3 * (1 - 1e-9)
    with pytest.raises(ValueError, match="reg_scale must be a finite number > 0"):
        GaussianHSMM(3, reg_scale=0.0).fit(s_shape)


def test_em_tolerance_is_a_change_per_sample():
    demos = [left_right_hsmm(seed=0).sample(random_state=s)[0] for s in range(3)]
    model = GaussianHSMM(3, tol=1e-3).fit(demos)
    history = np.array(model.monitor_.history)
    assert model.converged_ and abs(history[-1] - history[-2]) < 1e-3 * sum(len(x) for x in demos)
    assert "per sample" in model.monitor_.stop_reason


def test_e_step_memory_is_linear_in_the_sequence_length():
    """N = 3000, K = 4, dmax = 3000: a lattice would take 288 MB; the segment E-step a few MB."""
    import tracemalloc
    rng = np.random.default_rng(5)
    g, pi, A, _ = random_model(rng, 4, 2, 3, terminal=False)
    pmf = np.full((4, 3000), 1.0 / 3000)
    log_b = g.log_pdf(sample_points(rng, g, 3000))
    hsmm_module.forward_backward(log_b[:50], pi, A, pmf[:, :50] * 60, True)     # compile outside the trace
    tracemalloc.start()
    stats = hsmm_module.forward_backward(log_b, pi, A, pmf, True)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert np.isfinite(stats["log_likelihood"]) and peak < 20e6, peak
