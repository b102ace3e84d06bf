"""Gaussian mixture model with full covariances, learned by EM."""

from __future__ import annotations

import numpy as np
from scipy.special import logsumexp

from ._checks import check_demonstrations, check_fitted, check_log_densities, check_probability_vector
from ._em import TOL, EMEstimator, free_probabilities
from .gaussian import GaussianSet, check_gaussians, gaussians_of, regularized_covariance
from .hmm import initialize_gaussians


class GaussianMixture(EMEstimator):
    """GMM: p(x) = sum_k weights_k N(x; means_k, covars_k).

    Args:
        n_states: number of components K.
        reg: covariance floor, relative to the data's scale: every covariance gets
            ``reg * trace(Cov(data)) / D`` on its diagonal (``covariance_floor_``), so the same
            data in other units gives the same components.
        reg_scale: None (the data's scale, above), or a number s: the floor is ``reg * s``
            (``reg_scale=1.0``: reg is absolute, in the data's units^2).
        n_iter, tol: EM stops after n_iter iterations or when the log-likelihood changes by less
            than tol per sample.
        params: which parameters EM updates: 'w' weights, 'm' means, 'c' covariances.
        init_params: which parameters ``fit`` initializes (time bins); the others must already be set.

    Attributes (after ``fit``): weights_, means_, covars_, covariance_floor_, monitor_, n_iter_,
    converged_. ``n_parameters()`` (for ``bic``/``aic``): K - 1 weights, K D means and
    K D (D + 1) / 2 covariances.
    """

    _letters = "wmc"
    _name = "GMM"

    def __init__(self, n_states: int, reg: float = 1e-6, reg_scale: float | None = None, n_iter: int = 300,
                 tol: float = TOL, params: str = "wmc", init_params: str = "wmc"):
        self.n_states, self.reg, self.reg_scale, self.n_iter, self.tol = n_states, reg, reg_scale, n_iter, tol
        self.params, self.init_params = params, init_params

    @classmethod
    def from_params(cls, weights, means, covars, **kwargs) -> "GaussianMixture":
        means, covars = check_gaussians(means, covars)
        model = cls(means.shape[0], **kwargs)
        model.weights_ = check_probability_vector("weights", weights, means.shape[0])
        model.means_, model.covars_ = means.copy(), covars.copy()
        return model

    # -- public API ---------------------------------------------------------------------------
    def fit(self, demos) -> "GaussianMixture":
        k, n_iter, tol = self._check_settings()
        demos = check_demonstrations(demos, n_states=k)
        self._set_covariance_floor(demos)
        self._initialize(demos, k)
        self._run_em(demos, n_iter, tol)
        return self

    def _em_iteration(self, demos) -> float:
        X = np.vstack(demos)
        resp, ll = self._e_step(X)
        self._m_step(X, resp)
        return ll

    def score(self, demos) -> float:
        """Total log-likelihood of the demonstrations."""
        check_fitted(self)
        demos = check_demonstrations(demos, n_dims=self.means_.shape[1])
        return float(sum(self._e_step(x)[1] for x in demos))

    def predict_proba(self, X) -> np.ndarray:
        """Component posteriors (N, K) of the samples (exact for any finite input: log space)."""
        check_fitted(self)
        X = check_demonstrations([X], n_dims=self.means_.shape[1])[0]
        return self._e_step(X)[0]

    def _free_parameters(self) -> dict:
        return {"w": free_probabilities(self.weights_), **self._gaussian_parameters()}

    @property
    def gaussians(self) -> GaussianSet:
        check_fitted(self)
        return gaussians_of(self)

    # -- EM -----------------------------------------------------------------------------------
    def _initialize(self, demos, k):
        initialize_gaussians(self, demos, k)
        if "w" in self.init_params:
            self.weights_ = np.full(k, 1.0 / k)
        self._require(("weights_", "means_", "covars_"))

    def _e_step(self, X):
        with np.errstate(divide="ignore"):
            log_joint = check_log_densities(self.gaussians.log_pdf(X)) + np.log(self.weights_)
        log_px = logsumexp(log_joint, axis=1)
        return np.exp(log_joint - log_px[:, None]), float(log_px.sum())

    def _m_step(self, X, resp):
        nk = resp.sum(axis=0)
        if "w" in self.params:
            self.weights_ = nk / nk.sum()
        for k in np.flatnonzero(nk > 1e-10):    # a component no sample visits keeps its Gaussian
            if "m" in self.params:
                self.means_[k] = resp[:, k] @ X / nk[k]
            if "c" in self.params:
                self.covars_[k] = regularized_covariance(X, resp[:, k], self.means_[k], self.covariance_floor_)
