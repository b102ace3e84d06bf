"""The per-run metrics of a study (:class:`~hsmm_drake.study.results.RunMetrics`), from a perturbed
and the unperturbed reproduction sampled at the same steps.

Conventions (the rest of hsmm_drake.metrics'): the unperturbed run is the reference for timing
and skipping (what the perturbation changed, not the weighting's own inaccuracy); the
demonstrated path (the mean demonstration) is the reference for the path error; lengths are
divided by the span so that shapes of different sizes aggregate.
"""

from __future__ import annotations

import numpy as np

from ..metrics import densify, skipped_fraction, timing_lag
from .results import RunMetrics


def distances_to(X: np.ndarray, dense_path: np.ndarray) -> np.ndarray:
    """Distance of every point of X to the nearest point of a dense polyline
    (:func:`hsmm_drake.metrics.distance_to_path` by a k-d tree: the same to rounding, and faster)."""
    from scipy.spatial import cKDTree

    return cKDTree(dense_path).query(np.asarray(X, dtype=float))[0]


def arrival_step(X: np.ndarray, goal: np.ndarray, tolerance: float) -> int | None:
    """The first index from which every point of X stays within ``tolerance`` of the goal."""
    far = np.linalg.norm(X - goal, axis=1) > tolerance
    if far[-1]:
        return None
    outside = np.flatnonzero(far)
    return 0 if len(outside) == 0 else int(outside[-1]) + 1


def travelled_mean(distances: np.ndarray, X: np.ndarray) -> float:
    """Mean of ``distances`` along X per unit of distance travelled (rest and holds weigh nothing)."""
    steps = np.linalg.norm(np.diff(X, axis=0), axis=1)
    if len(steps) == 0 or steps.sum() <= 0:
        return float(distances[0])
    return float(np.sum(0.5 * (distances[1:] + distances[:-1]) * steps) / steps.sum())


def run_metrics(Xp: np.ndarray, Xn: np.ndarray, path: np.ndarray, *, span: float, goal: np.ndarray, dt: float,
                window: tuple[int, int] | None, skip_tolerance: float, arrive_tolerance: float,
                lag_window: float = 0.0, onset_s: float = np.nan, duration_s: float = np.nan, movement_s: float = np.nan) -> RunMetrics:
    """Metrics of the perturbed run Xp against the unperturbed Xn (both (N, D), step dt).

    Args:
        path: the demonstrated path (M, D).
        window: (first, last) 1-based steps the perturbation spans; None without one.
        skip_tolerance, arrive_tolerance: fractions of the span.
        lag_window: the lag is averaged over at least this fraction of the movement after the
            perturbation's end (a push of a few steps needs longer than its own duration to
            show whether the run caught up); over the perturbation's duration if that is longer.
    """
    if Xp.shape != Xn.shape:
        raise ValueError(f"perturbed and unperturbed runs differ in shape: {Xp.shape} and {Xn.shape}")
    if window is not None and window[1] + 1 > len(Xp):
        raise ValueError(f"the run ({len(Xp)} steps) ends before the perturbation (steps {window[0]}-{window[1]}) "
                         f"is over; lengthen settings.horizon")
    out = RunMetrics(onset_s=onset_s, duration_s=duration_s, movement_s=movement_s, span=span)
    first = 1 if window is None else window[0]
    dense = densify(np.asarray(path, float), span / 200.0)
    after = slice(first - 1, None)
    dp = distances_to(Xp[after], dense)
    out.path_error = travelled_mean(dp, Xp[after]) / span
    out.path_error_normal = travelled_mean(distances_to(Xn[after], dense), Xn[after]) / span
    out.path_error_max = float(dp.max()) / span
    out.end_error = float(np.linalg.norm(Xp[-1] - goal)) / span
    tol = arrive_tolerance * span
    n_p, n_n = arrival_step(Xp, goal, tol), arrival_step(Xn, goal, tol)
    out.arrived = n_p is not None
    out.arrival_time = np.nan if n_p is None else n_p * dt
    out.arrival_time_normal = np.nan if n_n is None else n_n * dt
    out.arrival_delay = out.arrival_time - out.arrival_time_normal
    if window is not None:
        first, last = window
        count = last - first + 1
        steps = max(count, int(np.ceil(lag_window * movement_s / dt))) if np.isfinite(movement_s) else count
        # metrics.timing_lag averages n - t(n) over as many steps after the release as its
        # interval lasts and divides by that length: give it an interval of the window's length
        # ending at the release (for a hold longer than the window, the hold itself).
        out.lag_s = timing_lag(Xp, Xn, Xn, (last - steps + 1, last)) * steps * dt
        out.lag = out.lag_s / (count * dt)
        out.lag_movement = out.lag_s / movement_s
        out.skipped_fraction = skipped_fraction(Xp[last:], Xn, Xp[first - 1], skip_tolerance * span)
    return out
