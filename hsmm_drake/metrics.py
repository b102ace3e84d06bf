"""Reproduction metrics (stated conventions: time-aligned RMSE, arc-length skipping)."""

from __future__ import annotations

import numpy as np


def rmse(X: np.ndarray, reference: np.ndarray) -> float:
    """Time-aligned root-mean-square distance between two (N, D) trajectories of equal length."""
    if X.shape != reference.shape:
        raise ValueError(f"trajectories must have the same shape, got {X.shape} and {reference.shape}")
    return float(np.sqrt(np.mean(np.sum((X - reference) ** 2, axis=1))))


def arc_length(path: np.ndarray) -> np.ndarray:
    """Cumulative arc length (N,) of a polyline (N, D), starting at 0."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])


def densify(path: np.ndarray, spacing: float) -> np.ndarray:
    """The polyline resampled at (about) equal arc-length spacing."""
    s = arc_length(path)
    n = max(2, int(np.ceil(s[-1] / spacing)) + 1)
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s, path[:, d]) for d in range(path.shape[1])])


def distance_to_path(X: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance of every point of X (N, D) to the nearest point of a dense polyline."""
    return np.min(np.linalg.norm(X[:, None, :] - path[None, :, :], axis=2), axis=1)


def skipped_fraction(X_after: np.ndarray, path: np.ndarray, start_point: np.ndarray, tolerance: float) -> float:
    """Fraction of the demonstrated path's arc length, from the point nearest ``start_point`` to its
    end, that no point of ``X_after`` comes within ``tolerance`` of (the part the motion skipped)."""
    dense = densify(path, tolerance / 10.0)
    s = arc_length(dense)
    begin = int(np.argmin(np.linalg.norm(dense - start_point, axis=1)))
    rest = dense[begin:]
    if len(rest) < 2 or s[-1] - s[begin] <= 0:
        return 0.0
    near = distance_to_path(rest, X_after) <= tolerance
    seg = np.diff(s[begin:])
    missed = ~(near[:-1] & near[1:])
    return float(seg[missed].sum() / (s[-1] - s[begin]))
