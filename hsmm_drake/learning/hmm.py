"""Gaussian hidden Markov model learned by Baum-Welch over several sequences (log-space recursions)."""

from __future__ import annotations

import numpy as np

from .. import _kernels
from .. import _validate
from ._checks import check_demonstrations, check_fitted, check_log_densities, check_probability_vector, check_transmat
from ._em import TOL, EMEstimator, free_probabilities
from .gaussian import GaussianSet, check_gaussians, gaussians_of, regularized_covariance
from .init import left_to_right_transmat, mean_bin_length, time_bin_gaussians


def _safe_log(x):
    with np.errstate(divide="ignore"):
        return np.log(x)


def _logsumexp(x, axis):
    """log sum exp along ``axis``; -inf (not NaN) where every term is -inf."""
    m = np.max(x, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        return np.squeeze(m, axis=axis) + np.log(np.sum(np.exp(x - m), axis=axis))


def forward_backward(log_b: np.ndarray, startprob: np.ndarray, transmat: np.ndarray):
    """Forward-backward of one sequence, exact for any finite log-densities (compiled when possible).

    Args:
        log_b: (N, K) log emission densities.

    Returns:
        gamma (N, K) state posteriors, xi_sum (K, K) expected transition counts, log-likelihood.

    Raises:
        FloatingPointError: the sequence is impossible under the model.
    """
    log_b = check_log_densities(log_b)
    if _kernels.hmm_em_pass is None:
        return forward_backward_numpy(log_b, startprob, transmat)
    gamma, xi, ll, status = _kernels.hmm_em_pass(log_b, np.ascontiguousarray(startprob, dtype=float),
                                                 np.ascontiguousarray(transmat, dtype=float))
    if status:
        raise FloatingPointError("the sequence is impossible under the model")
    return gamma, xi, float(ll)


def forward_backward_numpy(log_b: np.ndarray, startprob: np.ndarray, transmat: np.ndarray):
    """The same in numpy: log-space recursions renormalized to a zero maximum at every step."""
    n, k = log_b.shape
    log_a = _safe_log(np.asarray(transmat, dtype=float))
    la = np.empty((n, k))
    log_l = 0.0
    prior = _safe_log(np.asarray(startprob, dtype=float))
    for t in range(n):
        if t:
            prior = _logsumexp(la[t - 1][:, None] + log_a, axis=0)
        u = prior + log_b[t]
        m = u.max()
        if not np.isfinite(m):
            raise FloatingPointError("the sequence is impossible under the model")
        la[t] = u - m
        log_l += m
    log_l += float(_logsumexp(la[-1], axis=0))
    lb = np.zeros((n, k))
    xi = np.zeros((k, k))
    nxt = None
    for t in range(n - 2, -1, -1):
        nxt = log_b[t + 1] + lb[t + 1]
        lb[t] = _logsumexp(log_a + nxt[None, :], axis=1)
        lb[t] -= lb[t].max()
    post = la + lb
    gamma = np.exp(post - post.max(axis=1, keepdims=True))
    gamma /= gamma.sum(axis=1, keepdims=True)
    if n > 1:
        terms = la[:-1, :, None] + log_a[None] + (log_b[1:] + lb[1:])[:, None, :]      # (N-1, K, K)
        flat = terms.reshape(n - 1, -1)
        xi = np.exp(flat - _logsumexp(flat, axis=1)[:, None]).reshape(n - 1, k, k).sum(axis=0)
    return gamma, xi, float(log_l)


class GaussianHMM(EMEstimator):
    """HMM with one full-covariance Gaussian per state.

    Args:
        n_states: number of states K.
        left_to_right: start in state 0 and only stay or move one state on (the paper's robot models);
            otherwise every transition is allowed.
        reg: covariance floor relative to the data's scale: every covariance gets
            ``reg * trace(Cov(data)) / D`` on its diagonal (``covariance_floor_``), so the same data
            in other units gives the same states.
        reg_scale: None (the data's scale, above) or a number s: the floor is ``reg * s``
            (``reg_scale=1.0``: reg is absolute, in the data's units^2).
        n_iter, tol: EM stops after n_iter iterations or when the log-likelihood changes by less
            than tol per sample.
        params: parameters EM updates: 's' startprob, 't' transmat, 'm' means, 'c' covars.
        init_params: parameters ``fit`` initializes by time bins; the others must already be set
            (for example with ``from_params``), which is how a model can reuse another's Gaussians.

    Attributes (after ``fit``): startprob_, transmat_, means_, covars_, covariance_floor_,
    monitor_, n_iter_, converged_, mean_length_. ``n_parameters()`` (for ``bic``/``aic``): per state
    D means and D (D + 1) / 2 covariances, plus the positive start and transition probabilities
    less one per row (a left-right model: one per non-final state).
    """

    _letters = "stmc"
    _name = "HMM"

    def __init__(self, n_states: int, left_to_right: bool = True, reg: float = 1e-6, reg_scale: float | None = None,
                 n_iter: int = 300, tol: float = TOL, params: str = "stmc", init_params: str = "stmc"):
        self.n_states, self.left_to_right, self.reg, self.reg_scale = n_states, left_to_right, reg, reg_scale
        self.n_iter, self.tol, self.params, self.init_params = n_iter, tol, params, init_params

    @classmethod
    def from_params(cls, startprob, transmat, means, covars, **kwargs) -> "GaussianHMM":
        means, covars = check_gaussians(means, covars)
        k = means.shape[0]
        model = cls(k, **kwargs)
        model.startprob_ = check_probability_vector("startprob", startprob, k)
        model.transmat_ = check_transmat(transmat, k, zero_diagonal=False)
        if np.any(model.transmat_.sum(axis=1) == 0):
            raise ValueError("every HMM transmat row must sum to 1")
        model.means_, model.covars_ = means.copy(), covars.copy()
        return model

    @property
    def gaussians(self) -> GaussianSet:
        check_fitted(self)
        return gaussians_of(self)

    # -- public API ---------------------------------------------------------------------------
    def fit(self, demos) -> "GaussianHMM":
        k, n_iter, tol = self._check_settings()
        demos = check_demonstrations(demos, n_states=k)
        self._set_covariance_floor(demos)
        self._initialize(demos, k)
        self._run_em(demos, n_iter, tol)
        return self

    def _em_iteration(self, demos) -> float:
        stats, ll = self._e_step(demos)
        self._m_step(stats)
        return ll

    def score(self, demos) -> float:
        """Total log-likelihood of the demonstrations."""
        check_fitted(self)
        demos = check_demonstrations(demos, n_dims=self.means_.shape[1])
        g = self.gaussians
        return float(sum(self._forward_backward(g.log_pdf(x))[2] for x in demos))

    def predict_proba(self, X) -> np.ndarray:
        """Smoothed state posteriors (N, K) of one sequence (exact for any finite input)."""
        check_fitted(self)
        X = check_demonstrations([X], n_dims=self.means_.shape[1])[0]
        return self._forward_backward(self.gaussians.log_pdf(X))[0]

    def _forward_backward(self, log_b):
        try:
            return forward_backward(log_b, self.startprob_, self.transmat_)
        except FloatingPointError as err:
            raise ValueError(f"a sequence is impossible under the HMM ({err})") from None

    def _free_parameters(self) -> dict:
        return {"s": free_probabilities(self.startprob_), "t": free_probabilities(self.transmat_),
                **self._gaussian_parameters()}

    def sample(self, n_samples: int, random_state=None) -> tuple[np.ndarray, np.ndarray]:
        """Draw one sequence: observations (n_samples, D) and states (n_samples,)."""
        check_fitted(self)
        n_samples = _validate.integer("n_samples", n_samples, low=1, high=100_000_000)
        rng = np.random.default_rng(random_state)
        states = np.empty(n_samples, dtype=int)
        s = rng.choice(self.n_states, p=self.startprob_)
        for t in range(n_samples):
            states[t] = s
            s = rng.choice(self.n_states, p=self.transmat_[s])
        chol = np.linalg.cholesky(self.covars_)
        noise = rng.standard_normal((n_samples, self.means_.shape[1]))
        X = self.means_[states] + np.einsum("nij,nj->ni", chol[states], noise)
        return X, states

    # -- EM -----------------------------------------------------------------------------------
    def _initialize(self, demos, k):
        initialize_gaussians_and_start(self, demos, k)
        if "t" in self.init_params:
            stay = 1.0 - 1.0 / max(mean_bin_length(demos, k), 1.0 + 1e-9)
            if self.left_to_right:
                self.transmat_ = left_to_right_transmat(k, stay)
            else:
                self.transmat_ = np.full((k, k), (1.0 - stay) / max(k - 1, 1))
                np.fill_diagonal(self.transmat_, stay if k > 1 else 1.0)
        self._require(("startprob_", "transmat_", "means_", "covars_"))

    def _e_step(self, demos):
        g = self.gaussians
        k = self.n_states
        stats = {"start": np.zeros(k), "trans": np.zeros((k, k)), "gamma": [], "X": demos}
        total = 0.0
        for x in demos:
            gamma, xi_sum, ll = self._forward_backward(g.log_pdf(x))
            stats["start"] += gamma[0]
            stats["trans"] += xi_sum
            stats["gamma"].append(gamma)
            total += ll
        return stats, total

    def _m_step(self, stats):
        if "s" in self.params:
            self.startprob_ = stats["start"] / stats["start"].sum()
        if "t" in self.params:
            self.transmat_ = normalized_rows(stats["trans"], self.transmat_)
        update_gaussians(self, np.vstack(stats["X"]), np.vstack(stats["gamma"]))


def normalized_rows(counts: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """Transition counts normalized per row; a row without counts keeps its previous values."""
    rows = counts.sum(axis=1, keepdims=True)
    return np.where(rows > 1e-300, counts / np.maximum(rows, 1e-300), previous)


def initialize_gaussians(model, demos, k) -> None:
    """Time-bin means and covariances, for the letters 'm' and 'c' of init_params."""
    means, covars = time_bin_gaussians(demos, k, model.covariance_floor_)
    if "m" in model.init_params:
        model.means_ = means
    if "c" in model.init_params:
        model.covars_ = covars


def initialize_gaussians_and_start(model, demos, k) -> None:
    """Time-bin Gaussians and the start probabilities, for the letters in init_params."""
    initialize_gaussians(model, demos, k)
    if "s" in model.init_params:
        model.startprob_ = np.eye(k)[0] if model.left_to_right else np.full(k, 1.0 / k)


def update_gaussians(model, X: np.ndarray, gamma: np.ndarray) -> None:
    """M-step of the output Gaussians; a state that no sample visits keeps its Gaussian."""
    nk = gamma.sum(axis=0)
    for k in np.flatnonzero(nk > 1e-10):
        if "m" in model.params:
            model.means_[k] = gamma[:, k] @ X / nk[k]
        if "c" in model.params:
            model.covars_[k] = regularized_covariance(X, gamma[:, k], model.means_[k], model.covariance_floor_)
