"""One-stroke capital letters drawn as a person would, a validation set (the velocity spread's
default was chosen on the first sixteen with the LASA shapes; nothing else was tuned on them).

Unlike :mod:`hsmm_drake.shapes` (straight strokes from rest to rest), the pen does not stop at
every corner: it slows down to about a quarter of its speed there and only comes to rest where
the stroke turns right back on itself (a retraced bar) and at the ends. Corners are rounded a
little (Chaikin's corner cutting), the control points move by about 2 % of the span, the size
by 3 % and the timing of the whole letter and of each corner varies. 10 demonstrations of 200
samples, dt = 0.01 s, in mm within about +-10: the format of the handwriting the issue names.

    python tests/benchmarks/bench_lasa.py --shapes letters
"""

from __future__ import annotations

import numpy as np

# control points on a 2 x 3 grid (x in -1..1, y in -1.5..1.5), in drawing order
LETTERS = {
    "A": [(-1, -1.5), (0, 1.5), (1, -1.5), (0.67, -0.5), (-0.67, -0.5)],
    "E": [(1, 1.5), (-1, 1.5), (-1, 0), (0.6, 0), (-1, 0), (-1, -1.5), (1, -1.5)],
    "F": [(1, 1.5), (-1, 1.5), (-1, 0), (0.6, 0), (-1, 0), (-1, -1.5)],
    "H": [(-1, 1.5), (-1, -1.5), (-1, 0), (1, 0), (1, 1.5), (1, -1.5)],
    "K": [(-1, -1.5), (-1, 1.5), (-1, -0.2), (1, 1.5), (-0.5, 0.25), (1, -1.5)],
    "M": [(-1, -1.5), (-1, 1.5), (0, -0.5), (1, 1.5), (1, -1.5)],
    "N": [(-1, -1.5), (-1, 1.5), (1, -1.5), (1, 1.5)],
    "T": [(-1, 1.5), (1, 1.5), (0, 1.5), (0, -1.5)],
    "V": [(-1, 1.5), (0, -1.5), (1, 1.5)],
    "W": [(-1, 1.5), (-0.5, -1.5), (0, 0.5), (0.5, -1.5), (1, 1.5)],
    "Y": [(-1, 1.5), (0, 0), (1, 1.5), (0, 0), (0, -1.5)],
    "Z": [(-1, 1.5), (1, 1.5), (-1, -1.5), (1, -1.5)],
}
CURVES = ("O", "C", "S", "U")
LATER = {
    "L": [(-1, 1.5), (-1, -1.5), (1, -1.5)],
    "P": [(-1, -1.5), (-1, 1.5), (0.6, 1.5), (1, 1.0), (1, 0.5), (0.6, 0), (-1, 0)],
    "R": [(-1, -1.5), (-1, 1.5), (0.6, 1.5), (1, 1.0), (1, 0.5), (0.6, 0), (-1, 0), (1, -1.5)],
    "D": [(-1, -1.5), (-1, 1.5), (0.3, 1.5), (1, 0.7), (1, -0.7), (0.3, -1.5), (-0.9, -1.5)],
    "B": [(-1, -1.5), (-1, 1.5), (0.5, 1.5), (0.9, 1.1), (0.5, 0), (-1, 0), (0.6, 0), (1, -0.5), (0.6, -1.5),
          (-0.9, -1.5)],
    "G": [(1, 1), (0, 1.5), (-1, 0.8), (-1, -0.8), (0, -1.5), (1, -0.8), (1, 0), (0, 0)],
    "J": [(1, 1.5), (1, -1), (0.3, -1.5), (-0.5, -1.5), (-1, -0.8)],
    "X": [(-1, 1.5), (1, -1.5), (0, 0), (1, 1.5), (-1, -1.5)],
}
"""Letters added after the first sixteen (they come last, so those keep their draws): D and B end
close to where they start (a closed shape), X crosses itself and turns back."""
NAMES = tuple(LETTERS) + CURVES + tuple(LATER)
LETTERS.update(LATER)


def _curve_points(name: str, rng) -> np.ndarray:
    s = np.linspace(0.0, 1.0, 60)
    if name == "O":                  # from the top, anticlockwise, ending a little short
        a = 2 * np.pi * (0.95 + 0.02 * rng.uniform(-1, 1)) * s
        return np.column_stack([-np.sin(a), 1.5 * np.cos(a)])
    if name == "C":
        a = np.pi * (0.3 + 1.4 * s)
        return np.column_stack([np.cos(a), 1.5 * np.sin(a)])
    if name == "U":
        a = np.pi * s
        y = np.where(s < 0.25, 1.5 - 8 * s, -0.5 - np.sin(a) * 1.0)
        return np.column_stack([-np.cos(a), np.minimum(y, 1.5)])
    a = 2.2 * np.pi * s                               # "S": two opposite arcs
    return np.column_stack([0.9 * np.sin(a) * (1 - 2 * s) * -1, 1.5 - 3 * s])


def _chaikin(points: np.ndarray, rounds: int = 2) -> np.ndarray:
    """Cut the corners (the ends stay)."""
    for _ in range(rounds):
        q = 0.75 * points[:-1] + 0.25 * points[1:]
        r = 0.25 * points[:-1] + 0.75 * points[1:]
        inner = np.empty((2 * len(q), 2))
        inner[0::2], inner[1::2] = q, r
        points = np.vstack([points[:1], inner[1:-1], points[-1:]])
    return points


def _timed(path: np.ndarray, corners: np.ndarray, reversals: np.ndarray, n: int, rng) -> np.ndarray:
    """Samples along ``path`` (dense polyline) at the times a pen would pass: a rest-to-rest
    profile over the whole letter, slowed near corners and stopped at reversals."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    fine = np.linspace(0.0, s[-1], 20 * n)            # fine enough for the slow ends
    path = np.column_stack([np.interp(fine, s, path[:, k]) for k in range(2)])
    s, total = fine, s[-1]
    width = 0.08 * total
    speed = np.ones_like(s)
    for c, rev in zip(corners, reversals):
        near = np.minimum(1.0, np.abs(s - c) / width)
        if rev:                      # comes to rest and turns back: s - c ~ t^3, a finite time
            speed = np.minimum(speed, near ** (2 / 3))
        else:
            low = 0.25 * (1 + 0.2 * rng.uniform(-1, 1))
            speed = np.minimum(speed, low + (1 - low) * near ** 1.5)
    u = s / total
    speed = speed * np.clip(u * (1 - u), 0, None) ** (2 / 3) + 1e-6   # from rest to rest (s ~ t^3 at the ends)
    warp = 1.0 + 0.15 * rng.uniform(-1, 1)
    speed = speed * (1 + (warp - 1) * (u - 0.5))                         # faster early or late
    time = np.concatenate([[0.0], np.cumsum(np.diff(s) / (0.5 * (speed[1:] + speed[:-1])))])
    t = np.linspace(0.0, time[-1], n)
    return np.column_stack([np.interp(t, time, path[:, k]) for k in range(2)])


def make_letter(name: str, n_demos: int = 10, n_samples: int = 200, seed: int = 0, dt: float = 0.01):
    """The demonstrations of a letter: (list of (n_samples, 2) arrays in mm, dt)."""
    if name not in NAMES:
        raise ValueError(f"unknown letter {name!r}; valid: {', '.join(NAMES)}")
    rng = np.random.default_rng(seed * 1000 + NAMES.index(name))
    demos = []
    for _ in range(n_demos):
        size = 6.0 * (1.0 + 0.03 * rng.uniform(-1, 1))
        if name in LETTERS:
            control = np.array(LETTERS[name], dtype=float) + 0.08 * rng.standard_normal((len(LETTERS[name]), 2))
            dense = [control[:1]]
            for a, b in zip(control[:-1], control[1:]):
                dense.append(a + np.linspace(0, 1, 41)[1:, None] * (b - a))
            dense = np.vstack(dense)
            knots = np.arange(1, len(control) - 1) * 40
            d = np.diff(control, axis=0)
            cos = np.sum(d[:-1] * d[1:], axis=1) / (np.linalg.norm(d[:-1], axis=1) * np.linalg.norm(d[1:], axis=1))
            reversals = cos < -0.95
            smooth = _chaikin(dense[::4])
            arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
            corners = arc[knots] * (np.sum(np.linalg.norm(np.diff(smooth, axis=0), axis=1)) / arc[-1])
            path = smooth
        else:
            path = _curve_points(name, rng) + 0.03 * rng.standard_normal((1, 2))
            corners, reversals = np.zeros(0), np.zeros(0, dtype=bool)
        demos.append(size * _timed(path, corners, reversals, n_samples, rng))
    return demos, dt
