"""The EM loop shared by the estimators: progress through logging, a tolerance and an iteration cap.

Also what the estimators share besides: hyperparameter checks, the scale-free covariance floor and
the information criteria (BIC, AIC) of a fitted model.
"""

from __future__ import annotations

import logging
import math
import warnings

import numpy as np

logger = logging.getLogger("hsmm_drake.learning")

TOL = 1e-4
"""Default EM tolerance: the change of the log-likelihood per sample below which EM has converged."""


class ConvergenceMonitor:
    """Records the log-likelihood of every EM iteration and decides when to stop.

    EM stops when the log-likelihood changes by less than ``tol`` per sample (the change of the
    total divided by ``n_samples``), so that one tolerance suits a short demonstration and a long
    one alike; or after ``n_iter`` iterations.
    """

    def __init__(self, tol: float, n_iter: int, name: str, n_samples: int = 1):
        self.tol, self.n_iter, self.name, self.n_samples = tol, n_iter, name, max(int(n_samples), 1)
        self.history: list[float] = []
        self.stop_reason = ""

    def report(self, log_likelihood: float) -> bool:
        """Record one iteration; return True when EM should stop."""
        self.history.append(float(log_likelihood))
        it = len(self.history)
        delta = self.history[-1] - self.history[-2] if it > 1 else np.inf
        per_sample = delta / self.n_samples
        logger.info("%s EM iteration %d: log-likelihood %.6f (change %+.3g)", self.name, it, log_likelihood, delta)
        if it > 1 and delta < -1e-6 * max(1.0, abs(self.history[-1])):
            warnings.warn(f"{self.name} EM: the log-likelihood decreased by {-delta:.3g} at iteration {it}", RuntimeWarning)
        if not np.isfinite(log_likelihood):
            self.stop_reason = f"stopped: non-finite log-likelihood at iteration {it}"
        elif abs(per_sample) < self.tol:
            self.stop_reason = (f"converged after {it} iterations (change {delta:.3g}, {per_sample:.3g} per sample "
                                f"< tol {self.tol:g})")
        elif it >= self.n_iter:
            self.stop_reason = (f"reached n_iter={self.n_iter} without converging (last change {delta:.3g}, "
                                f"{per_sample:.3g} per sample, tol {self.tol:g})")
        else:
            return False
        if self.converged:
            logger.info("%s EM %s", self.name, self.stop_reason)
        else:
            logger.warning("%s EM %s", self.name, self.stop_reason)
        return True

    @property
    def converged(self) -> bool:
        return self.stop_reason.startswith("converged")


class EMEstimator:
    """What the EM estimators share: hyperparameter checks, the EM loop and BIC/AIC.

    Subclasses define ``_letters`` (the parameter letters of ``params``/``init_params``),
    ``_name`` (for the log), ``_em_iteration(demos) -> log-likelihood`` (one E and M step),
    ``score(demos)`` and ``_free_parameters() -> dict`` (the count per parameter letter).
    """

    _letters = ""
    _name = ""

    def _check_settings(self) -> tuple[int, int, float]:
        from ._checks import check_n_states, check_params, check_positive
        k = check_n_states(self.n_states)
        self.reg = check_positive("reg", self.reg, allow_zero=True)
        if self.reg_scale is not None:
            self.reg_scale = check_positive("reg_scale", self.reg_scale)
        n_iter, tol = check_em_settings(self.n_iter, self.tol)
        check_params("params", self.params, self._letters)
        check_params("init_params", self.init_params, self._letters)
        return k, n_iter, tol

    def _set_covariance_floor(self, demos) -> None:
        from .gaussian import covariance_floor
        self.covariance_floor_ = covariance_floor(np.vstack(demos), self.reg, self.reg_scale)

    def _run_em(self, demos, n_iter: int, tol: float) -> None:
        self.mean_length_ = float(np.mean([len(x) for x in demos]))
        monitor = ConvergenceMonitor(tol, n_iter, self._name, sum(len(x) for x in demos))
        while not monitor.report(self._em_iteration(demos)):
            pass
        self.monitor_ = monitor
        self.n_iter_, self.converged_ = len(monitor.history), monitor.converged

    def _require(self, names) -> None:
        for name in names:
            if not hasattr(self, name):
                raise ValueError(f"{name} is not in init_params and was not set (use from_params)")

    # -- information criteria -------------------------------------------------------------------
    def n_parameters(self) -> int:
        """Number of free parameters that EM learns (the letters in ``params``).

        Means K D, full covariances K D (D + 1) / 2; a probability vector or transition row with
        m positive entries counts m - 1 (zeros stay zero under EM: a left-right start or an HSMM's
        one-way transitions cost nothing); HSMM durations 2 per state (mean and variance).
        """
        from ._checks import check_fitted
        check_fitted(self)
        counts = self._free_parameters()
        return int(sum(counts[letter] for letter in self.params))

    def bic(self, demos) -> float:
        """Bayesian information criterion: -2 log L + n_parameters() log(number of samples). Lower is better."""
        from ._checks import check_demonstrations
        demos = check_demonstrations(demos, n_dims=self.means_.shape[1])
        n = sum(len(x) for x in demos)
        return -2.0 * self.score(demos) + self.n_parameters() * math.log(n)

    def aic(self, demos) -> float:
        """Akaike information criterion: -2 log L + 2 n_parameters(). Lower is better."""
        return -2.0 * self.score(demos) + 2.0 * self.n_parameters()

    def _gaussian_parameters(self) -> dict:
        k, d = self.means_.shape
        return {"m": k * d, "c": k * d * (d + 1) // 2}


def free_probabilities(p: np.ndarray) -> int:
    """Free parameters of probability vectors (rows of p): positive entries minus one per non-empty row."""
    p = np.atleast_2d(p)
    positive = (p > 0).sum(axis=1)
    return int(np.sum(np.maximum(positive - 1, 0)))


def check_em_settings(n_iter, tol) -> tuple[int, float]:
    if isinstance(n_iter, bool) or not isinstance(n_iter, (int, np.integer)) or n_iter < 1:
        raise ValueError(f"n_iter must be an integer >= 1, got {n_iter!r}")
    if isinstance(tol, (bool, np.bool_, str, bytes)) or not isinstance(tol, (int, float, np.integer, np.floating)):
        raise TypeError(f"tol must be a number, got {type(tol).__name__} {tol!r}")
    tol = float(tol)
    if not np.isfinite(tol) or tol < 0:
        raise ValueError(f"tol must be a finite number >= 0, got {tol!r}")
    return int(n_iter), tol
