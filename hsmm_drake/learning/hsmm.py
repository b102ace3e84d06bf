"""Explicit-duration hidden semi-Markov model with Gaussian outputs and Gaussian state durations.

EM runs forward-backward over (state, remaining duration), as in Yu (2010): the expanded chain is
exact for durations d = 1..dmax, and every step is rescaled so long sequences cannot underflow.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.optimize import minimize
from scipy.special import logsumexp

from .. import _kernels
from ._checks import check_demonstrations, check_positive, check_probability_vector, check_transmat
from ._em import EMEstimator
from .gaussian import GaussianSet, check_gaussians
from .hmm import GaussianHMM, initialize_gaussians_and_start, normalized_rows, update_gaussians
from .init import left_to_right_transmat, mean_bin_length

_MAX_EXP = 700.0
PMF_FLOOR = 1e-30   # duration probabilities below PMF_FLOOR * max are set to zero (no subnormals)


def default_dmax(lengths, n_states: int) -> int:
    """The paper's footnote 3: 3 x (longest demonstration length / K), rounded up."""
    return max(1, math.ceil(3.0 * max(lengths) / n_states))


def gaussian_duration_pmf(means, variances, dmax: int, scale: float = 1.0) -> np.ndarray:
    """p_i(d) proportional to N(d; scale*mu_i, scale^2*sigma_i^2) on d = 1..dmax, each row summing to 1."""
    d = np.arange(1, dmax + 1, dtype=float)
    mu = scale * np.asarray(means, dtype=float)[:, None]
    var = scale**2 * np.asarray(variances, dtype=float)[:, None]
    logp = -0.5 * (d[None, :] - mu) ** 2 / var
    p = np.exp(logp - logp.max(axis=1, keepdims=True))
    p[p < PMF_FLOOR] = 0.0
    return p / p.sum(axis=1, keepdims=True)


def forward_backward(log_b, startprob, transmat, pmf, right_censored: bool):
    """Forward-backward of one sequence (compiled when numba is available); see forward_backward_numpy."""
    if _kernels.hsmm_forward_loops is None:
        return forward_backward_numpy(log_b, startprob, transmat, pmf, right_censored)
    log_b, pmf = np.ascontiguousarray(log_b), np.ascontiguousarray(pmf)
    transmat = np.ascontiguousarray(transmat)
    filt, scaled_b, start, log_c, bad = _kernels.hsmm_forward_loops(log_b, startprob, transmat, pmf, right_censored)
    if bad >= 0:
        raise FloatingPointError(f"the sequence is impossible under the model at sample {bad}")
    gamma, seg_start, durations, end = _kernels.hsmm_backward_loops(filt, scaled_b, start, transmat, pmf,
                                                                    right_censored)
    return _expected_counts(filt, gamma, seg_start, durations, startprob, transmat, pmf, end, log_c)


def _expected_counts(filt, gamma, seg_start, durations, startprob, transmat, pmf, end, log_c):
    """The E-step's statistics from the (unnormalized by ``end``) forward-backward quantities."""
    if end <= 0.0:
        raise FloatingPointError("no segment can end at the last sample")
    return {
        "gamma": gamma / end,
        "start": startprob * seg_start[0] / end,
        "trans": transmat * (filt[:-1, :, 0].T @ seg_start[1:]) / end,
        "durations": durations * pmf / end,
        "log_likelihood": float(log_c + math.log(end)),
    }


def forward_backward_numpy(log_b, startprob, transmat, pmf, right_censored: bool):
    """Forward-backward of one sequence on the (state, remaining duration) chain.

    Args:
        log_b: (N, K) log emission densities.
        pmf: (K, dmax) duration probabilities p_i(d), d = 1..dmax.
        right_censored: if False the last segment ends exactly at the last sample.

    Returns:
        dict with gamma (N, K), start (K,), trans (K, K), durations (K, dmax) expected counts and
        the log-likelihood.
    """
    n, k = log_b.shape
    dmax = pmf.shape[1]
    filt = np.empty((n, k, dmax))
    scaled_b = np.empty((n, k))        # N_i(x_t) / c_t
    start = np.empty((n, k))           # probability that a segment of i starts at t
    log_c = np.empty(n)
    start[0] = startprob
    pred = startprob[:, None] * pmf
    with np.errstate(divide="ignore"):
        for t in range(n):
            u = np.log(pred.sum(axis=1)) + log_b[t]
            m = u.max()
            if not np.isfinite(m):
                raise FloatingPointError(f"the sequence is impossible under the model at sample {t}")
            e = np.exp(np.minimum(log_b[t] - m, _MAX_EXP))
            f = e[:, None] * pred
            z = f.sum()
            f /= z
            filt[t] = f
            scaled_b[t] = e / z
            log_c[t] = m + np.log(z)
            s = f[:, 0] @ transmat
            if t + 1 < n:
                start[t + 1] = s
                pred = s[:, None] * pmf
                pred[:, :-1] += f[:, 1:]

    bwd = np.ones((k, dmax)) if right_censored else np.eye(1, dmax).repeat(k, axis=0)
    end = float((filt[-1] * bwd).sum())
    if end <= 0.0:
        raise FloatingPointError("no segment can end at the last sample")
    gamma = np.empty((n, k))
    seg_start = np.empty((n, k))       # sum_d p_j(d) g_t(j, d): weight of starting j at t
    durations = np.zeros((k, dmax))
    for t in range(n - 1, -1, -1):
        gamma[t] = (filt[t] * bwd).sum(axis=1)
        g = scaled_b[t][:, None] * bwd
        durations += start[t][:, None] * g
        seg_start[t] = (pmf * g).sum(axis=1)
        if t > 0:
            bwd = np.empty((k, dmax))
            bwd[:, 1:] = g[:, :-1]
            bwd[:, 0] = transmat @ seg_start[t]
    return _expected_counts(filt, gamma, seg_start, durations, startprob, transmat, pmf, end, log_c.sum())


class GaussianHSMM(EMEstimator):
    """Hidden semi-Markov model: Gaussian outputs, Gaussian state durations, zero-diagonal transitions.

    Durations are in samples (steps): p_i(d) = N(d; duration_means_[i], duration_vars_[i]) on
    d = 1..dmax, renormalized. A state whose transmat row is all zero is terminal (the end of a
    left-right model).

    Args:
        n_states: number of states K.
        dmax: longest duration, in steps. None: the paper's footnote 3 rule,
            ``ceil(3 * longest demonstration / K)``. A warning is given when a learned duration
            presses against it (mean + 3 sd > dmax).
        left_to_right: start in state 0 and move one state on (the last state is terminal);
            otherwise every transition is allowed from the start.
        reg: added to the diagonal of every covariance.
        min_duration_var: lower bound on every duration variance (steps^2), so a duration never
            collapses. The duration M-step maximizes the expected log-likelihood of the truncated,
            discretized Gaussian (moment matching is tried first), so EM never decreases it.
        right_censored: if True the last segment of a demonstration may continue past its end;
            by default a demonstration ends with the end of a segment.
        n_iter, tol: EM stops after n_iter iterations or when the log-likelihood changes by < tol.
        params / init_params: as for GaussianHMM, plus 'd' for the durations.
    """

    _letters = "stmcd"
    _name = "HSMM"

    def __init__(self, n_states: int, dmax: int | None = None, left_to_right: bool = True, reg: float = 1e-6,
                 min_duration_var: float = 0.5, right_censored: bool = False, n_iter: int = 100, tol: float = 1e-4,
                 params: str = "stmcd", init_params: str = "stmcd"):
        self.n_states, self.dmax, self.left_to_right = n_states, dmax, left_to_right
        self.reg, self.min_duration_var, self.right_censored = reg, min_duration_var, right_censored
        self.n_iter, self.tol, self.params, self.init_params = n_iter, tol, params, init_params

    @classmethod
    def from_params(cls, startprob, transmat, means, covars, duration_means, duration_vars, dmax: int,
                    **kwargs) -> "GaussianHSMM":
        means, covars = check_gaussians(means, covars)
        k = means.shape[0]
        model = cls(k, dmax=dmax, **kwargs)
        model._check_dmax()
        model.startprob_ = check_probability_vector("startprob", startprob, k)
        model.transmat_ = check_transmat(transmat, k, zero_diagonal=True)
        model.means_, model.covars_ = means.copy(), covars.copy()
        model.duration_means_ = _check_duration("duration_means", duration_means, k, positive=False)
        model.duration_vars_ = _check_duration("duration_vars", duration_vars, k, positive=True)
        model.dmax_ = int(dmax)
        return model

    # -- derived quantities -------------------------------------------------------------------
    @property
    def gaussians(self) -> GaussianSet:
        return GaussianSet(self.means_, self.covars_)

    def duration_pmf(self, dmax: int | None = None, scale: float = 1.0) -> np.ndarray:
        """(K, dmax) duration probabilities; ``scale`` converts the learned steps to other steps."""
        return gaussian_duration_pmf(self.duration_means_, self.duration_vars_, dmax or self.dmax_, scale)

    @property
    def terminal_states(self) -> np.ndarray:
        return np.flatnonzero(self.transmat_.sum(axis=1) == 0)

    def expected_length(self) -> float:
        """Expected number of steps from the start to the end of a terminal state's segment."""
        k = self.n_states
        visits = np.linalg.solve((np.eye(k) - self.transmat_).T, self.startprob_)
        return float(visits @ self.duration_means_)

    def to_hmm(self) -> GaussianHMM:
        """The HMM with the same Gaussians whose geometric durations have the same means.

        a_ii = 1 - 1/mu_i and a_ij = (1/mu_i) a_ij^HSMM; a terminal state becomes absorbing. This is
        how the HMM and tHMM weightings share the HSMM's output Gaussians and timing.
        """
        leave = 1.0 / np.maximum(self.duration_means_, 1.0)
        a = leave[:, None] * self.transmat_
        terminal = self.transmat_.sum(axis=1) == 0
        np.fill_diagonal(a, np.where(terminal, 1.0, 1.0 - leave))
        return GaussianHMM.from_params(self.startprob_, a, self.means_, self.covars_, reg=self.reg)

    # -- public API ---------------------------------------------------------------------------
    def fit(self, demos) -> "GaussianHSMM":
        k, n_iter, tol = self._check_settings()
        self.min_duration_var = check_positive("min_duration_var", self.min_duration_var)
        self._check_dmax()
        demos = check_demonstrations(demos, n_states=k)
        self.dmax_ = int(self.dmax) if self.dmax is not None else default_dmax([len(x) for x in demos], k)
        self._initialize(demos, k)
        self._run_em(demos, n_iter, tol)
        self._warn_if_durations_press_dmax()
        return self

    def _em_iteration(self, demos) -> float:
        stats, ll = self._e_step(demos)
        self._m_step(stats, demos)
        return ll

    def score(self, demos) -> float:
        """Total log-likelihood of the demonstrations."""
        demos = check_demonstrations(demos, n_dims=self.means_.shape[1])
        return self._e_step(demos)[1]

    def predict_proba(self, X) -> np.ndarray:
        """Smoothed state posteriors (N, K) of one sequence."""
        X = check_demonstrations([X], n_dims=self.means_.shape[1])[0]
        return self._sequence_stats(X, self.gaussians, self.duration_pmf())["gamma"]

    def sample(self, n_samples: int | None = None, random_state=None) -> tuple[np.ndarray, np.ndarray]:
        """Draw one sequence: observations (N, D) and states (N,).

        With ``n_samples=None`` the sequence runs until the segment of a terminal state ends;
        otherwise it is cut at n_samples (a terminal state then renews its segment).
        """
        rng = np.random.default_rng(random_state)
        if n_samples is None and len(self.terminal_states) == 0:
            raise ValueError("n_samples=None needs a terminal state (a zero transmat row)")
        pmf = self.duration_pmf()
        limit = n_samples if n_samples is not None else 1_000_000
        states: list[int] = []
        s = rng.choice(self.n_states, p=self.startprob_)
        while len(states) < limit:
            states.extend([s] * (1 + rng.choice(self.dmax_, p=pmf[s])))
            row = self.transmat_[s]
            if row.sum() == 0:
                if n_samples is None:
                    break
                continue
            s = rng.choice(self.n_states, p=row)
        states_arr = np.asarray(states[:limit])
        chol = np.linalg.cholesky(self.covars_)
        noise = rng.standard_normal((len(states_arr), self.means_.shape[1]))
        X = self.means_[states_arr] + np.einsum("nij,nj->ni", chol[states_arr], noise)
        return X, states_arr

    # -- EM -----------------------------------------------------------------------------------
    def _check_dmax(self):
        if self.dmax is not None and (isinstance(self.dmax, bool) or not isinstance(self.dmax, (int, np.integer))
                                      or self.dmax < 1):
            raise ValueError(f"dmax must be an integer >= 1 or None, got {self.dmax!r}")

    def _initialize(self, demos, k):
        initialize_gaussians_and_start(self, demos, k)
        bin_len = mean_bin_length(demos, k)
        if "t" in self.init_params:
            if self.left_to_right or k == 1:
                self.transmat_ = left_to_right_transmat(k, stay=None)
            else:
                self.transmat_ = (np.ones((k, k)) - np.eye(k)) / (k - 1)
        if "d" in self.init_params:
            self.duration_means_ = np.full(k, bin_len)
            self.duration_vars_ = np.full(k, max((0.5 * bin_len) ** 2, self.min_duration_var))
        self._require(("startprob_", "transmat_", "means_", "covars_", "duration_means_", "duration_vars_"))

    def _sequence_stats(self, x, gaussians, pmf):
        try:
            return forward_backward(gaussians.log_pdf(x), self.startprob_, self.transmat_, pmf, self.right_censored)
        except FloatingPointError as err:
            if self.right_censored or "end at the last" not in str(err):
                raise ValueError(f"a demonstration is impossible under the HSMM ({err}); increase dmax") from None
            warnings.warn("a demonstration cannot end with a segment under the current model; "
                          "treating it as right-censored", RuntimeWarning)
            return forward_backward(gaussians.log_pdf(x), self.startprob_, self.transmat_, pmf, True)

    def _e_step(self, demos):
        gaussians, pmf = self.gaussians, self.duration_pmf()
        k = self.n_states
        stats = {"start": np.zeros(k), "trans": np.zeros((k, k)), "durations": np.zeros((k, self.dmax_)),
                 "gamma": []}
        total = 0.0
        for x in demos:
            s = self._sequence_stats(x, gaussians, pmf)
            for key in ("start", "trans", "durations"):
                stats[key] += s[key]
            stats["gamma"].append(s["gamma"])
            total += s["log_likelihood"]
        return stats, float(total)

    def _m_step(self, stats, demos):
        if "s" in self.params:
            self.startprob_ = stats["start"] / stats["start"].sum()
        if "t" in self.params:
            self.transmat_ = normalized_rows(stats["trans"], self.transmat_)
        if "d" in self.params:
            w = stats["durations"]
            for i in np.flatnonzero(w.sum(axis=1) > 1e-10):
                self.duration_means_[i], self.duration_vars_[i] = fit_duration(
                    w[i], self.duration_means_[i], self.duration_vars_[i], self.min_duration_var)
        update_gaussians(self, np.vstack(demos), np.vstack(stats["gamma"]))

    def _warn_if_durations_press_dmax(self):
        top = self.duration_means_ + 3.0 * np.sqrt(self.duration_vars_)
        bad = np.flatnonzero(top > self.dmax_)
        if len(bad):
            warnings.warn(f"learned durations of states {bad.tolist()} (mean + 3 sd up to {top[bad].max():.1f} steps) "
                          f"press against dmax={self.dmax_}; refit with a larger dmax", RuntimeWarning)


def _duration_objective(counts, mean, var):
    """sum_d counts(d) log p(d) for the truncated, discretized Gaussian p (exact, no floor)."""
    d = np.arange(1, len(counts) + 1)
    logp = -0.5 * (d - mean) ** 2 / var
    return float(counts @ (logp - logsumexp(logp)))


def fit_duration(counts, old_mean, old_var, min_var):
    """Duration M-step: the best of the old parameters, moment matching and a bounded search."""
    d = np.arange(1, len(counts) + 1)
    total = counts.sum()
    mean = counts @ d / total
    var = max(counts @ (d - mean) ** 2 / total, min_var)
    old = _duration_objective(counts, old_mean, old_var)
    new = _duration_objective(counts, mean, var)
    if new >= old:
        return mean, var
    res = minimize(lambda z: -_duration_objective(counts, z[0], np.exp(z[1])), [old_mean, np.log(old_var)],
                   method="L-BFGS-B", bounds=[(0.0, None), (np.log(min_var), None)], options={"maxiter": 20})
    if np.isfinite(res.fun) and -res.fun > old:
        return float(res.x[0]), float(np.exp(res.x[1]))
    return old_mean, old_var


def _check_duration(name, values, k, positive):
    v = np.asarray(values, dtype=float)
    if v.shape != (k,) or not np.all(np.isfinite(v)) or np.any(v <= 0 if positive else v < 0):
        raise ValueError(f"{name} must be {k} finite {'positive' if positive else 'non-negative'} numbers, got {values!r}")
    return v.copy()
