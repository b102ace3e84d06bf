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
    from ._plain_libm import exp as _exp, log as _log   # the EM kernels' exp and log (why: _plain_libm)
    HAVE_NUMBA = True
except ImportError:   # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False
    _exp, _log = math.exp, math.log

TINY = 1e-300
NEGATIVE_WEIGHT = 1e-9
"""blend_velocity accepts weights down to -NEGATIVE_WEIGHT (rounding of a normalisation)."""
RELEASE_FLOOR = 1e-12
"""A release hands the last system's weight to the first system when the others hold less."""
MAX_EXP = 700.0


# ---- numpy versions ------------------------------------------------------------------------
def blend_velocity_numpy(rows, b, goal, metric, radius, release, x, h, out):
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(h)) and h.min() >= -NEGATIVE_WEIGHT):
        out[:] = np.nan
        return False
    if radius > 0.0:
        d = math.sqrt(max(0.0, float((x - goal) @ metric @ (x - goal))))
        if d < radius:
            s = min(1.0, 2.0 * (radius - d) / radius)
            if not release:
                h = (1.0 - s) * h
                h[-1] += s
            elif len(h) > 1:
                h, last = h.copy(), h[-1]
                rest = h[:-1].sum()
                if rest > RELEASE_FLOOR:
                    h[:-1] = h[:-1] * (1.0 + s * last / rest)
                else:
                    h[0] += s * last
                h[-1] = (1.0 - s) * last
    out[:] = h @ ((rows @ x).reshape(b.shape) + b)
    return True


def metric_distance2_numpy(x, goal, metric):
    e = x - goal
    return float(e @ metric @ e)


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
    """One step of the residual-duration filter. Returns (new predicted alpha_hat, h).

    h_i is P(state i | x_1..x_n), the softmax of log b_i + log occupancy_i over the occupied states;
    each row of alpha_hat is then scaled by e_i = h_i / occupancy_i. Neither can overflow, however
    far x is (the far-field stand-ins of ``weighting.log_densities`` are about -1e300, so the
    log-occupancies vanish in their rounding): the softmax is over the occupied states only (an
    unoccupied one has nothing to scale, so it gets e_i = 0, never inf x 0), and a row whose
    occupancy is at most TINY is scaled as (alpha_hat / occupancy) x h_i instead.
    """
    occupancy = pred.sum(axis=1)
    if log_b is None:                        # no observation: h is the occupancy, e one factor for all
        total = occupancy.sum()
        h = occupancy / total
        share = pred * (1.0 / total)
    else:
        occupied = occupancy > 0
        v = np.log(occupancy, out=np.full(len(occupancy), -np.inf), where=occupied)
        observed = v + log_b                 # unoccupied states stay at -inf
        if observed.max() > -np.inf:         # else no occupied state explains x: it tells nothing among them
            v = observed
        h = np.exp(v - v.max())
        h /= h.sum()
        large = occupancy > TINY             # there h / occupancy <= 1 / TINY is finite
        share = pred * np.divide(h, occupancy, out=np.zeros(len(occupancy)), where=large)[:, None]
        if np.count_nonzero(large) != np.count_nonzero(occupied):
            small = occupied & ~large        # rows of occupancy in (0, TINY]: (alpha_hat / occupancy) x h
            share[small] = pred[small] / occupancy[small, None] * h[small, None]
    ends = share[:, 0]
    new = pmf * (ends @ transmat)[:, None]
    new[:, :-1] += share[:, 1:]
    if ends_at:
        total = ends.sum()
        if total > TINY:
            h = ends / total
    return new, h


# ---- compiled loop versions -----------------------------------------------------------------
def _blend_velocity_loops(rows, b, goal, metric, radius, release, x, h, out):
    """out = sum_k h'_k (A_k x + b_k), rows the (K D, D) stack of the A_k and h' the weights h
    handed over to the last system within radius of goal, distances measured in ``metric``
    (LinearSystems.blend_weights); with ``release`` the last system's weight is handed over to
    the others instead, in proportion to theirs (to the first when they have none). Returns
    whether x and h are finite and h >= -NEGATIVE_WEIGHT."""
    K, D = b.shape
    ok = True
    for e in range(D):
        ok = ok and math.isfinite(x[e])
    for k in range(K):
        ok = ok and math.isfinite(h[k]) and h[k] >= -NEGATIVE_WEIGHT
    s = 0.0
    if radius > 0.0:
        d2 = 0.0
        for e in range(D):
            for c in range(D):
                d2 += (x[e] - goal[e]) * metric[e, c] * (x[c] - goal[c])
        d = math.sqrt(max(d2, 0.0))
        if d < radius:
            s = min(1.0, 2.0 * (radius - d) / radius)
    grow, first = 0.0, 0.0
    if release and K > 1 and s > 0.0:
        rest = 0.0
        for k in range(K - 1):
            rest += h[k]
        if rest > RELEASE_FLOOR:
            grow = s * h[K - 1] / rest
        else:
            first = s * h[K - 1]
    for e in range(D):
        out[e] = 0.0
    for k in range(K):
        if not release:
            w = (1.0 - s) * h[k] + (s if k == K - 1 else 0.0)
        elif k == K - 1:
            w = (1.0 - s) * h[k] if K > 1 else h[k]
        else:
            w = h[k] * (1.0 + grow) + (first if k == 0 else 0.0)
        for e in range(D):
            f = 0.0
            for c in range(D):
                f += rows[k * D + e, c] * x[c]
            out[e] += w * (f + b[k, e])
    return ok


def _metric_distance2_loops(x, goal, metric):
    """(x - goal)^T metric (x - goal): whether an arming capture is armed (the rollout's loops and
    the Drake bank all ask here, so they agree bit for bit) and whether a rollout has settled."""
    q = 0.0
    for a in range(x.shape[0]):
        for c in range(x.shape[0]):
            q += (x[a] - goal[a]) * metric[a, c] * (x[c] - goal[c])
    return q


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
    """The loop twin of :func:`hsmm_step_numpy` (same formulas, same guards)."""
    k, dm = pred.shape
    occupancy = np.empty(k)
    for i in range(k):
        s = 0.0
        for d in range(dm):
            s += pred[i, d]
        occupancy[i] = s
    h = np.empty(k)
    e = np.empty(k)
    by_row = np.zeros(k, dtype=np.bool_)   # an occupancy in (0, TINY]: (alpha_hat / occupancy) x h
    if observe:
        m = -np.inf                        # over the occupied states only
        m_all = -np.inf
        for i in range(k):
            if occupancy[i] > 0:
                lo = math.log(occupancy[i])
                h[i] = lo + log_b[i]
                if h[i] > m:
                    m = h[i]
                if lo > m_all:
                    m_all = lo
            else:
                h[i] = -np.inf
        if not m > -np.inf:                # no occupied state explains x: it tells nothing among them
            m = m_all
            for i in range(k):
                h[i] = math.log(occupancy[i]) if occupancy[i] > 0 else -np.inf
        total = 0.0
        for i in range(k):
            h[i] = math.exp(h[i] - m)
            total += h[i]
        for i in range(k):
            h[i] /= total
            e[i] = h[i] / occupancy[i] if occupancy[i] > TINY else 0.0
            by_row[i] = 0.0 < occupancy[i] <= TINY
    else:                                  # no observation: h is the occupancy, e one factor for all
        total = 0.0
        for i in range(k):
            total += occupancy[i]
        for i in range(k):
            h[i] = occupancy[i] / total
            e[i] = 1.0 / total
    ends = np.empty(k)
    total_ends = 0.0
    for i in range(k):
        ends[i] = pred[i, 0] / occupancy[i] * h[i] if by_row[i] else e[i] * pred[i, 0]
        total_ends += ends[i]
    new = np.empty((k, dm))
    for j in range(k):
        s = 0.0
        for i in range(k):
            s += ends[i] * transmat[i, j]
        if by_row[j]:
            for d in range(dm - 1):
                new[j, d] = s * pmf[j, d] + pred[j, d + 1] / occupancy[j] * h[j]
        else:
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
    blend_velocity = njit(cache=True)(_blend_velocity_loops)
    metric_distance2 = njit(cache=True)(_metric_distance2_loops)
    _NO_OBS = np.zeros(1)

    def hsmm_step(pred, log_b, transmat, pmf, ends_at):
        if log_b is None:
            return _hsmm_step_compiled(pred, _NO_OBS, False, transmat, pmf, ends_at)
        return _hsmm_step_compiled(pred, log_b, True, transmat, pmf, ends_at)
else:   # pragma: no cover
    log_gauss, hsmm_step = log_gauss_numpy, hsmm_step_numpy
    hmm_advance, softmax = hmm_advance_numpy, softmax_numpy
    blend_velocity, metric_distance2 = blend_velocity_numpy, metric_distance2_numpy


# ---- EM forward-backward kernels (HSMM segments, HMM states): exact for any finite log-density ----
#
# Both kernels return the E-step's statistics of one sequence and keep O(N K) numbers (plus one
# O(K dmax) array), never an (N, K, dmax) lattice.
#
# Sums of positive terms are evaluated as exp(reference) * sum(p * exp(value - reference)), with a
# reference that follows the largest term lazily: a sum below EM_SMALL is recomputed against its
# largest term, no entry exceeds e^EM_BIG, entries below EM_TINY are dropped. Every sum is then
# exact to rounding (relative error < 1e-45) whatever the data.
#
# Far from the data the log-probabilities are huge (-1e7 for a trajectory 1000 sd off) while the
# posteriors depend on their differences. Every log-value that grows along the sequence is therefore
# kept as an unevaluated sum of two doubles (hi + lo, "double-double"), so that differences of such
# values are exact; only small differences are rounded to one double and exponentiated.
#
# HSMM notation (t = 0..N-1; a segment of j that starts at tau with duration d covers tau..tau+d-1):
#   C_j(t)       = sum_{s<t} log b_s(j)                                cumulative log-likelihood
#   log S_t(j)   a segment of j starts at t (given x_0..x_{t-1});     q_t(j) = log S_t(j) - C_j(t)
#   log E_t(j)   a segment of j ends at t   = C_j(t+1) + log sum_tau p_j(t-tau+1) exp(q_tau(j))
#   log phi_t(j)   x_{t+1..} given that a segment of j ends at t;      psi_t(j) = log phi_t(j) + C_j(t+1)
#   log phi*_t(j)  x_{t..} given that a segment of j starts at t
#                = -C_j(t) + log sum_e p_j(e-t+1) exp(psi_e(j))
# The window sums run over the duration support lo_j..hi_j of each state (where p_j > 0); the
# state posteriors follow from segment starts and ends (Guedon 2003):
#   gamma_t(j) = gamma_{t+1}(j) + P(j ends at t) - P(j starts at t+1).

EM_BIG = 600.0        # entries of a window row stay below e^EM_BIG
EM_SMALL = 1e-200     # a sum below EM_SMALL is recomputed against its largest term
EM_HEADROOM = 300.0   # after a recomputation the largest entry of a row is e^EM_HEADROOM
EM_TINY = 1e-250      # smaller entries are dropped: negligible next to EM_SMALL, and products of an
EM_LOG_TINY = math.log(EM_TINY)   # entry with p_j(d) stay normal numbers (subnormal arithmetic is slow)
NEG_INF = -np.inf
EXP_ZERO = -746.0     # exp(z) rounds to 0 for z <= EXP_ZERO


# double-double arithmetic: a value is the pair (hi, lo) with |lo| <= ulp(hi) / 2
def _dd_add(ah, al, bh, bl):
    """(ah + al) + (bh + bl) as a double-double; -inf if either is -inf."""
    s = ah + bh
    if not math.isfinite(s):
        return s, 0.0
    bb = s - ah
    e = (ah - (s - bb)) + (bh - bb) + al + bl
    h = s + e
    return h, e - (h - s)


def _dd_diff(ah, al, bh, bl):
    """(ah + al) - (bh + bl) rounded to one double (for a small difference); -inf if a is -inf."""
    if ah == NEG_INF:
        return NEG_INF
    return (ah - bh) + (al - bl)


def _exp_or_zero(z):
    """exp(z), or 0 below EM_TINY (so that no subnormal number is made)."""
    return _exp(z) if z > EM_LOG_TINY else 0.0


def _lse_pair(ah, al, bh, bl):
    """log(exp(a) + exp(b)) of two double-doubles."""
    if ah < bh:
        ah, al, bh, bl = bh, bl, ah, al
    if bh == NEG_INF:
        return ah, al
    return _dd_add(ah, al, math.log1p(_exp_or_zero(_dd_diff(bh, bl, ah, al))), 0.0)


def _enter(vh, vl, lin, j, a, b, new, ref):
    """Store exp(v[j, new] - ref[j]) in the window row lin[j, a..b], moving ref[j] up if needed.

    vh, vl: the row values (double-double); ref: (K, 2) references (double-double)."""
    if vh[j, new] > ref[j, 0] + EM_BIG:
        if vh[j, new] > ref[j, 0] + 700.0:        # the factor would not be a normal number: recompute
            for x in range(a, b + 1):
                lin[j, x] = _exp_or_zero(_dd_diff(vh[j, x], vl[j, x], vh[j, new], vl[j, new]))
        else:
            f = _exp(_dd_diff(ref[j, 0], ref[j, 1], vh[j, new], vl[j, new]))
            for x in range(a, b + 1):
                y = lin[j, x] * f
                lin[j, x] = y if y > EM_TINY else 0.0      # no subnormals (they are slow)
        ref[j, 0], ref[j, 1] = vh[j, new], vl[j, new]
    lin[j, new] = _exp_or_zero(_dd_diff(vh[j, new], vl[j, new], ref[j, 0], ref[j, 1]))


def _window_log_sum(vh, vl, lin, pmf, j, a, b, base, sign, ref):
    """log sum_{x=a..b} pmf[j, base + sign x] exp(v[j, x]) as a double-double, from the row lin[j]."""
    s = 0.0
    for x in range(a, b + 1):
        s += pmf[j, base + sign * x] * lin[j, x]
    if s < EM_SMALL:
        m = a
        for x in range(a + 1, b + 1):
            if vh[j, x] > vh[j, m]:
                m = x
        if vh[j, m] == NEG_INF:
            return NEG_INF, 0.0
        ref[j, 0], ref[j, 1] = _dd_add(vh[j, m], vl[j, m], -EM_HEADROOM, 0.0)   # largest entry e^HEADROOM
        s = 0.0
        for x in range(a, b + 1):
            lin[j, x] = _exp_or_zero(_dd_diff(vh[j, x], vl[j, x], ref[j, 0], ref[j, 1]))
            s += pmf[j, base + sign * x] * lin[j, x]
        if s <= 0.0:
            return NEG_INF, 0.0
    return _dd_add(ref[j, 0], ref[j, 1], _log(s), 0.0)


def _mix_log(wh, wl, m, weights, column, log_a, index, transmat, k):
    """log sum_i exp(w_i) a[i, index] (column) or a[index, i] (row), w a double-double vector.

    m is the index of the largest w and weights[i] = exp(w_i - w_m). Returns the double-double
    result and the scaled sum (0 when it was recomputed term by term because it was below EM_SMALL)."""
    s = 0.0
    for i in range(k):
        s += weights[i] * (transmat[i, index] if column else transmat[index, i])
    if s >= EM_SMALL:
        h, l = _dd_add(wh[m], wl[m], _log(s), 0.0)
        return h, l, s
    best = -1
    best_v = NEG_INF
    for i in range(k):
        v = wh[i] + (log_a[i, index] if column else log_a[index, i])
        if v > best_v:
            best, best_v = i, v
    if best < 0:
        return NEG_INF, 0.0, 0.0
    bh, bl = _dd_add(wh[best], wl[best], log_a[best, index] if column else log_a[index, best], 0.0)
    total = 0.0
    for i in range(k):
        la = log_a[i, index] if column else log_a[index, i]
        if la > NEG_INF and wh[i] > NEG_INF:
            ih, il = _dd_add(wh[i], wl[i], la, 0.0)
            total += _exp_or_zero(_dd_diff(ih, il, bh, bl))
    h, l = _dd_add(bh, bl, _log(total), 0.0)
    return h, l, 0.0


def _largest(vh, k):
    m = 0
    for i in range(1, k):
        if vh[i] > vh[m]:
            m = i
    return m


def _hsmm_em_loops(log_b, startprob, transmat, pmf, survivor, lo, hi, censored):
    """E-step statistics of one sequence under an explicit-duration HSMM.

    Args:
        log_b: (N, K) finite log emission densities.
        pmf, survivor: (K, dmax) p_j(d) and sum_{d' >= d} p_j(d'), d = 1..dmax.
        lo, hi: (K,) first and last d with p_j(d) > 0; p_j > 0 on lo..hi, and its smallest positive
            value is at least 1e-200 times its largest (checked by the caller).
        censored: whether the last segment may continue past the last sample.

    Returns:
        gamma (N, K), start (K,), trans (K, K), durations (K, dmax), log-likelihood, the
        log-likelihood recomputed by the backward pass, status (0 ok, 1 the sequence is impossible
        (uncensored: no segment can end at the last sample)).
    """
    n, k = log_b.shape
    dm = pmf.shape[1]
    gamma = np.zeros((n, k))
    start = np.zeros(k)
    trans = np.zeros((k, k))
    dur = np.zeros((k, dm))
    log_a = np.empty((k, k))
    for i in range(k):
        for j in range(k):
            log_a[i, j] = _log(transmat[i, j]) if transmat[i, j] > 0 else NEG_INF
    ch = np.empty((k, n + 1))          # C_j(t), double-double
    cl = np.empty((k, n + 1))
    for j in range(k):
        ch[j, 0], cl[j, 0] = 0.0, 0.0
        for t in range(n):
            ch[j, t + 1], cl[j, t + 1] = _dd_add(ch[j, t], cl[j, t], log_b[t, j], 0.0)

    # forward: segment starts and ends
    sh = np.empty((k, n))              # log S_t(j)
    sl = np.empty((k, n))
    eh = np.empty((k, n))              # log E_t(j)
    el = np.empty((k, n))
    qh = np.empty((k, n))              # q_t(j) = log S_t(j) - C_j(t)
    ql = np.empty((k, n))
    lin = np.zeros((k, n))
    ref = np.full((k, 2), NEG_INF)
    ref[:, 1] = 0.0
    weights = np.empty(k)
    wh = np.empty(k)
    wl = np.empty(k)
    for j in range(k):
        sh[j, 0], sl[j, 0] = (_log(startprob[j]) if startprob[j] > 0 else NEG_INF), 0.0
    for t in range(n):
        if t > 0:
            for i in range(k):
                wh[i], wl[i] = eh[i, t - 1], el[i, t - 1]
            m = _largest(wh, k)
            for i in range(k):
                weights[i] = _exp_or_zero(_dd_diff(wh[i], wl[i], wh[m], wl[m]))
            for j in range(k):
                if wh[m] == NEG_INF:
                    sh[j, t], sl[j, t] = NEG_INF, 0.0
                else:
                    sh[j, t], sl[j, t], _ = _mix_log(wh, wl, m, weights, True, log_a, j, transmat, k)
        for j in range(k):
            qh[j, t], ql[j, t] = _dd_add(sh[j, t], sl[j, t], -ch[j, t], -cl[j, t])
            b = t - lo[j] + 1
            eh[j, t], el[j, t] = NEG_INF, 0.0
            if b < 0:
                continue
            a = max(0, t - hi[j] + 1)
            _enter(qh, ql, lin, j, a, b, b, ref)
            rh, rl = _window_log_sum(qh, ql, lin, pmf, j, a, b, t, -1, ref)
            eh[j, t], el[j, t] = _dd_add(rh, rl, ch[j, t + 1], cl[j, t + 1])
    endh = np.empty(k)
    endl = np.empty(k)
    for j in range(k):
        if censored:
            endh[j], endl[j] = NEG_INF, 0.0
            for tau in range(max(0, n - hi[j]), n):
                w = survivor[j, n - tau - 1]
                if w > 0 and qh[j, tau] > NEG_INF:
                    vh, vl = _dd_add(qh[j, tau], ql[j, tau], _log(w), 0.0)
                    endh[j], endl[j] = _lse_pair(endh[j], endl[j], vh, vl)
            endh[j], endl[j] = _dd_add(endh[j], endl[j], ch[j, n], cl[j, n])
        else:
            endh[j], endl[j] = eh[j, n - 1], el[j, n - 1]
    lh, ll = NEG_INF, 0.0
    for j in range(k):
        lh, ll = _lse_pair(lh, ll, endh[j], endl[j])
    if lh == NEG_INF:
        return gamma, start, trans, dur, NEG_INF, NEG_INF, 1

    # backward: segment ends and starts given the future, and the posteriors
    for j in range(k):
        gamma[n - 1, j] = _exp_or_zero(_dd_diff(endh[j], endl[j], lh, ll))
    psih = np.empty((k, n))
    psil = np.empty((k, n))
    lin_b = np.zeros((k, n))
    ref_b = np.full((k, 2), NEG_INF)
    ref_b[:, 1] = 0.0
    phih = np.zeros(k)                 # log phi_t
    phil = np.zeros(k)
    nxh = np.full(k, NEG_INF)          # log phi*_{t+1}
    nxl = np.zeros(k)
    start_next = np.zeros(k)
    cens = np.zeros((k, dm))
    bh_, bl_ = NEG_INF, 0.0           # the likelihood as the backward pass sees it
    for t in range(n - 1, -1, -1):
        if t < n - 1:
            m = _largest(nxh, k)
            for i in range(k):
                weights[i] = _exp_or_zero(_dd_diff(nxh[i], nxl[i], nxh[m], nxl[m]))
            for i in range(k):
                s = 0.0
                if nxh[m] == NEG_INF:
                    phih[i], phil[i] = NEG_INF, 0.0
                else:
                    phih[i], phil[i], s = _mix_log(nxh, nxl, m, weights, False, log_a, i, transmat, k)
                p_end = 0.0
                if phih[i] > NEG_INF and eh[i, t] > NEG_INF:
                    xh, xl = _dd_add(eh[i, t], el[i, t], phih[i], phil[i])
                    p_end = _exp_or_zero(_dd_diff(xh, xl, lh, ll))
                if p_end > 0.0:
                    for j in range(k):
                        if s > 0.0:
                            trans[i, j] += p_end * transmat[i, j] * weights[j] / s
                        elif transmat[i, j] > 0 and nxh[j] > NEG_INF:
                            xh, xl = _dd_add(eh[i, t], el[i, t], nxh[j], nxl[j])
                            trans[i, j] += _exp_or_zero(_dd_diff(xh, xl, lh, ll) + log_a[i, j])
                g = gamma[t + 1, i] + p_end - start_next[i]
                gamma[t, i] = g if g > 0.0 else 0.0
        for j in range(k):
            psih[j, t], psil[j, t] = _dd_add(phih[j], phil[j], ch[j, t + 1], cl[j, t + 1])
            a = t + lo[j] - 1
            b = min(t + hi[j] - 1, n - 2)
            rh, rl = NEG_INF, 0.0
            if a <= b:
                _enter(psih, psil, lin_b, j, a, b, a, ref_b)
                rh, rl = _window_log_sum(psih, psil, lin_b, pmf, j, a, b, -t, 1, ref_b)
            d_last = n - t                     # the duration of a segment that starts at t and ends at n-1
            w = 0.0
            if d_last <= dm:
                w = survivor[j, d_last - 1] if censored else pmf[j, d_last - 1]
            lah, lal = NEG_INF, 0.0
            if w > 0.0:
                lah, lal = _dd_add(ch[j, n], cl[j, n], _log(w), 0.0)
            xh, xl = _lse_pair(rh, rl, lah, lal)
            psh, psl = _dd_add(xh, xl, -ch[j, t], -cl[j, t])        # log phi*_t(j)
            p_start = 0.0
            if sh[j, t] > NEG_INF and psh > NEG_INF:
                xh, xl = _dd_add(sh[j, t], sl[j, t], psh, psl)
                p_start = _exp_or_zero(_dd_diff(xh, xl, lh, ll))
                if t == 0:
                    bh_, bl_ = _lse_pair(bh_, bl_, xh, xl)
                if rh > NEG_INF:
                    xh, xl = _dd_add(qh[j, t], ql[j, t], ref_b[j, 0], ref_b[j, 1])
                    z = _dd_diff(xh, xl, lh, ll)
                    f = 0.0 if z <= EXP_ZERO else _exp(z)     # exp rounds to 0 there, by a slow path
                    if f > 0.0:
                        cut = 1e-300 / f               # smaller terms are dropped (< 1e-300 each)
                        for e in range(a, b + 1):
                            pl = pmf[j, e - t] * lin_b[j, e]
                            if pl > cut:
                                dur[j, e - t] += f * pl
                if w > 0.0:
                    xh, xl = _dd_add(qh[j, t], ql[j, t], ch[j, n], cl[j, n])
                    g = _exp_or_zero(_dd_diff(xh, xl, lh, ll))
                    if censored:
                        cens[j, d_last - 1] += g
                    else:
                        dur[j, d_last - 1] += g * w
            if t == 0:
                start[j] = p_start
            start_next[j] = p_start
            nxh[j], nxl[j] = psh, psl
    if censored:
        for j in range(k):
            run = 0.0
            for d in range(dm):
                run += cens[j, d]
                dur[j, d] += pmf[j, d] * run
    return gamma, start, trans, dur, lh + ll, bh_ + bl_, 0


def _hsmm_em_batch(log_b, offsets, startprob, transmat, pmf, survivor, lo, hi, censored):
    """:func:`_hsmm_em_loops` over the sequences ``log_b[offsets[m]:offsets[m + 1]]`` of the stacked
    (N, K) log-densities, in one call (compiled without the GIL, so that threads can share an E-step).

    Returns gamma (N, K) stacked as log_b, and per sequence start (M, K), trans (M, K, K),
    durations (M, K, dmax), the log-likelihood (M,) and the status (M,) of :func:`_hsmm_em_loops`.
    """
    n_seq = len(offsets) - 1
    k = log_b.shape[1]
    dm = pmf.shape[1]
    gamma = np.zeros(log_b.shape)
    start = np.zeros((n_seq, k))
    trans = np.zeros((n_seq, k, k))
    dur = np.zeros((n_seq, k, dm))
    ll = np.zeros(n_seq)
    status = np.zeros(n_seq, dtype=np.int64)
    for m in range(n_seq):
        a, b = offsets[m], offsets[m + 1]
        g, st, tr, du, lh, _, code = hsmm_em_pass(log_b[a:b], startprob, transmat, pmf, survivor, lo, hi, censored)
        gamma[a:b] = g
        start[m], trans[m], dur[m], ll[m], status[m] = st, tr, du, lh, code
    return gamma, start, trans, dur, ll, status


def _hmm_em_loops(log_b, startprob, transmat):
    """E-step statistics of one sequence under an HMM, in per-step normalized log space.

    Each sample's largest log-density is taken out first (the posteriors do not depend on it), and
    the forward and backward variables are renormalized to a zero maximum at every step.

    Returns gamma (N, K), xi summed over time (K, K), the log-likelihood and a status (0 ok,
    1 the sequence is impossible under the model).
    """
    n, k = log_b.shape
    log_a = np.empty((k, k))
    for i in range(k):
        for j in range(k):
            log_a[i, j] = _log(transmat[i, j]) if transmat[i, j] > 0 else NEG_INF
    lb = np.empty((n, k))
    la = np.empty((n, k))              # log alpha_t, its maximum taken out at every step
    lbe = np.empty((n, k))             # log beta_t, likewise
    gamma = np.empty((n, k))
    xi = np.zeros((k, k))
    weights = np.empty(k)
    zero = np.zeros(k)
    llh, lll = 0.0, 0.0
    for t in range(n):
        top = NEG_INF
        for j in range(k):
            if log_b[t, j] > top:
                top = log_b[t, j]
        llh, lll = _dd_add(llh, lll, top, 0.0)
        for j in range(k):
            lb[t, j] = log_b[t, j] - top
    m = 0
    for t in range(n):
        for j in range(k):
            if t == 0:
                prior = _log(startprob[j]) if startprob[j] > 0 else NEG_INF
            else:
                prior = _mix_log(la[t - 1], zero, m, weights, True, log_a, j, transmat, k)[0]
            la[t, j] = prior + lb[t, j]
        m = _largest(la[t], k)
        top = la[t, m]
        if top == NEG_INF:
            return gamma, xi, NEG_INF, 1
        llh, lll = _dd_add(llh, lll, top, 0.0)
        for j in range(k):
            la[t, j] -= top
            weights[j] = _exp_or_zero(la[t, j])
    total = 0.0
    for j in range(k):
        total += weights[j]
    llh, lll = _dd_add(llh, lll, _log(total), 0.0)
    nxt = np.empty(k)
    scaled = np.zeros(k)
    for t in range(n - 1, -1, -1):
        if t == n - 1:
            for i in range(k):
                lbe[t, i] = 0.0
        else:
            for j in range(k):
                nxt[j] = lb[t + 1, j] + lbe[t + 1, j]
            m = _largest(nxt, k)
            for j in range(k):
                weights[j] = _exp_or_zero(nxt[j] - nxt[m])
            for i in range(k):
                lbe[t, i], _, scaled[i] = _mix_log(nxt, zero, m, weights, False, log_a, i, transmat, k)
        m = _largest(la[t] + lbe[t], k)
        top = la[t, m] + lbe[t, m]
        z = 0.0
        for i in range(k):
            gamma[t, i] = _exp_or_zero(la[t, i] + lbe[t, i] - top)
            z += gamma[t, i]
        for i in range(k):
            gamma[t, i] /= z
        if t < n - 1:
            # xi_t(i, j) = gamma_t(i) a_ij b_{t+1}(j) beta_{t+1}(j) / beta_t(i)
            for i in range(k):
                if gamma[t, i] > 0.0:
                    for j in range(k):
                        if scaled[i] > 0.0:
                            xi[i, j] += gamma[t, i] * transmat[i, j] * weights[j] / scaled[i]
                        elif transmat[i, j] > 0 and nxt[j] > NEG_INF:
                            xi[i, j] += gamma[t, i] * _exp_or_zero(log_a[i, j] + nxt[j] - lbe[t, i])
            top = lbe[t, _largest(lbe[t], k)]
            for i in range(k):
                lbe[t, i] -= top
    return gamma, xi, llh + lll, 0


def _no_refcounts(function):
    """``njit`` without numba's reference counting, for a helper that takes arrays and makes none:
    a counted call increments and decrements its arrays' counts atomically (half of the E-step
    kernel's time under perf). A numba without the option compiles it as usual."""
    from numba.core.cpu import CPUTargetOptions
    return njit(cache=True, **({"_nrt": False} if hasattr(CPUTargetOptions, "_nrt") else {}))(function)


if HAVE_NUMBA:
    _dd_add = njit(cache=True)(_dd_add)
    _dd_diff = njit(cache=True)(_dd_diff)
    _exp_or_zero = njit(cache=True)(_exp_or_zero)
    _lse_pair = njit(cache=True)(_lse_pair)
    _enter = _no_refcounts(_enter)
    _window_log_sum = _no_refcounts(_window_log_sum)
    _mix_log = _no_refcounts(_mix_log)
    _largest = _no_refcounts(_largest)
    hsmm_em_pass = njit(cache=True, nogil=True)(_hsmm_em_loops)
    hsmm_em_batch = njit(cache=True, nogil=True)(_hsmm_em_batch)
    hmm_em_pass = njit(cache=True)(_hmm_em_loops)
else:   # pragma: no cover
    hsmm_em_pass = hmm_em_pass = hsmm_em_batch = None
