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


def _lse(vh, vl, small=0.0, axis=-1):
    """log sum exp(v + small) along ``axis``, v a double-double and small a small double (a log p).

    Returned as a pair (m, r) whose sum is the value: m the largest hi + small (exact as it is
    used) and r = log sum exp((hi - m) + (small + lo)), a small number. Where every term is -inf,
    (-inf, 0)."""
    m = (vh + small).max(axis=axis, keepdims=True)
    m[m == -np.inf] = 0.0
    r = np.log(np.exp((vh - m) + (small + vl)).sum(axis=axis))      # (the caller ignores log(0))
    m = m.squeeze(axis)
    empty = r == -np.inf
    if empty.any():
        m, r = np.where(empty, -np.inf, m), np.where(empty, 0.0, r)
    return m, r


def _posterior(ah, al, bh, bl, lh, ll):
    """exp(a + b - log L) of double-doubles: only the first sum needs two-sum, since a + b is within
    a few hundred of log L wherever the result is not negligible (the subtraction is then exact)."""
    s = ah + bh
    bb = s - ah
    e = (ah - (s - bb)) + (bh - bb)
    p = np.exp((s - lh) + (e + al + bl - ll))
    return np.where(np.isneginf(s), 0.0, p) if np.isnan(p).any() else p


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
    ch, cl = np.zeros((k, n + 1)), np.zeros((k, n + 1))     # C_j(t): running sums and their exact errors
    ch[:, 1:] = np.cumsum(log_b.T, axis=1)                   # add.accumulate rounds one addition at a time
    prev, x = ch[:, :-1], log_b.T
    bb = ch[:, 1:] - prev
    cl[:, 1:] = np.cumsum((prev - (ch[:, 1:] - bb)) + (x - bb), axis=1)   # two-sum errors, accumulated
    sh, sl = np.full((k, n), -np.inf), np.zeros((k, n))    # log S_t(j)
    eh, el = np.full((k, n), -np.inf), np.zeros((k, n))    # log E_t(j)
    qh, ql = np.full((k, n), -np.inf), np.zeros((k, n))
    sh[:, 0] = log_pi
    for t in range(n):
        if t:                                                # end i at t-1 and start j at t, summed over i
            sh[:, t], sl[:, t] = _lse(eh[:, t - 1][:, None], el[:, t - 1][:, None], log_a, axis=0)
        qh[:, t], ql[:, t] = _dd(sh[:, t], sl[:, t], -ch[:, t], -cl[:, t])
        d = min(dm, t + 1)                                   # starts tau = t, t-1, ..., t-d+1
        m, r = _lse(qh[:, t - d + 1:t + 1][:, ::-1], ql[:, t - d + 1:t + 1][:, ::-1], log_p[:, :d])
        eh[:, t], el[:, t] = _dd(ch[:, t + 1], cl[:, t + 1], m, r)
    if censored:                                             # a segment still running at n-1
        d = min(dm, n)
        ends = _dd(ch[:, n], cl[:, n], *_lse(qh[:, n - d:][:, ::-1], ql[:, n - d:][:, ::-1], last_w[:, :d]))
    else:
        ends = (eh[:, n - 1], el[:, n - 1])
    lh, ll = (float(v) for v in _dd(*_lse(*ends, axis=0), 0.0))
    if lh == -np.inf:
        raise FloatingPointError("no segmentation with durations up to dmax explains every sample" if censored
                                 else "no segment can end at the last sample")

    # backward recursions: the only sequential part
    phih, phil = np.full((k, n), -np.inf), np.zeros((k, n))      # log phi_t(j) (t < n-1)
    psih, psil = np.full((k, n + dm), -np.inf), np.zeros((k, n + dm))   # padded for the windows below
    phish, phisl = np.full((k, n), -np.inf), np.zeros((k, n))   # log phi*_t(j)
    w_last = np.full((k, n), -np.inf)                            # weight of a segment from t to n-1
    w_last[:, max(0, n - dm):] = last_w[:, :min(dm, n)][:, ::-1]
    for t in range(n - 1, -1, -1):
        if t < n - 1:                                        # end i at t and start j at t+1, summed over j
            phih[:, t], phil[:, t] = _lse(phish[:, t + 1][None, :], phisl[:, t + 1][None, :], log_a, axis=1)
            psih[:, t], psil[:, t] = _dd(phih[:, t], phil[:, t], ch[:, t + 1], cl[:, t + 1])
        d = min(dm, n - 1 - t)                               # ends e = t..t+d-1 before the last sample
        m, r = _lse(np.concatenate([psih[:, t:t + d], ch[:, n][:, None]], axis=1),
                    np.concatenate([psil[:, t:t + d], cl[:, n][:, None]], axis=1),
                    np.concatenate([log_p[:, :d], w_last[:, t][:, None]], axis=1))
        phish[:, t], phisl[:, t] = _dd(m, r, -ch[:, t], -cl[:, t])

    # posteriors, all time steps at once
    p_start = _posterior(sh, sl, phish, phisl, lh, ll)                       # (K, N)
    p_end = _posterior(eh[:, :-1], el[:, :-1], phih[:, :-1], phil[:, :-1], lh, ll)
    gamma = np.empty((n, k))
    gamma[-1] = np.exp(_dd_minus(*ends, lh, ll))
    steps = (p_end - p_start[:, 1:]).T                                       # gamma_t - gamma_{t+1}
    gamma[:-1] = np.maximum(gamma[-1] + np.cumsum(steps[::-1], axis=0)[::-1], 0.0)
    trans = np.zeros((k, k))
    dur = np.zeros((k, dm))
    windows_h = np.lib.stride_tricks.sliding_window_view(psih, dm, axis=1)  # (K, n+1, dm): ends t..t+dm-1
    windows_l = np.lib.stride_tricks.sliding_window_view(psil, dm, axis=1)
    block = max(1, 4096 // max(dm, 1))
    for t0 in range(0, n, block):
        t1 = min(n, t0 + block)
        if t0 < n - 1:                                      # end i at t, start j at t+1
            u1 = min(t1, n - 1)
            trans += _posterior(eh[:, t0:u1].T[:, :, None], el[:, t0:u1].T[:, :, None],
                                phish[:, t0 + 1:u1 + 1].T[:, None, :],
                                phisl[:, t0 + 1:u1 + 1].T[:, None, :] + log_a, lh, ll).sum(axis=0)
        # a segment of j from t to e = t + d - 1 < n - 1 (the windows are -inf past n - 2)
        wh, wl = windows_h[:, t0:t1], windows_l[:, t0:t1]
        dur += _posterior(qh[:, t0:t1, None], ql[:, t0:t1, None], wh, wl + log_p[:, None, :], lh, ll).sum(axis=1)
    reach = max(0, n - dm)                                   # segments from t to the last sample
    g = _posterior(qh[:, reach:], ql[:, reach:], ch[:, n][:, None], cl[:, n][:, None], lh, ll)[:, ::-1]
    if censored:                                             # g[:, d - 1]: lasted d samples, any longer duration
        dur += pmf * np.cumsum(np.pad(g, ((0, 0), (0, dm - g.shape[1]))), axis=1)
    else:
        dur[:, :g.shape[1]] += g * pmf[:, :g.shape[1]]
    p_start = p_start[:, 0]
    back = _dd(*_lse(phish[:, 0], phisl[:, 0], log_pi, axis=0), 0.0)
    return {"gamma": gamma, "start": p_start, "trans": trans, "durations": dur,
            "log_likelihood": lh + ll, "log_likelihood_backward": float(back[0] + back[1])}
