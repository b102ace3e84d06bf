"""Slow, literal smoothers written independently of the package, in extended precision.

The HSMM is smoothed as the HMM it is on the expanded (state, remaining duration) chain: state
(i, r) moves to (i, r - 1) with probability 1, and (i, 1) (the segment of i ends) moves to (j, d)
with probability a_ij p_j(d). Everything is in log space with numpy's long double (80-bit on
x86: 64-bit mantissa), the forward and backward variables are renormalized at every step, and the
posteriors of every time step are normalized on their own, so the references are accurate far
beyond double precision even 1000 standard deviations away from the model.
"""

import numpy as np
from scipy.stats import multivariate_normal

LD = np.longdouble


def logsumexp(x, axis=None):
    x = np.asarray(x, dtype=LD)
    m = np.max(x, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, LD(0))
    with np.errstate(divide="ignore"):
        out = m + np.log(np.sum(np.exp(x - m), axis=axis, keepdims=True))
    return out.reshape(()) if axis is None else np.squeeze(out, axis=axis)


def _log(x):
    with np.errstate(divide="ignore"):
        return np.log(np.asarray(x, dtype=LD))


def log_densities(X, means, covars):
    """log N(x_n; mu_i, Sigma_i), (N, K), from scipy."""
    return np.column_stack([multivariate_normal(means[i], covars[i]).logpdf(X).reshape(len(X))
                            for i in range(len(means))])


def _smooth(log_start, log_trans, log_emis, log_final):
    """Log-space forward-backward on a finite chain; returns posteriors, summed pair posteriors and log L."""
    T, n = log_emis.shape
    alpha, beta, scale = np.empty((T, n), LD), np.empty((T, n), LD), np.empty(T, LD)
    for t in range(T):
        a = (log_start if t == 0 else logsumexp(alpha[t - 1][:, None] + log_trans, axis=0)) + log_emis[t]
        scale[t] = a.max()
        if scale[t] == -np.inf:                     # impossible: no path explains x_0..x_t
            return None, None, -np.inf
        alpha[t] = a - scale[t]
    if logsumexp(alpha[-1] + log_final) == -np.inf:
        return None, None, -np.inf
    beta[-1] = log_final
    for t in range(T - 2, -1, -1):
        b = logsumexp(log_trans + (log_emis[t + 1] + beta[t + 1])[None, :], axis=1)
        beta[t] = b - b.max()
    log_l = scale.sum() + logsumexp(alpha[-1] + log_final)
    joint = alpha + beta
    post = np.exp(joint - logsumexp(joint, axis=1)[:, None])
    pairs = np.zeros((n, n), LD)
    for t in range(T - 1):
        x = alpha[t][:, None] + log_trans + (log_emis[t + 1] + beta[t + 1])[None, :]
        pairs += np.exp(x - logsumexp(x))
    return post, pairs, log_l


def hsmm_smoother(log_b, startprob, transmat, pmf, right_censored):
    """gamma (N, K), start (K,), trans (K, K), durations (K, dmax) and log-likelihood of one sequence."""
    log_b = np.asarray(log_b, dtype=LD)
    T, K = log_b.shape
    D = pmf.shape[1]
    la, lp, lpi = _log(transmat), _log(pmf), _log(startprob)
    index = {(i, r): i * D + r - 1 for i in range(K) for r in range(1, D + 1)}
    log_trans = np.full((K * D, K * D), -np.inf, dtype=LD)
    log_start = np.full(K * D, -np.inf, dtype=LD)
    for i in range(K):
        for r in range(1, D + 1):
            log_start[index[i, r]] = lpi[i] + lp[i, r - 1]
            if r > 1:
                log_trans[index[i, r], index[i, r - 1]] = 0.0
        for j in range(K):
            for d in range(1, D + 1):
                log_trans[index[i, 1], index[j, d]] = la[i, j] + lp[j, d - 1]
    log_final = np.array([0.0 if (right_censored or r == 1) else -np.inf for i in range(K) for r in range(1, D + 1)],
                         dtype=LD)
    post, pairs, log_l = _smooth(log_start, log_trans, np.repeat(log_b, D, axis=1), log_final)
    if post is None:
        return {"log_likelihood": -np.inf}
    pairs = pairs.reshape(K, D, K, D)
    first = post[0].reshape(K, D)
    as_float = lambda v: np.asarray(v, dtype=float)
    return {"gamma": as_float(post.reshape(T, K, D).sum(axis=2)), "start": as_float(first.sum(axis=1)),
            "trans": as_float(pairs[:, 0].sum(axis=2)),
            "durations": as_float(first + pairs[:, 0].sum(axis=0)), "log_likelihood": float(log_l)}


def hmm_smoother(log_b, startprob, transmat):
    """gamma (N, K), summed transition posteriors (K, K) and log-likelihood."""
    log_b = np.asarray(log_b, dtype=LD)
    post, pairs, log_l = _smooth(_log(startprob), _log(transmat), log_b, np.zeros(log_b.shape[1], LD))
    return np.asarray(post, dtype=float), np.asarray(pairs, dtype=float), float(log_l)


def gmm_posteriors(log_b, weights):
    """Component posteriors (N, K) and the log-likelihood."""
    joint = np.asarray(log_b, dtype=LD) + _log(weights)
    log_px = logsumexp(joint, axis=1)
    return np.asarray(np.exp(joint - log_px[:, None]), dtype=float), float(log_px.sum())
