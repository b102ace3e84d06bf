"""The EM loop shared by the estimators: progress through logging, a tolerance and an iteration cap."""

from __future__ import annotations

import logging
import warnings

import numpy as np

logger = logging.getLogger("hsmm_drake.learning")


class ConvergenceMonitor:
    """Records the log-likelihood of every EM iteration and decides when to stop."""

    def __init__(self, tol: float, n_iter: int, name: str):
        self.tol, self.n_iter, self.name = tol, n_iter, name
        self.history: list[float] = []
        self.stop_reason = ""

    def report(self, log_likelihood: float) -> bool:
        """Record one iteration; return True when EM should stop."""
        self.history.append(float(log_likelihood))
        it = len(self.history)
        delta = self.history[-1] - self.history[-2] if it > 1 else np.inf
        logger.info("%s EM iteration %d: log-likelihood %.6f (change %+.3g)", self.name, it, log_likelihood, delta)
        if it > 1 and delta < -1e-6 * max(1.0, abs(self.history[-1])):
            warnings.warn(f"{self.name} EM: the log-likelihood decreased by {-delta:.3g} at iteration {it}", RuntimeWarning)
        if not np.isfinite(log_likelihood):
            self.stop_reason = f"stopped: non-finite log-likelihood at iteration {it}"
        elif abs(delta) < self.tol:
            self.stop_reason = f"converged after {it} iterations (change {delta:.3g} < tol {self.tol:g})"
        elif it >= self.n_iter:
            self.stop_reason = f"reached n_iter={self.n_iter} without converging (last change {delta:.3g}, tol {self.tol:g})"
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
    """What the EM estimators share: hyperparameter checks and the EM loop.

    Subclasses define ``_letters`` (the parameter letters of ``params``/``init_params``),
    ``_name`` (for the log) and ``_em_iteration(demos) -> log-likelihood`` (one E and M step).
    """

    _letters = ""
    _name = ""

    def _check_settings(self) -> tuple[int, int, float]:
        from ._checks import check_n_states, check_params, check_positive
        k = check_n_states(self.n_states)
        self.reg = check_positive("reg", self.reg, allow_zero=True)
        n_iter, tol = check_em_settings(self.n_iter, self.tol)
        check_params("params", self.params, self._letters)
        check_params("init_params", self.init_params, self._letters)
        return k, n_iter, tol

    def _run_em(self, demos, n_iter: int, tol: float) -> None:
        self.mean_length_ = float(np.mean([len(x) for x in demos]))
        monitor = ConvergenceMonitor(tol, n_iter, self._name)
        while not monitor.report(self._em_iteration(demos)):
            pass
        self.monitor_ = monitor
        self.n_iter_, self.converged_ = len(monitor.history), monitor.converged

    def _require(self, names) -> None:
        for name in names:
            if not hasattr(self, name):
                raise ValueError(f"{name} is not in init_params and was not set (use from_params)")


def check_em_settings(n_iter, tol) -> tuple[int, float]:
    if isinstance(n_iter, bool) or not isinstance(n_iter, (int, np.integer)) or n_iter < 1:
        raise ValueError(f"n_iter must be an integer >= 1, got {n_iter!r}")
    tol = float(tol)
    if not np.isfinite(tol) or tol < 0:
        raise ValueError(f"tol must be a finite number >= 0, got {tol!r}")
    return int(n_iter), tol
