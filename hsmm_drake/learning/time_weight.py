"""How much a task cares about time versus space, learned from demonstrations (the paper's future work).

The teacher, during some demonstrations, is held for a while and then shows how the task should
recover: catch up on its timing (a melody) or resume where it stopped (a train on its track).
:func:`estimate_time_weight` picks the time-space knob ``lam``
(:class:`~hsmm_drake.weighting.TimeSpaceWeighting`), or one value per state, under which the
skill's own reproduction with the same holds best matches those demonstrations.

Why least squares on the reproduced path: the knob changes what the skill *does* after a hold,
not a probability the HSMM assigns to a demonstration (the HSMM has no model of a person holding
the arm), so the quantity to compare is the reproduction. With the residuals modelled as
Gaussian, the least-squares estimate is the maximum-likelihood one; its uncertainty is the
curvature of the sum of squares (Laplace), with the residual variance taken from the fit and the
number of independent residuals reduced by their autocorrelation time (neighbouring samples of a
path error are not independent), and a profile interval: the values whose sum of squares is
within the 95 % chi-square level of the best.

:func:`time_weight_prior` is a cheaper guess from unperturbed demonstrations alone (how consistent
their timing is against how consistent their path is); the paper's conclusion says why such a
guess is weak: noise-free or scaffolded demonstrations carry no information about how a task
should recover. Its docstring says how far to trust it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize_scalar

__all__ = ["TimeWeightEstimate", "detect_holds", "estimate_time_weight", "time_weight_prior"]

_CHI2_95 = 3.841458820694124


@dataclass
class TimeWeightEstimate:
    """The estimate and what it rests on.

    Attributes:
        time: the knob value, a float, or (K,) with ``per_state``.
        stderr: its standard error (same shape; Laplace approximation).
        interval: (low, high) profile interval at 95 % (for a single value; per state: (K, 2)).
        sse: the sum of squared reproduction errors at the estimate.
        holds: the hold intervals used, one list per demonstration (1-based steps, inclusive).
        profile: (grid, sse) of the single-value search.
        n_effective: independent residuals assumed (after the autocorrelation correction).
    """

    time: float | np.ndarray
    stderr: float | np.ndarray
    interval: tuple | np.ndarray
    sse: float
    holds: list
    profile: tuple = field(repr=False, default=None)
    n_effective: float = 0.0


def detect_holds(demo, speed_fraction: float = 0.2, min_steps: int | None = None,
                 smoothing: int | None = None) -> list[tuple[int, int]]:
    """Pauses in a demonstration: maximal runs of steps slower than ``speed_fraction`` of its
    median speed, at least ``min_steps`` long (default: 3 % of its length, and >= 5), that
    neither start at its first sample nor reach its last (the rest before and after the task).
    The speed is that of the positions averaged over ``smoothing`` samples (default: 2 % of the
    length, >= 3), so sensor noise larger than one step's motion does not hide a pause.

    Returns 1-based step intervals (first, last), inclusive, in the convention of
    :meth:`hsmm_drake.skill.Skill.rollout`: during step n the point moves from x_n to x_{n+1}.
    """
    X = np.asarray(demo, dtype=float)
    if X.ndim != 2 or len(X) < 3:
        raise ValueError(f"a demonstration must have shape (N >= 3, D), got {X.shape}")
    if not 0 < speed_fraction < 1:
        raise ValueError(f"speed_fraction must be in (0, 1), got {speed_fraction!r}")
    width = max(3, int(0.02 * len(X))) if smoothing is None else max(1, int(smoothing))
    kernel = np.ones(width) / width
    padded = np.pad(X, ((width // 2, width - 1 - width // 2), (0, 0)), mode="edge")
    smooth = np.column_stack([np.convolve(padded[:, j], kernel, mode="valid") for j in range(X.shape[1])])
    steps = np.linalg.norm(np.diff(smooth, axis=0), axis=1)   # steps[n - 1]: the move of step n
    if not np.any(steps > 0):
        return []
    slow = steps < speed_fraction * np.median(steps)
    min_steps = max(5, int(0.03 * len(X))) if min_steps is None else int(min_steps)
    holds, n = [], 0
    while n < len(slow):
        if not slow[n]:
            n += 1
            continue
        m = n
        while m < len(slow) and slow[m]:
            m += 1
        if m - n >= min_steps and n > 0 and m < len(slow):
            holds.append(_refine_hold(X, n, m))
        n = m
    return holds


def _refine_hold(X, n, m) -> tuple[int, int]:
    """Exact ends of a pause found on smoothed positions (samples n..m, 0-based): extend or trim it
    to the raw samples that stay near its median position (within 3 x their median spread plus a
    tenth of the typical step)."""
    centre = np.median(X[n:m + 1], axis=0)
    spread = np.linalg.norm(X[n:m + 1] - centre, axis=1)
    step = np.median(np.linalg.norm(np.diff(X, axis=0), axis=1))
    radius = 3.0 * np.median(spread) + 0.1 * step
    near = np.linalg.norm(X - centre, axis=1) <= radius
    mid = (n + m) // 2
    first = last = mid
    while first > 1 and near[first - 1]:
        first -= 1
    while last < len(X) - 2 and near[last + 1]:
        last += 1
    # samples first..last (0-based) sit at the hold: steps first+1 .. last (1-based) do not move
    return first + 1, max(first + 1, last)


def estimate_time_weight(skill, demos, holds=None, per_state: bool = False, grid: int = 21,
                         sweeps: int = 2) -> TimeWeightEstimate:
    """The knob value under which ``skill`` reproduces held demonstrations best.

    Args:
        skill: a :class:`~hsmm_drake.skill.Skill` (learned from unperturbed demonstrations).
        demos: list of (N_m, D) demonstrations with holds, sampled at ``skill.dt``.
        holds: one list of (first, last) step intervals per demonstration; None: detected
            (:func:`detect_holds`). A demonstration without a hold says nothing and is refused.
        per_state: estimate one value per state: the best of three starts (the single value,
            each held demonstration's own value given to the state its hold begins in, and the
            best profile of 0s and 1s), refined by coordinate descent. Only states that some
            hold probes are identified: the others come back with a profile interval of
            (about) [0, 1] and an infinite or large standard error.
        grid: points of the first search over [0, 1].
        sweeps: coordinate-descent passes over the states (per_state).

    Returns:
        A :class:`TimeWeightEstimate`.
    """
    demos = [np.asarray(x, dtype=float) for x in demos]
    if not demos:
        raise ValueError("no demonstrations given")
    D = skill.systems.n_dims
    for m, x in enumerate(demos):
        if x.ndim != 2 or x.shape[1] != D or len(x) < 3 or not np.all(np.isfinite(x)):
            raise ValueError(f"demonstration {m} must be a finite (N >= 3, {D}) array, got shape {x.shape}")
    if holds is None:
        holds = [detect_holds(x) for x in demos]
    if len(holds) != len(demos):
        raise ValueError(f"holds must list one entry per demonstration ({len(demos)}), got {len(holds)}")
    holds = [[(int(a), int(b)) for a, b in h] for h in holds]
    empty = [m for m, h in enumerate(holds) if not h]
    if empty:
        raise ValueError(f"demonstrations {empty} have no hold: they say nothing about the recovery")
    if not (isinstance(grid, int) and grid >= 3):
        raise ValueError(f"grid must be an integer >= 3, got {grid!r}")
    K = skill.n_states

    def residuals(lam):
        out = []
        for x, h in zip(demos, holds):
            X, _ = skill.rollout(skill.weighting("timespace", time=lam), x[0], len(x), hold=h)
            out.append(X - x)
        return out

    def sse(lam):
        return float(sum(np.sum(r ** 2) for r in residuals(lam)))

    lams = np.linspace(0.0, 1.0, grid)
    curve = np.array([sse(v) for v in lams])
    best = _refine(sse, lams, curve)
    n_eff = _effective_samples(residuals(best))
    if not per_state:
        value, err = best, _laplace_stderr(sse, best, n_eff)
        low, high = _profile_interval(lams, curve, sse(best), n_eff, best)
        return TimeWeightEstimate(float(value), float(err), (low, high), sse(best), holds, (lams, curve), n_eff)
    starts = [np.full(K, best), _local_profile(skill, demos, holds, best), _best_corner_profile(sse, K)]
    lam = _coordinate_descent(sse, min(starts, key=sse), sweeps)
    total = sse(lam)
    n_eff = _effective_samples(residuals(lam))
    errors = np.empty(K)
    intervals = np.empty((K, 2))
    for i in range(K):
        def along(v, i=i):
            trial = lam.copy()
            trial[i] = v
            return sse(trial)
        errors[i] = _laplace_stderr(along, lam[i], n_eff)
        coarse = np.linspace(0.0, 1.0, 11)
        intervals[i] = _profile_interval(coarse, np.array([along(v) for v in coarse]), total, n_eff, lam[i])
    return TimeWeightEstimate(lam, errors, intervals, total, holds, (lams, curve), n_eff)


def _coordinate_descent(sse, lam, sweeps):
    lam = np.array(lam, dtype=float)
    coarse = np.linspace(0.0, 1.0, 11)
    for _ in range(sweeps):
        for i in range(len(lam)):
            def along(v, i=i):
                trial = lam.copy()
                trial[i] = v
                return sse(trial)
            lam[i] = _refine(along, coarse, np.array([along(v) for v in coarse]))
    return lam


def _best_corner_profile(sse, K, max_states: int = 8):
    """The best profile of 0s and 1s (each state space- or time-driven): an exhaustive search for
    K <= max_states (2^K reproductions of every demonstration), else a greedy one state at a time."""
    if K <= max_states:
        profiles = ((np.arange(2 ** K)[:, None] >> np.arange(K)[None, :]) & 1).astype(float)
        return min(profiles, key=sse)
    lam = np.zeros(K)
    for i in range(K):
        flipped = lam.copy()
        flipped[i] = 1.0
        if sse(flipped) < sse(lam):
            lam = flipped
    return lam


def _local_profile(skill, demos, holds, default):
    """A per-state start: each held demonstration's own single-value estimate, given to the state
    the position is in when its hold begins; states no hold begins in take their nearest such
    state's value (in state order), or ``default``."""
    K = skill.n_states
    gmm = skill.weighting("gmm")
    sums, counts = np.zeros(K), np.zeros(K)
    coarse = np.linspace(0.0, 1.0, 11)
    for x, h in zip(demos, holds):
        def sse_one(lam):
            X, _ = skill.rollout(skill.weighting("timespace", time=lam), x[0], len(x), hold=h)
            return float(np.sum((X - x) ** 2))
        value = _refine(sse_one, coarse, np.array([sse_one(v) for v in coarse]))
        for first, _ in h:
            state = int(np.argmax(gmm.advance(gmm.initial_state(), x[first - 1])[1]))
            sums[state] += value
            counts[state] += 1
    known = np.flatnonzero(counts)
    if len(known) == 0:
        return np.full(K, default)
    values = sums[known] / counts[known]
    return np.array([values[np.argmin(np.abs(known - i))] for i in range(K)])


def _refine(f, xs, values) -> float:
    """Minimise f on [0, 1] near the best grid point (bounded Brent between its neighbours)."""
    i = int(np.argmin(values))
    lo, hi = xs[max(i - 1, 0)], xs[min(i + 1, len(xs) - 1)]
    result = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 2e-3})
    return float(result.x) if result.fun <= values[i] else float(xs[i])


def _effective_samples(residuals) -> float:
    """Residual count divided by the integrated autocorrelation time (per demonstration, per axis)."""
    total = 0.0
    for r in residuals:
        for column in np.atleast_2d(r).T:
            c = column - column.mean()
            var = c @ c
            if var <= 0:
                total += 1.0
                continue
            ac = np.correlate(c, c, mode="full")[len(c) - 1:] / var
            cut = np.flatnonzero(ac < 0.05)
            tau = 1.0 + 2.0 * ac[1:cut[0] if len(cut) else len(ac)].sum()
            total += len(c) / max(tau, 1.0)
    return max(total, 1.0)


def _laplace_stderr(f, x, n_eff, h=0.02) -> float:
    """sqrt(2 sigma^2 / f''(x)) with sigma^2 = f(x) / n_eff (f a sum of squares); inf if flat."""
    a, b = max(0.0, x - h), min(1.0, x + h)
    mid = 0.5 * (a + b)
    fa, fm, fb = f(a), f(mid), f(b)
    curvature = (fa - 2 * fm + fb) / ((b - a) / 2) ** 2
    sigma2 = f(x) / n_eff
    return math.sqrt(2 * sigma2 / curvature) if curvature > 0 else math.inf


def _profile_interval(xs, values, best, n_eff, estimate) -> tuple[float, float]:
    """Where the sum of squares stays within the 95 % chi-square level of the best: from the
    estimate outwards to the first grid crossing of the level on each side (linear between grid
    points), or to the end of [0, 1]."""
    level = best * (1.0 + _CHI2_95 / n_eff)
    xs, values = np.append(xs, estimate), np.append(values, best)
    order = np.argsort(xs)
    xs, values = xs[order], values[order]
    i = int(np.flatnonzero(xs == estimate)[0])

    def edge(step):
        j = i
        while 0 <= j + step < len(xs) and values[j + step] <= level:
            j += step
        if not 0 <= j + step < len(xs):
            return float(xs[j])
        a, b = values[j], values[j + step]
        frac = (level - a) / (b - a) if b != a else 0.0
        return float(xs[j] + frac * (xs[j + step] - xs[j]))

    return edge(-1), edge(+1)


def time_weight_prior(demos, n_points: int = 50) -> dict:
    """A guess of the knob from unperturbed demonstrations: timing consistency against spatial.

    Spatial spread: the demonstrations resampled by arc length (their shape, whatever their
    timing) differ from their mean by this fraction of the path length, on average. Timing
    spread: the instants at which they reach the same fractions of their length differ by this
    fraction of the mean duration (their timing, whatever their shape). The prior is
    ``spatial / (spatial + timing)``: a task whose demonstrations agree on *when* more than on
    *where* is guessed time-driven.

    How far to trust it: not much. It reads only how the teacher varied, which reflects the
    teacher's habits as much as the task: a careful teacher of a time-critical task who also keeps
    a precise path gives a middle value, and nothing in unperturbed demonstrations says how the
    task should recover from a perturbation (the paper's conclusion). Use it as a default when no
    held demonstration exists, and prefer :func:`estimate_time_weight` when one does.
    """
    demos = [np.asarray(x, dtype=float) for x in demos]
    if len(demos) < 2:
        raise ValueError("the prior compares demonstrations: it needs at least two")
    from ..metrics import arc_length

    fractions = np.linspace(0.0, 1.0, n_points)
    shapes, instants, lengths, durations = [], [], [], []
    for x in demos:
        s = arc_length(x)
        if s[-1] <= 0:
            raise ValueError("a demonstration does not move")
        u = s / s[-1]
        shapes.append(np.column_stack([np.interp(fractions, u, x[:, d]) for d in range(x.shape[1])]))
        instants.append(np.interp(fractions, u, np.arange(len(x), dtype=float)))
        lengths.append(s[-1])
        durations.append(len(x) - 1.0)
    shapes, instants = np.array(shapes), np.array(instants)
    spatial = float(np.mean(np.linalg.norm(shapes - shapes.mean(axis=0), axis=2)) / np.mean(lengths))
    timing = float(np.mean(instants.std(axis=0)) / np.mean(durations))
    total = spatial + timing
    return {"time": spatial / total if total > 0 else 0.5, "spatial_spread": spatial, "timing_spread": timing}
