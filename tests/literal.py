"""Slow, literal implementations of the paper's eqs. (2)-(6), written independently of the package.

Everything is in raw probabilities with direct sums and products, so sequences must be short.
Gaussian densities come from scipy.stats. A terminal state (zero transition row) renews itself, as
the package documents.
"""

import numpy as np
from scipy.stats import multivariate_normal


def densities(X, means, covars):
    """dens[n, i] = N(x_n; mu_i, Sigma_i)."""
    return np.column_stack([multivariate_normal(means[i], covars[i]).pdf(X).reshape(len(X))
                            for i in range(len(means))])


def renew(transmat):
    a = np.array(transmat, dtype=float)
    for i in range(len(a)):
        if a[i].sum() == 0:
            a[i, i] = 1.0
    return a


def normalize_rows(a):
    return (a / a.sum(axis=1, keepdims=True)).astype(float)


def time_literal(n_steps_total, K, n_steps, sigma):
    """Eq. (2) with centres (i + 1/2) n_steps / K and the given sigma, t = 1, 2, ..."""
    H = np.zeros((n_steps_total, K))
    for t in range(1, n_steps_total + 1):
        for i in range(K):
            mu = (i + 0.5) * n_steps / K
            H[t - 1, i] = np.exp(-0.5 * (t - mu) ** 2 / sigma**2) / np.sqrt(2 * np.pi * sigma**2)
    return normalize_rows(H)


def gmm_literal(dens):
    """Eq. (3)."""
    return normalize_rows(dens)


def hmm_literal(pi, A, dens, transition_only=False):
    """Eq. (4) and tHMM, normalized every step (the ratio is what the paper uses)."""
    T, K = dens.shape
    alpha = np.zeros((T, K))
    for n in range(T):
        for i in range(K):
            if n == 0:
                val = pi[i]
            else:
                val = sum(alpha[n - 1, j] * A[j, i] for j in range(K))
            alpha[n, i] = val if transition_only else val * dens[n, i]
        alpha[n] /= alpha[n].sum()
    return alpha


def hsmm_alpha_literal(pi, A, pmf, dens, transition_only=False, first_segment=True, w1=1.0, w2=1.0):
    """Unnormalized eq. (6) (eq. (5) at w1 = w2 = 1; tHSMM with transition_only), literal.

    With ``first_segment`` the sum also holds d = n (the first segment, started from pi), as in
    Rabiner's formulation; without it the recursion is exactly as printed, alpha_1 = pi N(x_1).
    """
    A = renew(A)
    dens = np.asarray(dens, dtype=np.longdouble)     # extended range: raw products of 60 densities
    T, K = dens.shape
    dmax = pmf.shape[1]
    if transition_only:
        dens = np.ones_like(dens)
        w1 = 1.0
    alpha = np.zeros((T, K), dtype=np.longdouble)
    for n in range(T):                              # 0-based step; the paper's n is n + 1
        for i in range(K):
            if not first_segment and n == 0:
                alpha[0, i] = pi[i] * dens[0, i]
                continue
            total = 0.0
            for d in range(1, min(dmax, n) + 1):    # the previous segment ended at n - d
                window = np.prod(dens[n - d + 1:n, i]) ** (w1 * w2)
                total += sum(alpha[n - d, j] * A[j, i] for j in range(K)) * pmf[i, d - 1] * window
            if first_segment and n + 1 <= dmax:     # one segment covering steps 0..n
                total += pi[i] * pmf[i, n] * np.prod(dens[0:n, i]) ** (w1 * w2)
            alpha[n, i] = dens[n, i] ** w1 * total ** w2
    return alpha


def hsmm_occupancy_literal(pi, A, pmf, dens, transition_only=False, w1=1.0, w2=1.0):
    """The state occupancy: eq. (5)/(6) with the survivor sum_{d'>=d} p(d') in place of p(d) in the
    last step's sum (the segment covering n has not necessarily ended)."""
    alpha = hsmm_alpha_literal(pi, A, pmf, dens, transition_only, True, w1, w2)
    A = renew(A)
    T, K = dens.shape
    dmax = pmf.shape[1]
    survivor = np.array([[pmf[i, d:].sum() for d in range(dmax)] for i in range(K)])
    dens = np.asarray(dens, dtype=np.longdouble)
    if transition_only:
        dens = np.ones_like(dens)
        w1 = 1.0
    occ = np.zeros((T, K), dtype=np.longdouble)
    for n in range(T):
        for i in range(K):
            total = 0.0
            for d in range(1, min(dmax, n) + 1):
                window = np.prod(dens[n - d + 1:n, i]) ** (w1 * w2)
                total += sum(alpha[n - d, j] * A[j, i] for j in range(K)) * survivor[i, d - 1] * window
            if n + 1 <= dmax:
                total += pi[i] * survivor[i, n] * np.prod(dens[0:n, i]) ** (w1 * w2)
            occ[n, i] = dens[n, i] ** w1 * total ** w2
    return occ


def expanded_chain(pi, A, pmf):
    """The (state, remaining duration) chain: start (K*dmax,), transitions (K*dmax, K*dmax).

    Index i*dmax + (r-1) is state i with r steps left including the current one.
    """
    A = renew(A)
    K, dmax = pmf.shape
    start = np.zeros(K * dmax)
    trans = np.zeros((K * dmax, K * dmax))
    for i in range(K):
        for r in range(1, dmax + 1):
            start[i * dmax + r - 1] = pi[i] * pmf[i, r - 1]
            if r > 1:
                trans[i * dmax + r - 1, i * dmax + r - 2] = 1.0
            else:
                for j in range(K):
                    for d in range(1, dmax + 1):
                        trans[i * dmax, j * dmax + d - 1] += A[i, j] * pmf[j, d - 1]
    return start, trans


def expanded_filter(pi, A, pmf, dens, transition_only=False):
    """Exact filter P(state i at n | x_1..x_n) and P(segment of i ends at n | x_1..x_n)."""
    K, dmax = pmf.shape
    start, trans = expanded_chain(pi, A, pmf)
    T = len(dens)
    occ, ends = np.zeros((T, K)), np.zeros((T, K))
    belief = start.copy()
    for n in range(T):
        if n > 0:
            belief = belief @ trans
        if not transition_only:
            belief = belief * np.repeat(dens[n], dmax)
        belief = belief / belief.sum()
        b = belief.reshape(K, dmax)
        occ[n] = b.sum(axis=1)
        ends[n] = b[:, 0] / b[:, 0].sum() if b[:, 0].sum() > 0 else np.nan
    return occ, ends
