"""The HSMM E-step in numpy: the compiled kernel's segment recursions, vectorized over the states.

Used without numba (HSMM_DRAKE_NO_NUMBA=1), for duration pmfs the compiled kernel does not take,
and as its cross-check. Notation as in ``hsmm_drake._kernels`` (C_j(t) cumulative log-likelihoods,
S/E segment starts/ends, q = log S - C, phi/phi* backward segment ends/starts, psi = log phi + C).
Every log-value that grows along the sequence is a double-double (a pair of arrays hi, lo); each
window sum is a log-sum-exp of its terms relative to its largest, so the result is exact to rounding
however far the data are from the model. Memory O(N K + K dmax); each step does O(K dmax) work.
"""

from __future__ import annotations

import numpy as np


def _dd(ah, al, bh, bl=0.0):
    """Elementwise (ah + al) + (bh + bl) as a double-double (Knuth's two-sum); -inf stays -inf."""
    s = np.asarray(ah + bh, dtype=float)
    bb = s - ah
    e = (ah - (s - bb)) + (bh - bb) + al + bl
    hi = s + e
    lo = e - (hi - s)
    if not np.isfinite(hi).all():
        bad = ~np.isfinite(s)
        hi, lo = np.where(bad, s, hi), np.where(bad, 0.0, lo)
    return hi, lo


def _dd_minus(ah, al, bh, bl):
    """Elementwise (ah + al) - (bh + bl) rounded to doubles (a small difference); -inf where a is -inf."""
    d = (ah - bh) + (al - bl)
    if np.isnan(d).any():
        d = np.where(np.isneginf(ah), -np.inf, d)
    return d


def _dd_lse(vh, vl, axis=-1):
    """log sum exp of double-doubles along ``axis``, relative to the largest term: a double-double."""
    m = np.expand_dims(np.argmax(vh, axis=axis), axis)
    mh, ml = np.take_along_axis(vh, m, axis), np.take_along_axis(vl, m, axis)
    total = np.exp(_dd_minus(vh, vl, mh, ml)).sum(axis=axis)
    mh, ml = np.squeeze(mh, axis), np.squeeze(ml, axis)
    with np.errstate(divide="ignore"):
        return _dd(mh, ml, np.where(np.isneginf(mh), -np.inf, np.log(total)))


def _posterior(ah, al, bh, bl, lh, ll):
    """exp(a + b - log L) of double-doubles."""
    return np.exp(_dd_minus(*_dd(ah, al, bh, bl), lh, ll))


def forward_backward_numpy(log_b, startprob, transmat, pmf, right_censored: bool) -> dict:
    """E-step statistics of one sequence; the same dictionary as ``hsmm.forward_backward``."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return _segments(np.asarray(log_b, dtype=float), np.log(np.asarray(startprob, float)),
                         np.log(np.asarray(transmat, float)), np.asarray(pmf, float), bool(right_censored))


def _segments(log_b, log_pi, log_a, pmf, censored):
    n, k = log_b.shape
    dm = pmf.shape[1]
    log_p = np.log(pmf)                                     # log p_j(d), d = 1..dmax
    last_w = np.log(np.cumsum(pmf[:, ::-1], axis=1)[:, ::-1]) if censored else log_p   # for a segment ending at n-1
    ch, cl = np.zeros((k, n + 1)), np.zeros((k, n + 1))     # C_j(t)
    for t in range(n):
        ch[:, t + 1], cl[:, t + 1] = _dd(ch[:, t], cl[:, t], log_b[t])
    sh, sl = np.full((k, n), -np.inf), np.zeros((k, n))    # log S_t(j)
    eh, el = np.full((k, n), -np.inf), np.zeros((k, n))    # log E_t(j)
    qh, ql = np.full((k, n), -np.inf), np.zeros((k, n))
    sh[:, 0] = log_pi
    for t in range(n):
        if t:
            terms_h, terms_l = _dd(eh[:, t - 1][:, None], el[:, t - 1][:, None], log_a)   # end i, start j at t
            sh[:, t], sl[:, t] = _dd_lse(terms_h.T, terms_l.T)
        qh[:, t], ql[:, t] = _dd(sh[:, t], sl[:, t], -ch[:, t], -cl[:, t])
        d = min(dm, t + 1)                                   # starts tau = t, t-1, ..., t-d+1
        win = _dd(qh[:, t - d + 1:t + 1][:, ::-1], ql[:, t - d + 1:t + 1][:, ::-1], log_p[:, :d])
        eh[:, t], el[:, t] = _dd(*_dd_lse(*win), ch[:, t + 1], cl[:, t + 1])
    if censored:                                             # a segment still running at n-1
        d = min(dm, n)
        running = _dd(qh[:, n - d:][:, ::-1], ql[:, n - d:][:, ::-1], last_w[:, :d])
        ends = _dd(*_dd_lse(*running), ch[:, n], cl[:, n])
    else:
        ends = (eh[:, n - 1], el[:, n - 1])
    lh, ll = (float(v) for v in _dd_lse(*ends, axis=0))
    if lh == -np.inf:
        raise FloatingPointError("no segmentation with durations up to dmax explains every sample" if censored
                                 else "no segment can end at the last sample")

    gamma = np.empty((n, k))
    gamma[-1] = np.exp(_dd_minus(*ends, lh, ll))
    trans = np.zeros((k, k))
    dur = np.zeros((k, dm))
    cens = np.zeros((k, dm))
    psih, psil = np.full((k, n), -np.inf), np.zeros((k, n))
    phish, phisl = np.full((k, n), -np.inf), np.zeros((k, n))   # log phi*_t(j)
    for t in range(n - 1, -1, -1):
        if t < n - 1:
            terms_h, terms_l = _dd(phish[:, t + 1][None, :], phisl[:, t + 1][None, :], log_a)   # end i, start j
            phih, phil = _dd_lse(terms_h, terms_l)
            p_end = _posterior(eh[:, t], el[:, t], phih, phil, lh, ll)
            trans += _posterior(eh[:, t][:, None], el[:, t][:, None], terms_h, terms_l, lh, ll)
            gamma[t] = np.maximum(gamma[t + 1] + p_end - p_start, 0.0)
            psih[:, t], psil[:, t] = _dd(phih, phil, ch[:, t + 1], cl[:, t + 1])
        d = min(dm, n - 1 - t)                               # ends e = t..t+d-1 before the last sample
        win_h, win_l = _dd(psih[:, t:t + d], psil[:, t:t + d], log_p[:, :d])
        d_last = n - t                                       # a segment from t to the last sample
        last_h, last_l = _dd(ch[:, n], cl[:, n], last_w[:, d_last - 1] if d_last <= dm else np.full(k, -np.inf))
        all_h = np.concatenate([win_h, last_h[:, None]], axis=1)
        all_l = np.concatenate([win_l, last_l[:, None]], axis=1)
        phish[:, t], phisl[:, t] = _dd(*_dd_lse(all_h, all_l), -ch[:, t], -cl[:, t])
        p_start = _posterior(sh[:, t], sl[:, t], phish[:, t], phisl[:, t], lh, ll)
        if d:
            dur[:, :d] += _posterior(qh[:, t][:, None], ql[:, t][:, None], win_h, win_l, lh, ll)
        if d_last <= dm:
            g = _posterior(qh[:, t], ql[:, t], ch[:, n], cl[:, n], lh, ll)
            if censored:
                cens[:, d_last - 1] += g
            else:
                dur[:, d_last - 1] += g * pmf[:, d_last - 1]
    if censored:
        dur += pmf * np.cumsum(cens, axis=1)
    back = _dd_lse(*_dd(phish[:, 0], phisl[:, 0], log_pi), axis=0)
    return {"gamma": gamma, "start": p_start, "trans": trans, "durations": dur,
            "log_likelihood": lh + ll, "log_likelihood_backward": float(back[0] + back[1])}
