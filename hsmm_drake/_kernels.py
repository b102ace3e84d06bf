"""Per-step kernels of the online filters: compiled with numba when it is available.

Each kernel exists twice: a loop version compiled by numba (the fast path, about 1 us a step) and a
vectorized numpy version (the fallback, and a cross-check in the tests). Set the environment
variable HSMM_DRAKE_NO_NUMBA=1 to force the numpy versions.
"""

from __future__ import annotations

import math
import os

import numpy as np

try:
    if os.environ.get("HSMM_DRAKE_NO_NUMBA"):
        raise ImportError("disabled by HSMM_DRAKE_NO_NUMBA")
    from numba import njit
    HAVE_NUMBA = True
except ImportError:   # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False

TINY = 1e-300
MAX_EXP = 700.0


# ---- numpy versions ------------------------------------------------------------------------
def log_gauss_numpy(x, means, chol_inv, log_norm):
    z = np.matmul(chol_inv, (x - means)[:, :, None])
    return log_norm - 0.5 * (z * z).sum(axis=(1, 2))


def hmm_step_numpy(prior, log_b):
    """Normalized prior * exp(log_b); prior (K,) non-negative."""
    u = log_b + np.log(prior + TINY)
    u[prior <= 0] = -np.inf
    e = np.exp(u - u.max())
    return e / e.sum()


def hmm_advance_numpy(state, log_b, observe, startprob, transmat):
    """state = [h of the last step (K), started flag] -> new state; eq. (4) (tHMM without observe)."""
    k = len(startprob)
    prior = state[:k] @ transmat if state[k] else startprob
    new = np.empty(k + 1)
    new[:k] = hmm_step_numpy(prior, log_b if observe else np.zeros(k))
    new[k] = 1.0
    return new


def softmax_numpy(u):
    e = np.exp(u - u.max())
    return e / e.sum()


def hsmm_step_numpy(pred, log_b, transmat, pmf, ends_at):
    """One step of the residual-duration filter. Returns (new predicted alpha_hat, h)."""
    occupancy = pred.sum(axis=1)
    if log_b is None:
        e = np.full(len(occupancy), 1.0 / occupancy.sum())
    else:
        v = log_b + np.log(occupancy + TINY)
        v[occupancy <= 0] = -np.inf
        e = np.exp(np.minimum(log_b - v.max(), MAX_EXP))
        e /= e @ occupancy
    h = e * occupancy
    ends = e * pred[:, 0]
    new = pmf * (ends @ transmat)[:, None]
    new[:, :-1] += pred[:, 1:] * e[:, None]
    if ends_at:
        total = ends.sum()
        if total > TINY:
            h = ends / total
    return new, h


# ---- compiled loop versions -----------------------------------------------------------------
def _log_gauss_loops(x, means, chol_inv, log_norm):
    k, d = means.shape
    out = np.empty(k)
    diff = np.empty(d)
    for i in range(k):
        for a in range(d):
            diff[a] = x[a] - means[i, a]
        q = 0.0
        for a in range(d):
            z = 0.0
            for b in range(a + 1):                # L^-1 is lower triangular
                z += chol_inv[i, a, b] * diff[b]
            q += z * z
        out[i] = log_norm[i] - 0.5 * q
    return out


def _hmm_advance_loops(state, log_b, observe, startprob, transmat):
    k = startprob.shape[0]
    prior = np.empty(k)
    if state[k] > 0:
        for j in range(k):
            s = 0.0
            for i in range(k):
                s += state[i] * transmat[i, j]
            prior[j] = s
    else:
        for j in range(k):
            prior[j] = startprob[j]
    new = np.empty(k + 1)
    m = -np.inf
    for i in range(k):
        if prior[i] > 0:
            new[i] = math.log(prior[i]) + (log_b[i] if observe else 0.0)
        else:
            new[i] = -np.inf
        if new[i] > m:
            m = new[i]
    total = 0.0
    for i in range(k):
        new[i] = math.exp(new[i] - m)
        total += new[i]
    for i in range(k):
        new[i] /= total
    new[k] = 1.0
    return new


def _softmax_loops(u):
    k = u.shape[0]
    m = -np.inf
    for i in range(k):
        if u[i] > m:
            m = u[i]
    out = np.empty(k)
    total = 0.0
    for i in range(k):
        out[i] = math.exp(u[i] - m)
        total += out[i]
    for i in range(k):
        out[i] /= total
    return out


def _hsmm_step_loops(pred, log_b, observe, transmat, pmf, ends_at):
    k, dm = pred.shape
    occupancy = np.empty(k)
    for i in range(k):
        s = 0.0
        for d in range(dm):
            s += pred[i, d]
        occupancy[i] = s
    e = np.empty(k)
    if observe:
        m = -np.inf
        for i in range(k):
            if occupancy[i] > 0:
                v = log_b[i] + math.log(occupancy[i])
                if v > m:
                    m = v
        z = 0.0
        for i in range(k):
            e[i] = math.exp(min(log_b[i] - m, MAX_EXP))
            z += e[i] * occupancy[i]
    else:
        z = 0.0
        for i in range(k):
            e[i] = 1.0
            z += occupancy[i]
    h = np.empty(k)
    ends = np.empty(k)
    total_ends = 0.0
    for i in range(k):
        e[i] /= z
        h[i] = e[i] * occupancy[i]
        ends[i] = e[i] * pred[i, 0]
        total_ends += ends[i]
    new = np.empty((k, dm))
    for j in range(k):
        s = 0.0
        for i in range(k):
            s += ends[i] * transmat[i, j]
        for d in range(dm - 1):
            new[j, d] = s * pmf[j, d] + e[j] * pred[j, d + 1]
        new[j, dm - 1] = s * pmf[j, dm - 1]
    if ends_at and total_ends > TINY:
        for i in range(k):
            h[i] = ends[i] / total_ends
    return new, h


if HAVE_NUMBA:
    log_gauss = njit(cache=True)(_log_gauss_loops)
    hmm_advance = njit(cache=True)(_hmm_advance_loops)
    softmax = njit(cache=True)(_softmax_loops)
    _hsmm_step_compiled = njit(cache=True)(_hsmm_step_loops)
    _NO_OBS = np.zeros(1)

    def hsmm_step(pred, log_b, transmat, pmf, ends_at):
        if log_b is None:
            return _hsmm_step_compiled(pred, _NO_OBS, False, transmat, pmf, ends_at)
        return _hsmm_step_compiled(pred, log_b, True, transmat, pmf, ends_at)
else:   # pragma: no cover
    log_gauss, hsmm_step = log_gauss_numpy, hsmm_step_numpy
    hmm_advance, softmax = hmm_advance_numpy, softmax_numpy


# ---- HSMM forward-backward over (state, remaining duration), for EM --------------------------
def _hsmm_forward_backward_loops(log_b, startprob, transmat, pmf, right_censored):
    n, k = log_b.shape
    dm = pmf.shape[1]
    filt = np.empty((n, k, dm))
    scaled_b = np.empty((n, k))
    start = np.empty((n, k))
    log_c = 0.0
    pred = np.empty((k, dm))
    for i in range(k):
        start[0, i] = startprob[i]
        for d in range(dm):
            pred[i, d] = startprob[i] * pmf[i, d]
    for t in range(n):
        m = -np.inf
        for i in range(k):
            occ = 0.0
            for d in range(dm):
                occ += pred[i, d]
            if occ > 0:
                v = math.log(occ) + log_b[t, i]
                if v > m:
                    m = v
        if not math.isfinite(m):
            return filt, scaled_b, start, np.inf, t
        z = 0.0
        for i in range(k):
            e = math.exp(min(log_b[t, i] - m, MAX_EXP))
            scaled_b[t, i] = e
            for d in range(dm):
                filt[t, i, d] = e * pred[i, d]
                z += filt[t, i, d]
        for i in range(k):
            scaled_b[t, i] /= z
            for d in range(dm):
                filt[t, i, d] /= z
        log_c += m + math.log(z)
        if t + 1 < n:
            for j in range(k):
                s = 0.0
                for i in range(k):
                    s += filt[t, i, 0] * transmat[i, j]
                start[t + 1, j] = s
                for d in range(dm - 1):
                    pred[j, d] = s * pmf[j, d] + filt[t, j, d + 1]
                pred[j, dm - 1] = s * pmf[j, dm - 1]
    return filt, scaled_b, start, log_c, -1


def _hsmm_backward_loops(filt, scaled_b, start, transmat, pmf, right_censored):
    n, k, dm = filt.shape
    bwd = np.zeros((k, dm))
    for i in range(k):
        for d in range(dm):
            bwd[i, d] = 1.0 if (right_censored or d == 0) else 0.0
    end = 0.0
    for i in range(k):
        for d in range(dm):
            end += filt[n - 1, i, d] * bwd[i, d]
    gamma = np.empty((n, k))
    seg_start = np.empty((n, k))
    durations = np.zeros((k, dm))
    g = np.empty((k, dm))
    for t in range(n - 1, -1, -1):
        for i in range(k):
            s = 0.0
            ss = 0.0
            for d in range(dm):
                s += filt[t, i, d] * bwd[i, d]
                g[i, d] = scaled_b[t, i] * bwd[i, d]
                durations[i, d] += start[t, i] * g[i, d]
                ss += pmf[i, d] * g[i, d]
            gamma[t, i] = s
            seg_start[t, i] = ss
        if t > 0:
            for i in range(k):
                for d in range(dm - 1, 0, -1):
                    bwd[i, d] = g[i, d - 1]
                s = 0.0
                for j in range(k):
                    s += transmat[i, j] * seg_start[t, j]
                bwd[i, 0] = s
    return gamma, seg_start, durations, end


if HAVE_NUMBA:
    hsmm_forward_loops = njit(cache=True)(_hsmm_forward_backward_loops)
    hsmm_backward_loops = njit(cache=True)(_hsmm_backward_loops)
else:   # pragma: no cover
    hsmm_forward_loops = hsmm_backward_loops = None
