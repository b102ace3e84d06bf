"""Initialization by equal time bins per demonstration (left-right), as the paper's models are."""

from __future__ import annotations

import numpy as np

from .gaussian import regularized_covariance


def time_bin_labels(n_samples: int, n_states: int) -> np.ndarray:
    """State label of each sample when a demonstration is cut into n_states equal time bins."""
    return np.minimum((np.arange(n_samples) * n_states) // n_samples, n_states - 1)


def time_bin_gaussians(demos: list[np.ndarray], n_states: int, floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Means (K, D) and covariances (K, D, D) (plus floor on the diagonal) of the pooled time bins."""
    X = np.vstack(demos)
    labels = np.concatenate([time_bin_labels(len(x), n_states) for x in demos])
    d = X.shape[1]
    means = np.empty((n_states, d))
    covars = np.empty((n_states, d, d))
    for k in range(n_states):
        Xk = X[labels == k]
        means[k] = Xk.mean(axis=0)
        covars[k] = regularized_covariance(Xk, np.ones(len(Xk)), means[k], floor)
    return means, covars


def left_to_right_transmat(n_states: int, stay: float | None) -> np.ndarray:
    """A left-right transition matrix.

    With ``stay`` (the HMM's self-transition probability) each state stays or moves one state on;
    with ``stay=None`` (the HSMM, zero diagonal) each state moves on with probability 1. The last
    state is absorbing for the HMM and terminal (a zero row) for the HSMM.
    """
    a = np.zeros((n_states, n_states))
    for i in range(n_states - 1):
        if stay is None:
            a[i, i + 1] = 1.0
        else:
            a[i, i], a[i, i + 1] = stay, 1.0 - stay
    if stay is not None:
        a[-1, -1] = 1.0
    return a


def mean_bin_length(demos: list[np.ndarray], n_states: int) -> float:
    return float(np.mean([len(x) for x in demos])) / n_states
