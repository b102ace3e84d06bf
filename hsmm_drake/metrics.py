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


def resample_path(X: np.ndarray, n: int) -> np.ndarray:
    """X (N, D) linearly resampled to n points, uniformly in time (its index)."""
    X = np.asarray(X, dtype=float)
    old = np.linspace(0.0, 1.0, len(X))
    new = np.linspace(0.0, 1.0, n)
    return np.column_stack([np.interp(new, old, X[:, d]) for d in range(X.shape[1])])


def resampled_rmse(X: np.ndarray, reference: np.ndarray, n: int = 1000) -> float:
    """Time-aligned RMSE after resampling both trajectories to n points (the LASA convention)."""
    return rmse(resample_path(X, n), resample_path(reference, n))


def swept_error_area(X: np.ndarray, reference: np.ndarray, n: int = 1000) -> float:
    """SEA: the summed areas of the quadrilaterals (r_t, r_t+1, x_t+1, x_t) of two 2-D trajectories
    resampled to n points (shoelace formula; Khansari-Zadeh and Billard's CLF-DM, RAS 2014)."""
    P, Q = resample_path(X, n), resample_path(reference, n)
    if P.shape[1] != 2:
        raise ValueError(f"the swept error area is defined for 2-D trajectories, got D={P.shape[1]}")
    a, b, c, d = Q[:-1], Q[1:], P[1:], P[:-1]
    twice = ((a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]) + (b[:, 0] * c[:, 1] - c[:, 0] * b[:, 1])
             + (c[:, 0] * d[:, 1] - d[:, 0] * c[:, 1]) + (d[:, 0] * a[:, 1] - a[:, 0] * d[:, 1]))
    return float(np.sum(np.abs(twice)) / 2.0)


def _dtw_loops(P, Q):
    n, m = len(P), len(Q)
    prev = np.full(m + 1, np.inf)
    prev[0] = 0.0
    cur = np.empty(m + 1)
    for i in range(1, n + 1):
        cur[0] = np.inf
        for j in range(1, m + 1):
            cost = 0.0
            for k in range(P.shape[1]):
                cost += (P[i - 1, k] - Q[j - 1, k]) ** 2
            best = prev[j - 1]
            if prev[j] < best:
                best = prev[j]
            if cur[j - 1] < best:
                best = cur[j - 1]
            cur[j] = np.sqrt(cost) + best
        prev, cur = cur, prev
    return prev[m]


try:
    from ._kernels import HAVE_NUMBA
    if HAVE_NUMBA:
        from numba import njit
        _dtw_loops = njit(cache=True)(_dtw_loops)
except ImportError:  # pragma: no cover
    pass


def dtw_distance(X: np.ndarray, reference: np.ndarray, n: int = 250) -> float:
    """DTWD: the dynamic-time-warping distance (sum of matched Euclidean distances) between two
    trajectories resampled to n points: D(i, j) = |p_i - q_j| + min(D(i-1, j), D(i, j-1), D(i-1, j-1))."""
    return float(_dtw_loops(resample_path(X, n), resample_path(reference, n)))


def path_progress(X: np.ndarray, path: np.ndarray, spacing: float | None = None) -> np.ndarray:
    """(N,) arc length along ``path`` reached by each point of X: the running maximum of the arc
    length of X's nearest point on the (densified) path, so a shortcut counts as progress and a
    return does not undo it."""
    from scipy.spatial import cKDTree

    path = np.asarray(path, dtype=float)
    s_path = arc_length(path)
    dense = densify(path, spacing or max(s_path[-1], 1e-12) / 2000.0)
    s = arc_length(dense)
    # The nearest dense point by a k-d tree: the same points as a brute-force argmin (checked on
    # random paths), 20x faster at 200 x 2000 points; the perturbation study calls this per run.
    _, nearest = cKDTree(dense).query(np.asarray(X, dtype=float))
    return np.maximum.accumulate(s[nearest])


def timing_lag(X_perturbed: np.ndarray, X_normal: np.ndarray, path: np.ndarray, hold: tuple[int, int]) -> float:
    """How far the perturbed reproduction is behind the unperturbed one after a hold, as a fraction
    of the hold: over the hold's length of steps after its release, the mean of n - t(n), t(n) the
    step at which the unperturbed run had made the progress the perturbed one has at step n.
    1: delayed by the whole hold (the GMM resumes); 0: on time (caught up); < 0: ahead."""
    first, last = (int(v) for v in hold)
    length = last - first + 1
    s_normal = path_progress(X_normal, path)
    s_perturbed = path_progress(X_perturbed, path)
    n = np.arange(last, min(last + length, len(X_perturbed)))
    if len(n) == 0:
        raise ValueError("the perturbed reproduction ends before the hold is released")
    t = np.interp(s_perturbed[n - 1], s_normal, np.arange(1, len(X_normal) + 1))
    return float(np.mean(n - t) / length)
