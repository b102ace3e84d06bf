"""Handwriting-like test shapes, one per way a skill can fail to reproduce what it is shown.

Each shape is drawn ``n_demos`` times as a person would: every demonstration starts and ends at
rest, the timing of its strokes varies (each stroke's duration by about +-12 %), and its control
points and size vary a little (about 2 % of the span). The samples are ``dt`` apart (0.01 s:
200 samples are 2 s, like the pbdlib letters), in mm, within about +-10.

``"stem"``
    A retraced stroke: up a vertical stem, back down the same line, then off to the right (the
    one-stroke K, H, T, F, E, X). Positions alone cannot tell the two passes apart.
``"loop"``
    A closed shape: a circle from its top, ending a few degrees short of where it started (the O).
    The start is next to the goal.
``"crossing"``
    A path that crosses itself: down from the left, a loop at the bottom, up to the right
    (a cursive l, an alpha).
``"hook"``
    A J: a long stroke down that hooks back up at its end, with a fast change of direction.
"""

from __future__ import annotations

import numpy as np

SHAPES = ("stem", "loop", "crossing", "hook")
"""Names of the test shapes."""


def _minimum_jerk(n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def _strokes(points: np.ndarray, fractions: np.ndarray, n: int) -> np.ndarray:
    """Straight strokes between successive points, each from rest to rest (minimum jerk)."""
    counts = np.maximum(2, np.round(fractions / fractions.sum() * (n - 1)).astype(int))
    counts[-1] = n - 1 - counts[:-1].sum()
    out = [points[:1]]
    for a, b, m in zip(points[:-1], points[1:], counts):
        s = _minimum_jerk(m + 1)[1:, None]
        out.append(a + s * (b - a))
    return np.vstack(out)


def _curve(f, n: int, rng) -> np.ndarray:
    """A parametric curve f(s), s in [0, 1], traversed from rest to rest with a warped timing."""
    s = _minimum_jerk(n)
    warp = 1.0 + 0.12 * rng.uniform(-1, 1)
    s = s ** warp                                       # faster early or late, ends unchanged
    return f(s)


def make_shape(name: str, n_demos: int = 10, n_samples: int = 200, seed: int = 0, dt: float = 0.01):
    """The demonstrations of a test shape: (list of (n_samples, 2) arrays, dt).

    Raises:
        ValueError: for an unknown name or fewer than 1 demonstration or 10 samples.
    """
    if name not in SHAPES:
        raise ValueError(f"unknown test shape {name!r}; valid: {', '.join(SHAPES)}")
    if isinstance(n_demos, bool) or not isinstance(n_demos, (int, np.integer)) or n_demos < 1:
        raise ValueError(f"n_demos must be an integer >= 1, got {n_demos!r}")
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 10:
        raise ValueError(f"n_samples must be an integer >= 10, got {n_samples!r}")
    rng = np.random.default_rng(seed)
    demos = []
    for _ in range(n_demos):
        size = 1.0 + 0.03 * rng.uniform(-1, 1)
        jitter = lambda k: 0.4 * rng.standard_normal((k, 2))  # noqa: E731 - about 2 % of the span
        if name == "stem":
            points = np.array([[-2.0, -10.0], [-2.0, 9.0], [-2.0, -6.0], [8.0, -9.0]]) + jitter(4)
            points[2, 0] = points[1, 0] + 0.3 * rng.uniform(-1, 1)      # down the same line
            path = _strokes(points, np.array([1.0, 0.9, 0.7]) * (1 + 0.12 * rng.uniform(-1, 1, 3)), n_samples)
        elif name == "loop":
            squash = 1.0 + 0.05 * rng.uniform(-1, 1)
            turn = 2 * np.pi * (0.96 + 0.01 * rng.uniform(-1, 1))
            path = _curve(lambda s: np.column_stack([-9.0 * np.sin(turn * s), 9.0 * squash * np.cos(turn * s)]),
                          n_samples, rng)
        elif name == "crossing":
            depth = 2.0 + 0.1 * rng.uniform(-1, 1)
            path = _curve(lambda s: 4.5 * np.column_stack([(u := -2.5 + 5.0 * s) - depth * np.sin(u),
                                                           -depth * np.cos(u)]), n_samples, rng)
        else:  # hook
            points = np.array([[4.0, 10.0], [4.0, -4.0], [0.0, -10.0], [-6.0, -5.0]]) + jitter(4)
            from scipy.interpolate import CubicSpline

            spline = CubicSpline(np.linspace(0, 1, 4), points, bc_type="natural")
            path = _curve(spline, n_samples, rng)
        demos.append(size * path)
    return demos, float(dt)
