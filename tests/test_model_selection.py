"""BIC/AIC on every estimator and select_n_states: known HSMMs are given back their number of states."""

import math
import warnings

import numpy as np
import pytest

from hsmm_drake.learning import GaussianHMM, GaussianHSMM, GaussianMixture, select_n_states

from helpers import left_right_hsmm


def known_hsmm(K, seed):
    """Left-right, well separated states on an arc, durations 10-20 steps."""
    rng = np.random.default_rng(seed)
    angles = np.linspace(0, 1.5 * np.pi, K)
    means = 3.0 * np.column_stack([np.cos(angles), np.sin(angles)]) + rng.normal(scale=0.1, size=(K, 2))
    return GaussianHSMM.from_params(np.eye(K)[0], np.eye(K, k=1), means, np.array([0.1 * np.eye(2)] * K),
                                    rng.uniform(10, 20, size=K), rng.uniform(2, 6, size=K), dmax=60)


def test_select_n_states_gives_back_the_number_of_states_of_known_hsmms():
    found = []
    for K in (3, 4, 6):
        for seed in range(2):
            demos = [known_hsmm(K, seed).sample(random_state=100 * seed + s)[0] for s in range(4)]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                best, table = select_n_states(demos, range(2, 10))
            assert [row["n_states"] for row in table] == list(range(2, 10))
            found.append(best == K)
    assert sum(found) >= 5, found


@pytest.mark.parametrize("make, count", [
    # left-right HSMM, K=3, D=2: start 0, transitions 0 (one way out), means 6, covariances 9, durations 6
    (lambda: GaussianHSMM(3), 0 + 0 + 6 + 9 + 6),
    # left-right HMM: start 0, one free stay/move probability per non-final row (2), means 6, covariances 9
    (lambda: GaussianHMM(3), 0 + 2 + 6 + 9),
    # ergodic HMM: start 2, transitions 3 x 2, means 6, covariances 9
    (lambda: GaussianHMM(3, left_to_right=False), 2 + 6 + 6 + 9),
    # GMM: weights 2, means 6, covariances 9
    (lambda: GaussianMixture(3), 2 + 6 + 9),
    # only what EM learns counts: 'm' and 'd' of the HSMM
    (lambda: GaussianHSMM(3, params="md"), 6 + 6),
])
def test_bic_and_aic_count_the_documented_parameters(make, count):
    demos = [left_right_hsmm(seed=0).sample(random_state=s)[0] for s in range(3)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        model = make().fit(demos)
    assert model.n_parameters() == count
    ll, n = model.score(demos), sum(len(x) for x in demos)
    assert model.bic(demos) == pytest.approx(-2 * ll + count * math.log(n))
    assert model.aic(demos) == pytest.approx(-2 * ll + 2 * count)


def test_select_n_states_reports_candidates_it_cannot_fit_and_checks_its_arguments():
    demos = [left_right_hsmm(seed=0).sample(random_state=s)[0] for s in range(2)]
    shortest = min(len(x) for x in demos)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        best, table = select_n_states(demos, [2, 3, shortest + 1], estimator=GaussianMixture, criterion="aic")
    assert best in (2, 3)
    assert "fewer than the" in table[-1]["error"] and table[-1]["aic"] == math.inf
    with pytest.raises(ValueError, match="criterion must be one of"):
        select_n_states(demos, [2], criterion="dic")
    with pytest.raises(ValueError, match="candidates is empty"):
        select_n_states(demos, [])
    with pytest.raises(ValueError, match="n_states must be an integer >= 1"):
        select_n_states(demos, [2, 0])
    with pytest.raises(ValueError, match="no candidate could be fitted"):
        select_n_states(demos, [shortest + 1])
