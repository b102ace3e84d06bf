"""One step of the time-space knob (compiled when numba is there): the spatial expert's weights
``hs`` (the softmax of the position's log-densities, as the GMM weighting computes them), the
mixed weights, and the duration clock's next prediction.

The clock is the tHSMM recursion over (state, remaining duration), with two restraints that make
time count only as much as the task says:

- it ticks at rate ``r_i = lam_i + (1 - lam_i) * free_i`` in state i, where ``free_i`` is the
  probability that the position (the spatial expert's weights ``hs``) is at least in the state
  before i in phase order: a clock that has run more than one state ahead of the position ticks
  at rate lam_i only (it waits, in part, for the arm);
- a segment of state j starts only in part, ``open_j = 1 - max(0, lam_j - lam_pos) * behind_j``
  (``lam_pos = lam . hs``, ``behind_j`` the probability that the position's phase is before
  j's): the clock does not run into a part of the task that cares more about time than the part
  the arm is in, before the arm gets there. The blocked flow waits at its state's exit.

Mass that does not tick keeps its remaining duration; mass is conserved (exactly in arithmetic,
to rounding in floating point, with each duration row of ``pmf`` summing to 1; the weights are
normalised at every step, so rounding never accumulates in them). With lam = 1 everywhere
both restraints vanish and the step is the tHSMM one. The output weights mix the experts:
``h_i ~ (1 - lam_i) hs_i + lam_i occupancy_i``.
"""

from __future__ import annotations

import numpy as np

from ._kernels import HAVE_NUMBA, softmax

if HAVE_NUMBA:
    from numba import njit


def timespace_step_numpy(pred, log_b, lam, behind_of, free_of, transmat, pmf):
    """numpy version. ``log_b`` (K,): the position's log-densities; ``behind_of[k, j]``: phase(k) <
    phase(j); ``free_of[k, i]``: a position in k lets the clock run in i. Returns (next prediction
    (K, dmax), weights h (K,))."""
    hs = np.exp(log_b - log_b.max())
    hs /= hs.sum()
    occupancy = pred.sum(axis=1)
    mix = (1.0 - lam) * hs + lam * occupancy
    total = mix.sum()
    h = mix / total if total > 1e-300 else hs.copy()
    lam_pos = lam @ hs
    opening = np.clip(1.0 - np.maximum(0.0, lam - lam_pos) * (hs @ behind_of), 0.0, 1.0)
    rate = np.minimum(1.0, lam + (1.0 - lam) * (hs @ free_of))
    tick = rate[:, None] * pred
    ends = tick[:, 0]
    flow = ends[:, None] * transmat * opening[None, :]
    new = flow.sum(axis=0)[:, None] * pmf
    new[:, :-1] += tick[:, 1:]
    new[:, 0] += np.maximum(ends - flow.sum(axis=1), 0.0)
    new += (1.0 - rate)[:, None] * pred
    return new, h


def _timespace_step_loops(pred, log_b, lam, behind_of, free_of, transmat, pmf):
    k, dm = pred.shape
    hs = softmax(log_b)
    h = np.empty(k)
    total = 0.0
    lam_pos = 0.0
    for i in range(k):
        occ = 0.0
        for d in range(dm):
            occ += pred[i, d]
        h[i] = (1.0 - lam[i]) * hs[i] + lam[i] * occ
        total += h[i]
        lam_pos += lam[i] * hs[i]
    for i in range(k):
        h[i] = h[i] / total if total > 1e-300 else hs[i]
    opening = np.empty(k)
    rate = np.empty(k)
    for j in range(k):
        behind = 0.0
        free = 0.0
        for i in range(k):
            behind += hs[i] * behind_of[i, j]
            free += hs[i] * free_of[i, j]
        excess = lam[j] - lam_pos
        opening[j] = min(1.0, max(0.0, 1.0 - (excess if excess > 0.0 else 0.0) * behind))
        rate[j] = min(1.0, lam[j] + (1.0 - lam[j]) * free)      # rounding must not push a rate past 1
    start = np.zeros(k)
    stay = np.empty(k)
    for i in range(k):
        ends = rate[i] * pred[i, 0]
        left = 0.0
        for j in range(k):
            f = ends * transmat[i, j] * opening[j]
            start[j] += f
            left += f
        stay[i] = ends - left if ends > left else 0.0     # rounding must not make mass negative
    new = np.empty((k, dm))
    for j in range(k):
        wait = 1.0 - rate[j]
        r = rate[j]
        s = start[j]
        for d in range(dm - 1):
            new[j, d] = s * pmf[j, d] + wait * pred[j, d] + r * pred[j, d + 1]
        new[j, dm - 1] = s * pmf[j, dm - 1] + wait * pred[j, dm - 1]
        new[j, 0] += stay[j]
    return new, h


if HAVE_NUMBA:
    timespace_step = njit(cache=True)(_timespace_step_loops)
else:   # pragma: no cover
    timespace_step = timespace_step_numpy
