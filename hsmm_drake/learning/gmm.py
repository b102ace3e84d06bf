"""Gaussian mixture model with full covariances, learned by EM."""

from __future__ import annotations

import numpy as np
from scipy.special import logsumexp

from ._checks import check_demonstrations, check_n_states, check_params, check_positive, check_probability_vector
from ._em import ConvergenceMonitor, check_em_settings
from .gaussian import GaussianSet, check_gaussians, regularized_covariance
from .init import time_bin_gaussians


class GaussianMixture:
    """GMM: p(x) = sum_k weights_k N(x; means_k, covars_k).

    Args:
        n_states: number of components K.
        reg: added to the diagonal of every covariance (regularization).
        n_iter, tol: EM stops after n_iter iterations or when the log-likelihood changes by < tol.
        params: which parameters EM updates: 'w' weights, 'm' means, 'c' covariances.
        init_params: which parameters ``fit`` initializes (time bins); the others must already be set.
    """

    _letters = "wmc"

    def __init__(self, n_states: int, reg: float = 1e-6, n_iter: int = 100, tol: float = 1e-4,
                 params: str = "wmc", init_params: str = "wmc"):
        self.n_states, self.reg, self.n_iter, self.tol = n_states, reg, n_iter, tol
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
        k = check_n_states(self.n_states)
        self.reg = check_positive("reg", self.reg, allow_zero=True)
        n_iter, tol = check_em_settings(self.n_iter, self.tol)
        check_params("params", self.params, self._letters)
        check_params("init_params", self.init_params, self._letters)
        demos = check_demonstrations(demos, n_states=k)
        self.mean_length_ = float(np.mean([len(x) for x in demos]))
        self._initialize(demos, k)
        X = np.vstack(demos)
        monitor = ConvergenceMonitor(tol, n_iter, "GMM")
        while True:
            resp, ll = self._e_step(X)
            self._m_step(X, resp)
            if monitor.report(ll):
                break
        self.monitor_ = monitor
        self.n_iter_, self.converged_ = len(monitor.history), monitor.converged
        return self

    def score(self, demos) -> float:
        """Total log-likelihood of the demonstrations."""
        demos = check_demonstrations(demos, n_dims=self.means_.shape[1])
        return float(sum(self._e_step(x)[1] for x in demos))

    def predict_proba(self, X) -> np.ndarray:
        X = check_demonstrations([X], n_dims=self.means_.shape[1])[0]
        return self._e_step(X)[0]

    @property
    def gaussians(self) -> GaussianSet:
        return GaussianSet(self.means_, self.covars_)

    # -- EM -----------------------------------------------------------------------------------
    def _initialize(self, demos, k):
        means, covars = time_bin_gaussians(demos, k, self.reg)
        if "m" in self.init_params:
            self.means_ = means
        if "c" in self.init_params:
            self.covars_ = covars
        if "w" in self.init_params:
            self.weights_ = np.full(k, 1.0 / k)
        for name in ("weights_", "means_", "covars_"):
            if not hasattr(self, name):
                raise ValueError(f"{name} is not in init_params and was not set (use from_params)")

    def _e_step(self, X):
        with np.errstate(divide="ignore"):
            log_joint = self.gaussians.log_pdf(X) + np.log(self.weights_)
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
                self.covars_[k] = regularized_covariance(X, resp[:, k], self.means_[k], self.reg)
