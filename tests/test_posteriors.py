"""Posteriors and log-likelihoods exact for any finite input: against literal extended-precision smoothers.

Trajectories are drawn near random models and moved 0, 3, 10 and 1000 standard deviations (of the
widest Gaussian) away in a random direction; hypothesis draws the models and the trajectories.
"""

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from hsmm_drake import _kernels
from hsmm_drake.learning import GaussianHMM, GaussianHSMM, GaussianMixture
from hsmm_drake.learning import hmm as hmm_module
from hsmm_drake.learning import hsmm as hsmm_module
from hsmm_drake.learning.gaussian import GaussianSet

from exact_smoothers import gmm_posteriors, hmm_smoother, hsmm_smoother, log_densities

OFFSETS = (0.0, 3.0, 10.0, 1000.0)
AGREEMENT = 1e-9
SETTINGS = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])


def random_gaussians(rng, K, D):
    means = rng.normal(scale=2.0, size=(K, D))
    L = rng.normal(scale=0.4, size=(K, D, D))
    return GaussianSet(means, L @ np.swapaxes(L, 1, 2) + 0.3 * np.eye(D))


def random_transmat(rng, K, hsmm, sparse):
    A = rng.random((K, K)) + 0.05
    if sparse:                                    # left-right structure: forced passages
        A = np.triu(A, k=1 if hsmm else 0)
        A[:, :] = np.where(np.triu(np.ones((K, K)), k=3 if hsmm else 2) > 0, 0.0, A)
    if hsmm:
        np.fill_diagonal(A, 0.0)
    rows = A.sum(axis=1, keepdims=True)
    return np.where(rows > 0, A / np.where(rows > 0, rows, 1), 0.0)


def random_pmf(rng, K, dmax, gaussian):
    if not gaussian:
        return rng.dirichlet(np.ones(dmax) * 0.5, size=K)
    return hsmm_module.gaussian_duration_pmf(rng.uniform(1, dmax, size=K), rng.uniform(0.3, 3.0, size=K) ** 2, dmax)


def off_data(rng, gaussians, T, offset):
    """Points around randomly chosen means, moved by offset x the widest standard deviation."""
    X = gaussians.means[rng.integers(0, gaussians.n_states, size=T)]
    X = X + 0.6 * rng.normal(size=X.shape)
    sd = np.sqrt(max(np.linalg.eigvalsh(c).max() for c in gaussians.covars))
    direction = rng.normal(size=gaussians.n_dims)
    return X + offset * sd * direction / np.linalg.norm(direction)


cases = st.tuples(st.integers(0, 2**31 - 1), st.integers(2, 4), st.integers(1, 2), st.sampled_from(OFFSETS))


def draw(case):
    """(rng, K random Gaussians in D dimensions, K, offset) of a hypothesis case."""
    seed, K, D, offset = case
    rng = np.random.default_rng(seed)
    return rng, random_gaussians(rng, K, D), K, offset


def assert_close(got, want, tol, what):
    assert not np.isnan(got).any(), f"{what}: NaN"
    np.testing.assert_allclose(got, want, rtol=0, atol=tol, err_msg=what)


def assert_log_likelihood(got, want):
    assert np.isfinite(got)
    assert abs(got - want) <= 1e-12 * max(1.0, abs(want)), (got, want)


@SETTINGS
@given(cases, st.integers(2, 9), st.booleans(), st.booleans(), st.booleans())
def test_hsmm_forward_backward_equals_the_expanded_chain_smoother(case, dmax, censored, gaussian_pmf, sparse):
    rng, g, K, offset = draw(case)
    pi, A, pmf = rng.dirichlet(np.ones(K)), random_transmat(rng, K, True, sparse), random_pmf(rng, K, dmax, gaussian_pmf)
    log_b = g.log_pdf(off_data(rng, g, int(rng.integers(K, 30)), offset))
    want = hsmm_smoother(log_b, pi, A, pmf, censored)
    paths = [hsmm_module.forward_backward, hsmm_module.forward_backward_numpy]
    if not np.isfinite(want["log_likelihood"]):
        for path in paths:
            with pytest.raises(FloatingPointError):
                path(log_b, pi, A, pmf, censored)
        return
    for path in paths:
        got = path(log_b, pi, A, pmf, censored)
        for key in ("gamma", "start", "trans", "durations"):
            assert_close(got[key], want[key], AGREEMENT, f"{path.__name__} {key} at {offset} sd")
        assert_log_likelihood(got["log_likelihood"], want["log_likelihood"])
        assert_log_likelihood(got["log_likelihood_backward"], want["log_likelihood"])


@SETTINGS
@given(cases, st.booleans())
def test_hsmm_predict_proba_and_score_are_exact_off_the_data(case, right_censored):
    rng, g, K, offset = draw(case)
    dmax = int(rng.integers(4, 15))
    model = GaussianHSMM.from_params(np.eye(K)[0], np.eye(K, k=1), g.means, g.covars,
                                     rng.uniform(2, dmax, size=K), rng.uniform(0.5, 6.0, size=K), dmax=dmax,
                                     right_censored=right_censored)
    X = off_data(rng, g, int(rng.integers(K, 3 * dmax)), offset)
    log_b = model.gaussians.log_pdf(X)
    np.testing.assert_allclose(log_b, log_densities(X, model.means_, model.covars_), rtol=1e-12)
    want = hsmm_smoother(log_b, model.startprob_, model.transmat_, model.duration_pmf(), right_censored)
    if not right_censored and not np.isfinite(want["log_likelihood"]):      # the model treats it as censored
        want = hsmm_smoother(log_b, model.startprob_, model.transmat_, model.duration_pmf(), True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        if not np.isfinite(want["log_likelihood"]):
            with pytest.raises(ValueError, match="impossible under the HSMM"):
                model.predict_proba(X)
            return
        gamma = model.predict_proba(X)
        score = model.score([X])
    assert_close(gamma, want["gamma"], AGREEMENT, f"predict_proba at {offset} sd")
    np.testing.assert_allclose(gamma.sum(axis=1), 1.0, atol=1e-12)
    assert_log_likelihood(score, want["log_likelihood"])


@SETTINGS
@given(cases, st.booleans())
def test_hmm_forward_backward_and_estimator_are_exact_off_the_data(case, sparse):
    rng, g, K, offset = draw(case)
    A = random_transmat(rng, K, False, sparse)
    pi = rng.dirichlet(np.ones(K))
    X = off_data(rng, g, int(rng.integers(1, 40)), offset)
    log_b = g.log_pdf(X)
    gamma, xi, ll = hmm_smoother(log_b, pi, A)
    for path in (hmm_module.forward_backward, hmm_module.forward_backward_numpy):
        got_gamma, got_xi, got_ll = path(log_b, pi, A)
        assert_close(got_gamma, gamma, AGREEMENT, f"{path.__name__} gamma at {offset} sd")
        assert_close(got_xi, xi, AGREEMENT * len(X), f"{path.__name__} xi at {offset} sd")
        assert_log_likelihood(got_ll, ll)
    model = GaussianHMM.from_params(pi, A, g.means, g.covars)
    assert_close(model.predict_proba(X), gamma, AGREEMENT, "GaussianHMM.predict_proba")
    assert_log_likelihood(model.score([X]), ll)


@SETTINGS
@given(cases)
def test_gmm_posteriors_and_score_are_exact_off_the_data(case):
    rng, g, K, offset = draw(case)
    model = GaussianMixture.from_params(rng.dirichlet(np.ones(K)), g.means, g.covars)
    X = off_data(rng, g, 25, offset)
    resp, ll = gmm_posteriors(model.gaussians.log_pdf(X), model.weights_)
    assert_close(model.predict_proba(X), resp, AGREEMENT, f"GMM at {offset} sd")
    assert_log_likelihood(model.score([X]), ll)


def test_s_shape_model_gives_distributions_for_a_shifted_demonstration():
    """The issue's case: the S-shape HSMM and a demonstration 20 mm (about 2 sd) to 1000 sd away."""
    from hsmm_drake.data import load_lasa
    demos, _ = load_lasa("Sshape", 200)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        model = GaussianHSMM(6).fit(demos)
    sd = np.sqrt(max(np.linalg.eigvalsh(c).max() for c in model.covars_))
    log_bs = []
    for shift in (20.0, 3 * sd, 10 * sd, 1000 * sd):
        X = demos[0] + shift
        gamma = model.predict_proba(X)
        assert not np.isnan(gamma).any() and np.all(gamma >= 0)
        np.testing.assert_allclose(gamma.sum(axis=1), 1.0, atol=1e-12)
        assert np.isfinite(model.score([X]))
        log_bs.append(model.gaussians.log_pdf(X))
    pmf = model.duration_pmf()
    for log_b in log_bs[:2]:
        a = hsmm_module.forward_backward(log_b, model.startprob_, model.transmat_, pmf, True)
        b = hsmm_module.forward_backward_numpy(log_b, model.startprob_, model.transmat_, pmf, True)
        for key in ("gamma", "start", "trans", "durations"):
            np.testing.assert_allclose(a[key], b[key], atol=AGREEMENT, err_msg=key)
        assert a["log_likelihood"] == pytest.approx(b["log_likelihood"], rel=1e-12)


@pytest.mark.parametrize("make", [lambda g: GaussianMixture.from_params(np.full(2, 0.5), g.means, g.covars),
                                  lambda g: GaussianHMM.from_params([1, 0], [[0.9, 0.1], [0, 1]], g.means, g.covars),
                                  lambda g: GaussianHSMM.from_params([1, 0], [[0, 1], [0, 0]], g.means, g.covars,
                                                                     [5, 5], [2, 2], dmax=20)])
def test_a_sample_too_far_for_float64_is_a_named_error_not_nan(make):
    g = GaussianSet(np.array([[0.0], [1.0]]), np.array([[[1.0]], [[1.0]]]))
    X = np.linspace(0, 1, 8)[:, None]
    X[3] = 1e200                                  # finite, but its squared distance overflows
    with pytest.raises(ValueError, match="log-density of sample 3 .* too far from the model"):
        make(g).predict_proba(X)


def test_the_compiled_kernel_is_used_for_gaussian_durations_and_the_lattice_otherwise():
    pmf = hsmm_module.gaussian_duration_pmf([3.0, 8.0], [1.0, 4.0], 30)
    assert hsmm_module.DurationTables(pmf).fast
    holes = np.full((2, 5), 0.2)
    holes[0, 2] = 0.0
    holes[0] /= holes[0].sum()
    assert not hsmm_module.DurationTables(holes).fast       # a zero inside the support
    if _kernels.HAVE_NUMBA:
        assert _kernels.hsmm_em_pass is not None and _kernels.hmm_em_pass is not None


@SETTINGS
@given(cases, st.booleans(), st.integers(1, 7))
def test_the_threaded_batch_e_step_gives_each_sequence_the_numbers_of_a_serial_pass(case, censored, n_sequences):
    rng, g, K, offset = draw(case)
    pi, A = rng.dirichlet(np.ones(K)), random_transmat(rng, K, True, bool(rng.integers(2)))
    tables = hsmm_module.DurationTables(random_pmf(rng, K, int(rng.integers(3, 12)), True))
    sequences = [off_data(rng, g, int(rng.integers(K, 40)), offset) for _ in range(n_sequences)]
    batch = hsmm_module.batch_statistics(sequences, g, pi, A, tables, censored)
    assert len(batch) == n_sequences
    for x, got in zip(sequences, batch):
        try:
            want = hsmm_module.forward_backward(g.log_pdf(x), pi, A, tables.pmf, censored, tables)
        except FloatingPointError:
            assert got is None                  # impossible: left to the caller's fallback
            continue
        if not _kernels.HAVE_NUMBA:
            assert got is None
            continue
        for key in ("gamma", "start", "trans", "durations"):
            assert np.array_equal(got[key], want[key]), key          # bit for bit
        assert got["log_likelihood"] == want["log_likelihood"]


def test_em_learns_the_same_model_on_one_thread_and_on_several(monkeypatch):
    rng = np.random.default_rng(3)
    t = np.linspace(0, 1, 120)[:, None]
    demos = [np.hstack([np.sin(3 * t), np.cos(2 * t)]) + 0.02 * rng.normal(size=(120, 2)) for _ in range(5)]
    models = {}
    for threads in ("1", "3"):
        monkeypatch.setenv("HSMM_DRAKE_THREADS", threads)
        models[threads] = GaussianHSMM(4, tol=1e-3).fit(demos)
        gammas = models[threads].predict_proba_all(demos)
        for x, gamma in zip(demos, gammas):
            assert np.array_equal(gamma, models[threads].predict_proba(x))
    for name in ("means_", "covars_", "duration_means_", "duration_vars_", "transmat_"):
        assert np.array_equal(getattr(models["1"], name), getattr(models["3"], name)), name
    assert models["1"].n_iter_ == models["3"].n_iter_


@pytest.mark.parametrize("value", ["0", "-2", "two"])
def test_a_bad_thread_count_is_a_named_error(monkeypatch, value):
    from hsmm_drake.learning import _threads

    monkeypatch.setenv("HSMM_DRAKE_THREADS", value)
    with pytest.raises(ValueError, match="HSMM_DRAKE_THREADS must be a positive integer"):
        _threads.n_threads()


@given(st.lists(st.integers(1, 500), min_size=1, max_size=20), st.integers(1, 6))
@settings(max_examples=60, deadline=None, derandomize=True, database=None)
def test_chunks_are_contiguous_cover_every_item_and_are_at_most_n(sizes, n):
    from hsmm_drake.learning import _threads

    ranges = _threads.chunks(sizes, n)
    assert 1 <= len(ranges) <= n
    assert [i for r in ranges for i in r] == list(range(len(sizes)))
    assert all(len(r) > 0 for r in ranges)
