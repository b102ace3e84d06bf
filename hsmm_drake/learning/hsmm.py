"""Explicit-duration hidden semi-Markov model with Gaussian outputs and Gaussian state durations.

The E-step (Yu 2010, Guedon 2003) works on segments: the forward pass keeps the probabilities that a
segment of each state starts and ends at each sample, the backward pass the same given the future,
and the cumulative log-likelihood of each state gives every segment's emission product. Duration
counts, transitions and state posteriors all follow from these O(N K) numbers, so no
(N, K, dmax) lattice is stored. Both passes work in log space with exact rescaled sums and keep the
growing log-values as double-doubles (``_kernels.hsmm_em_pass``, compiled; ``forward_backward_numpy``
its numpy twin), so the posteriors are exact to rounding for any finite input, however far from the
model.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.optimize import minimize

from .. import _kernels, _validate
from ._checks import (MAX_DMAX, MAX_FILTER, check_demonstrations, check_duration_parameters, check_fitted,
                      check_log_densities, check_positive, check_probability_vector, check_transmat)
from ._em import TOL, EMEstimator, free_probabilities
from . import _threads
from ._estep_numpy import forward_backward_numpy
from .gaussian import GaussianSet, check_gaussians, gaussians_of
from .hmm import GaussianHMM, initialize_gaussians_and_start, normalized_rows, update_gaussians
from .init import left_to_right_transmat, mean_bin_length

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


class DurationTables:
    """A duration pmf prepared for the compiled E-step: its support and survivor function.

    ``lo[j]..hi[j]`` are the first and last durations (1-based) with p_j(d) > 0. ``fast`` says
    whether the compiled kernel's preconditions hold: each row positive on lo..hi with its smallest
    positive value at least 1e-200 times its largest (true of every ``gaussian_duration_pmf``);
    otherwise the log-space lattice is used.
    """

    def __init__(self, pmf):
        pmf = np.ascontiguousarray(pmf, dtype=float)
        if pmf.ndim != 2 or not np.all(np.isfinite(pmf)) or np.any(pmf < 0):
            raise ValueError("the duration pmf must be a finite, non-negative (K, dmax) array")
        positive = pmf > 0
        if not np.all(positive.any(axis=1)):
            raise ValueError("every row of the duration pmf needs a positive entry")
        self.pmf = pmf
        self.lo = (positive.argmax(axis=1) + 1).astype(np.int64)
        self.hi = (pmf.shape[1] - positive[:, ::-1].argmax(axis=1)).astype(np.int64)
        smallest = np.where(positive, pmf, np.inf).min(axis=1)
        self.fast = bool(np.array_equal(positive.sum(axis=1), self.hi - self.lo + 1)
                         and np.all(smallest >= 1e-200 * pmf.max(axis=1)))
        self.survivor = np.ascontiguousarray(np.cumsum(pmf[:, ::-1], axis=1)[:, ::-1])


def forward_backward(log_b, startprob, transmat, pmf, right_censored: bool, tables: DurationTables | None = None):
    """E-step statistics of one sequence (compiled when numba is available).

    Args:
        log_b: (N, K) finite log emission densities.
        pmf: (K, dmax) duration probabilities p_i(d), d = 1..dmax.
        right_censored: if False the last segment ends exactly at the last sample.
        tables: ``DurationTables(pmf)``, when the caller has it already.

    Returns:
        dict with gamma (N, K) smoothed state posteriors, start (K,) and trans (K, K) expected
        segment starts and transitions, durations (K, dmax) expected segment-duration counts, the
        log-likelihood and the log-likelihood as the backward pass recomputes it (a check). Memory
        is O(N K + K dmax); the posteriors are exact to rounding for any finite log_b; time is
        O(N K (K + support of the durations)).

    Raises:
        FloatingPointError: the sequence is impossible under the model.
    """
    log_b = check_log_densities(log_b)
    tables = tables if tables is not None else DurationTables(pmf)
    if _kernels.hsmm_em_pass is not None and tables.fast:
        gamma, start, trans, dur, ll, ll_back, status = _kernels.hsmm_em_pass(
            log_b, np.ascontiguousarray(startprob, dtype=float), np.ascontiguousarray(transmat, dtype=float),
            tables.pmf, tables.survivor, tables.lo, tables.hi, bool(right_censored))
        if status == 1:
            raise FloatingPointError(_IMPOSSIBLE[bool(right_censored)])
        if status == 0:
            return {"gamma": gamma, "start": start, "trans": trans, "durations": dur,
                    "log_likelihood": float(ll), "log_likelihood_backward": float(ll_back)}
    return forward_backward_numpy(log_b, startprob, transmat, tables.pmf, right_censored)


def batch_statistics(sequences, gaussians: GaussianSet, startprob, transmat, tables: DurationTables,
                     right_censored: bool) -> list:
    """:func:`forward_backward` of every sequence (a list of (N_m, D)) under ``gaussians``, by the
    compiled kernel, the sequences shared among threads (:mod:`._threads`: the kernel and numpy's
    products run without the GIL; each sequence's numbers are those of a serial run): a list of
    their statistics, None for a sequence the kernel could not take (the caller then runs
    :func:`forward_backward` on it), all None without the kernel."""
    if _kernels.hsmm_em_batch is None or not tables.fast:
        return [None] * len(sequences)
    startprob = np.ascontiguousarray(startprob, dtype=float)
    transmat = np.ascontiguousarray(transmat, dtype=float)

    def run(indices):
        log_b = np.vstack([check_log_densities(gaussians.log_pdf(sequences[i])) for i in indices])
        offsets = np.concatenate([[0], np.cumsum([len(sequences[i]) for i in indices])]).astype(np.int64)
        gamma, start, trans, dur, ll, status = _kernels.hsmm_em_batch(
            log_b, offsets, startprob, transmat, tables.pmf, tables.survivor, tables.lo, tables.hi,
            bool(right_censored))
        return [None if status[m] != 0 else
                {"gamma": gamma[offsets[m]:offsets[m + 1]], "start": start[m], "trans": trans[m],
                 "durations": dur[m], "log_likelihood": float(ll[m])} for m in range(len(indices))]

    parts = _threads.map_in_threads(run, _threads.chunks([len(x) for x in sequences], _threads.n_threads()))
    return [s for part in parts for s in part]


_IMPOSSIBLE = {False: "no segment can end at the last sample",
               True: "no segmentation with durations up to dmax explains every sample"}


class GaussianHSMM(EMEstimator):
    """Hidden semi-Markov model: Gaussian outputs, Gaussian state durations, zero-diagonal transitions.

    Durations are in samples (steps): p_i(d) = N(d; duration_means_[i], duration_vars_[i]) on
    d = 1..dmax, renormalized. A state whose transmat row is all zero is terminal (the end of a
    left-right model).

    Args:
        n_states: number of states K.
        dmax: the longest duration, in steps: the domain d = 1..dmax of every duration pmf, and the
            horizon of the online filters (``dmax_``). None: the paper's footnote 3 rule,
            ``ceil(3 * longest demonstration / K)``. A warning is given when a learned duration
            presses against it (mean + 3 sd > dmax_); refit with a larger dmax then. dmax costs
            neither memory nor time by itself: the E-step keeps O(N K + K dmax) numbers, and each
            state's sums run only over the durations its learned pmf makes possible
            (``duration_support_``, about mean +- 12 sd), so an E-step costs
            O(N K (K + support width)) whatever dmax is.
        left_to_right: start in state 0 and move one state on (the last state is terminal);
            otherwise every transition is allowed from the start.
        reg: covariance floor relative to the data's scale: every covariance gets
            ``reg * trace(Cov(data)) / D`` on its diagonal (``covariance_floor_``, in the data's
            units^2), so the same data in other units gives the same states.
        reg_scale: None (the data's scale, above) or a number s: the floor is ``reg * s``
            (``reg_scale=1.0``: reg is absolute, in the data's units^2).
        min_duration_var: lower bound on every duration variance (steps^2), so a duration never
            collapses. The duration M-step maximizes the expected log-likelihood of the truncated,
            discretized Gaussian (moment matching is tried first), so EM never decreases it.
        right_censored: if True the last segment of a demonstration may continue past its end;
            by default a demonstration ends with the end of a segment.
        n_iter, tol: EM stops after n_iter iterations or when the log-likelihood changes by less
            than tol per sample.
        params / init_params: as for GaussianHMM, plus 'd' for the durations.

    Attributes (after ``fit``): startprob_, transmat_, means_, covars_, duration_means_,
    duration_vars_, dmax_; covariance_floor_ (what reg added to every covariance, units^2);
    duration_support_ ((K, 2) the shortest and longest durations with a positive probability: the
    E-step's truncation); monitor_, n_iter_, converged_ (the EM run); mean_length_.
    ``n_parameters()`` (for ``bic``/``aic``) counts the free parameters EM learns: per state D means,
    D (D + 1) / 2 covariances and 2 duration parameters, plus the positive start and transition
    probabilities less one per row (a left-right model has none).
    """

    _letters = "stmcd"
    _name = "HSMM"

    def __init__(self, n_states: int, dmax: int | None = None, left_to_right: bool = True, reg: float = 1e-6,
                 reg_scale: float | None = None, min_duration_var: float = 0.5, right_censored: bool = False,
                 n_iter: int = 300, tol: float = TOL, params: str = "stmcd", init_params: str = "stmcd"):
        self.n_states, self.dmax, self.left_to_right = n_states, dmax, left_to_right
        self.reg, self.reg_scale = reg, reg_scale
        self.min_duration_var, self.right_censored = min_duration_var, right_censored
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
        model.duration_means_, model.duration_vars_ = check_duration_parameters(duration_means, duration_vars, k)
        model.dmax_ = int(dmax)
        return model

    # -- derived quantities -------------------------------------------------------------------
    @property
    def gaussians(self) -> GaussianSet:
        check_fitted(self)
        return gaussians_of(self)

    def duration_pmf(self, dmax: int | None = None, scale: float = 1.0) -> np.ndarray:
        """(K, dmax) duration probabilities; ``scale`` converts the learned steps to other steps."""
        check_fitted(self)
        return gaussian_duration_pmf(self.duration_means_, self.duration_vars_, dmax or self.dmax_, scale)

    @property
    def terminal_states(self) -> np.ndarray:
        return np.flatnonzero(self.transmat_.sum(axis=1) == 0)

    def expected_length(self) -> float:
        """Expected number of steps from the start to the end of a terminal state's segment."""
        check_fitted(self)
        k = self.n_states
        if len(self.terminal_states) == 0:
            raise ValueError("the expected length is undefined: the HSMM has no terminal state (a zero transmat row)")
        visits = np.linalg.solve((np.eye(k) - self.transmat_).T, self.startprob_)
        return float(visits @ self.duration_means_)

    def to_hmm(self) -> GaussianHMM:
        """The HMM with the same Gaussians whose geometric durations have the same means.

        a_ii = 1 - 1/mu_i and a_ij = (1/mu_i) a_ij^HSMM; a terminal state becomes absorbing. This is
        how the HMM and tHMM weightings share the HSMM's output Gaussians and timing.
        """
        check_fitted(self)
        leave = 1.0 / np.maximum(self.duration_means_, 1.0)
        a = leave[:, None] * self.transmat_
        terminal = self.transmat_.sum(axis=1) == 0
        np.fill_diagonal(a, np.where(terminal, 1.0, 1.0 - leave))
        return GaussianHMM.from_params(self.startprob_, a, self.means_, self.covars_, reg=self.reg,
                                       reg_scale=self.reg_scale)

    # -- public API ---------------------------------------------------------------------------
    def fit(self, demos) -> "GaussianHSMM":
        k, n_iter, tol = self._check_settings()
        self.min_duration_var = check_positive("min_duration_var", self.min_duration_var)
        self._check_dmax()
        demos = check_demonstrations(demos, n_states=k)
        self.dmax_ = int(self.dmax) if self.dmax is not None else default_dmax([len(x) for x in demos], k)
        self._set_covariance_floor(demos)
        self._initialize(demos, k)
        self._run_em(demos, n_iter, tol)
        tables = DurationTables(self.duration_pmf())
        self.duration_support_ = np.column_stack([tables.lo, tables.hi])
        self._warn_if_durations_press_dmax()
        return self

    def _em_iteration(self, demos) -> float:
        stats, ll = self._e_step(demos)
        self._m_step(stats, demos)
        return ll

    def score(self, demos) -> float:
        """Total log-likelihood of the demonstrations."""
        check_fitted(self)
        demos = check_demonstrations(demos, n_dims=self.means_.shape[1])
        return self._e_step(demos)[1]

    def predict_proba(self, X) -> np.ndarray:
        """Smoothed state posteriors (N, K) of one sequence (exact for any finite input)."""
        check_fitted(self)
        X = check_demonstrations([X], n_dims=self.means_.shape[1])[0]
        return self._sequence_stats(self.gaussians.log_pdf(X), DurationTables(self.duration_pmf()))["gamma"]

    def predict_proba_all(self, sequences) -> list[np.ndarray]:
        """``[predict_proba(X) for X in sequences]``, the sequences shared among threads."""
        check_fitted(self)
        sequences = check_demonstrations(sequences, n_dims=self.means_.shape[1])
        return [s["gamma"] for s in self._all_sequence_stats(sequences, self.gaussians,
                                                             DurationTables(self.duration_pmf()))]

    def _free_parameters(self) -> dict:
        return {"s": free_probabilities(self.startprob_), "t": free_probabilities(self.transmat_),
                "d": 2 * self.n_states, **self._gaussian_parameters()}

    def sample(self, n_samples: int | None = None, random_state=None) -> tuple[np.ndarray, np.ndarray]:
        """Draw one sequence: observations (N, D) and states (N,).

        With ``n_samples=None`` the sequence runs until the segment of a terminal state ends;
        otherwise it is cut at n_samples (a terminal state then renews its segment).
        """
        check_fitted(self)
        if n_samples is not None:
            n_samples = _validate.integer("n_samples", n_samples, low=1, high=100_000_000)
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
        if self.dmax is not None and (self.dmax > MAX_DMAX or self.n_states * self.dmax > MAX_FILTER):
            raise ValueError(f"dmax must be <= {MAX_DMAX} with n_states * dmax <= {MAX_FILTER}, got {self.dmax}")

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

    def _sequence_stats(self, log_b, tables):
        censored = self.right_censored
        for attempt in (censored, True):
            try:
                return forward_backward(log_b, self.startprob_, self.transmat_, tables.pmf, attempt, tables)
            except FloatingPointError as err:
                if attempt:
                    raise ValueError(f"a demonstration is impossible under the HSMM ({err}); increase dmax") from None
            warnings.warn("a demonstration cannot end with a segment under the current model; "
                          "treating it as right-censored", RuntimeWarning)

    def _all_sequence_stats(self, sequences, gaussians, tables) -> list[dict]:
        """:meth:`_sequence_stats` of every sequence, by the threaded batch where it can."""
        batch = batch_statistics(sequences, gaussians, self.startprob_, self.transmat_, tables, self.right_censored)
        return [self._sequence_stats(gaussians.log_pdf(x), tables) if s is None else s
                for x, s in zip(sequences, batch)]

    def _e_step(self, demos):
        gaussians, tables = self.gaussians, DurationTables(self.duration_pmf())
        k = self.n_states
        stats = {"start": np.zeros(k), "trans": np.zeros((k, k)), "durations": np.zeros((k, self.dmax_)),
                 "gamma": []}
        total = 0.0
        for s in self._all_sequence_stats(demos, gaussians, tables):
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
    top = logp.max()
    return float(counts @ (logp - top - np.log(np.exp(logp - top).sum())))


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


