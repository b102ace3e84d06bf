"""The weighting mechanisms of the paper, eqs. (2)-(6), as online filters with one protocol.

Every mechanism has ``reset()``, ``step(x) -> h`` (K,) and ``run(X) -> H`` (N, K); the weights are
finite, non-negative and sum to 1 at every step. The filter's memory is a flat float vector so a
Drake system can keep it as discrete state: ``initial_state()`` and the pure
``advance(state, x) -> (new_state, h)`` (``step`` is ``advance`` on an internal state).

HSMM forms (option ``form``):
    "occupancy": the filtered probability of being in state i at step n (Yu-Kobayashi residual-duration
        recursion; exact on the (state, remaining duration) chain).
    "paper": eq. (5), the probability that a segment of state i ends at step n, with the first
        segment's term (sum over d up to n, starting from pi) so that the first segment need not end
        at n = 1. While no segment can end at n (all those probabilities are zero) the weights fall
        back to the occupancy.

A state with no outgoing transition (the end of a left-right model) renews its own segment in these
filters, so the weights stay on it once the movement is over.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import logsumexp

from . import _clock_kernel, _kernels, _validate
from .learning import GaussianHMM, GaussianHSMM, GaussianMixture
from .learning._checks import MAX_FILTER as _MAX_FILTER
from .learning.gaussian import GaussianSet

MECHANISMS = ("time", "gmm", "hmm", "thmm", "hsmm", "thsmm", "generalized", "timespace")
HSMM_FORMS = ("occupancy", "paper")
DEFAULT_HSMM_FORM = "occupancy"
_MAX_EXP = 700.0


def _normalize_log(u: np.ndarray) -> np.ndarray:
    """exp(u) / sum(exp(u)), computed without overflow; None if every entry is -inf or NaN."""
    m = np.max(u)
    if not np.isfinite(m):
        return None
    e = np.exp(u - m)
    return e / e.sum()


def _log(x):
    with np.errstate(divide="ignore"):
        return np.log(x)


def log_densities(gaussians: GaussianSet, x: np.ndarray) -> np.ndarray:
    """log N_i(x) for every state, usable for relative weighting at any finite x.

    Far from every Gaussian (|x| ~ 1e160) every quadratic form overflows and every log-density is
    -inf, which would make the weights 0/0. Then the limit of the weights as the point moves away is
    used instead: all the probability on the Mahalanobis-nearest state(s). The returned values are
    finite stand-ins with that ranking, ``-1e300 * q_i / q_min`` (q from scaled, overflow-free
    quadratic forms; a state farther by a factor above 1.8 gets -inf).
    """
    log_b = gaussians.log_pdf_one(x)
    if log_b[0] > -np.inf or log_b.max() > -np.inf:       # the first test is the per-step fast path
        return log_b
    diff = x[None, :] - gaussians.means
    scale = np.max(np.abs(diff), axis=1, keepdims=True)
    z = np.einsum("kij,kj->ki", gaussians._chol_inv, diff / scale)
    log_q = 2.0 * np.log(scale[:, 0]) + np.log(np.sum(z * z, axis=1))
    with np.errstate(over="ignore"):
        return -1e300 * np.exp(log_q - log_q.min())


def renewing_transmat(transmat: np.ndarray) -> np.ndarray:
    """The transition matrix in which a terminal state (zero row) transitions to itself."""
    a = np.array(transmat, dtype=float)
    terminal = a.sum(axis=1) == 0
    a[terminal, terminal] = 1.0
    return a


class Weighting:
    """Base class: the shared protocol. Subclasses implement ``initial_state`` and ``advance``."""

    name = ""

    def __init__(self, n_states: int, n_dims: int):
        self.n_states, self.n_dims = int(n_states), int(n_dims)
        self.reset()

    def initial_state(self) -> np.ndarray:
        raise NotImplementedError

    def advance(self, state: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def reset(self) -> None:
        self._state = self.initial_state()

    def check_position(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_dims,):
            raise ValueError(f"{self.name} weighting: position must have shape ({self.n_dims},), got {x.shape}")
        if not math.isfinite(x.sum()) and not np.all(np.isfinite(x)):
            raise ValueError(f"{self.name} weighting: position contains NaN or inf: {x}")
        return x

    def step(self, x) -> np.ndarray:
        """Advance the filter by one step at position x (D,) and return the weights h (K,)."""
        self._state, h = self.advance(self._state, self.check_position(x))
        return h

    def run(self, X) -> np.ndarray:
        """Reset, then step through the rows of X (N, D); returns H (N, K)."""
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.n_dims:
            raise ValueError(f"{self.name} weighting: trajectory must have shape (N, {self.n_dims}), got {X.shape}")
        self.reset()
        return np.array([self.step(x) for x in X]).reshape(len(X), self.n_states)


class TimeWeighting(Weighting):
    """Eq. (2): Gaussian kernels in time with centres equally spaced over ``n_steps``.

    Centres are mu_i = (i + 1/2) n_steps / K (steps, the first step being n = 1) and the standard
    deviation ``sigma`` defaults to half the spacing n_steps / K. Given ``centres`` (K,) (for
    example when each state is occupied in the demonstrations, :meth:`hsmm_drake.skill.Skill.fit`),
    the kernels sit there instead, with ``sigma`` a number or one per state.
    """

    name = "time"

    def __init__(self, n_states: int, n_dims: int, n_steps: float, sigma=None, centres=None):
        if not np.isfinite(n_steps) or n_steps <= 0:
            raise ValueError(f"time weighting: n_steps must be > 0, got {n_steps!r}")
        spacing = n_steps / n_states
        if centres is None:
            self.centres = (np.arange(n_states) + 0.5) * spacing
        else:
            self.centres = np.array(centres, dtype=float)
            if self.centres.shape != (n_states,) or not np.all(np.isfinite(self.centres)):
                raise ValueError(f"time weighting: centres must be {n_states} finite steps, got {centres!r}")
        sigma = np.full(n_states, 0.5 * spacing) if sigma is None else np.array(sigma, dtype=float)
        if sigma.ndim == 0:
            sigma = np.full(n_states, float(sigma))
        if sigma.shape != (n_states,):
            raise ValueError(f"time weighting: sigma must be a number or {n_states} numbers, got shape {sigma.shape}")
        self.sigma = sigma
        if not np.all(np.isfinite(self.sigma)) or np.any(self.sigma <= 0):
            raise ValueError(f"time weighting: sigma must be > 0 (a number or one per state), got {sigma!r}")
        # steps between these bounds keep every |n - mu_i| / sigma_i below 1e150: no overflow
        with np.errstate(over="ignore"):
            reach = 1e150 * self.sigma
        self._safe = (float(np.max(self.centres - reach)), float(np.min(self.centres + reach)))
        super().__init__(n_states, n_dims)

    def initial_state(self):
        return np.zeros(1)

    def advance(self, state, x):
        n = state[0] + 1.0
        if self._safe[0] < n < self._safe[1]:
            d = (n - self.centres) / self.sigma
            u = -0.5 * (d * d)
        else:
            with np.errstate(over="ignore"):
                u = -0.5 * ((n - self.centres) / self.sigma) ** 2
        if not np.max(u) > -np.inf:              # a kernel so narrow that every weight underflows
            u = -np.abs(n - self.centres)
            u = np.where(u == u.max(), 0.0, -np.inf)
        return np.array([n]), _kernels.softmax(u)


class GMMWeighting(Weighting):
    """Eq. (3): h_i proportional to N(x; mu_i, Sigma_i) (no priors, as printed)."""

    name = "gmm"

    def __init__(self, gaussians: GaussianSet):
        self.gaussians = gaussians
        super().__init__(gaussians.n_states, gaussians.n_dims)

    def initial_state(self):
        return np.zeros(0)

    def advance(self, state, x):
        return state, _kernels.softmax(log_densities(self.gaussians, x))


class HMMWeighting(Weighting):
    """Eq. (4), the normalized HMM forward variable; ``transition_only`` gives tHMM."""

    def __init__(self, gaussians: GaussianSet, startprob, transmat, transition_only: bool = False):
        self.gaussians, self.transition_only = gaussians, transition_only
        self.name = "thmm" if transition_only else "hmm"
        self.startprob = np.asarray(startprob, dtype=float)
        self.transmat = np.ascontiguousarray(transmat, dtype=float)
        self._no_obs = np.zeros(gaussians.n_states)
        super().__init__(gaussians.n_states, gaussians.n_dims)

    def initial_state(self):
        return np.zeros(self.n_states + 1)        # [h of the last step, started flag]

    def advance(self, state, x):
        log_b = self._no_obs if self.transition_only else log_densities(self.gaussians, x)
        new = _kernels.hmm_advance(state, log_b, not self.transition_only, self.startprob, self.transmat)
        return new, new[:self.n_states]


class HSMMWeighting(Weighting):
    """Eq. (5), HSMM forward variable; ``transition_only`` gives tHSMM (durations and transitions).

    The filter keeps alpha_hat(i, d) = P(state i, remaining duration d | x_1..x_{n-1}) for
    d = 1..dmax (K x dmax numbers); one step costs O(K dmax + K^2) with no exp over the history.
    """

    def __init__(self, gaussians: GaussianSet, startprob, transmat, duration_pmf, transition_only: bool = False,
                 form: str = DEFAULT_HSMM_FORM):
        if not isinstance(form, str) or form not in HSMM_FORMS:
            raise ValueError(f"unknown HSMM form {form!r}; valid forms: {', '.join(HSMM_FORMS)}")
        self.gaussians, self.transition_only, self.form = gaussians, transition_only, form
        self.name = "thsmm" if transition_only else "hsmm"
        self.startprob = np.asarray(startprob, dtype=float)
        self.transmat = np.ascontiguousarray(renewing_transmat(transmat))
        self.pmf = np.ascontiguousarray(duration_pmf, dtype=float)
        self.dmax = self.pmf.shape[1]
        super().__init__(gaussians.n_states, gaussians.n_dims)

    def initial_state(self):
        return (self.startprob[:, None] * self.pmf).ravel()

    def advance(self, state, x):
        pred = state.reshape(self.n_states, self.dmax)
        log_b = None if self.transition_only else log_densities(self.gaussians, x)
        new, h = _kernels.hsmm_step(pred, log_b, self.transmat, self.pmf, self.form == "paper")
        return new.ravel(), h


def _unit_number(label, value) -> float:
    """A real number in [0, 1]; bools and strings are refused (``w1=True`` is not 1.0)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{label} must be a number in [0, 1], got {type(value).__name__} {value!r}")
    if not 0.0 <= float(value) <= 1.0:
        raise ValueError(f"{label} must be a number in [0, 1], got {value!r}")
    return float(value)


class GeneralizedWeighting(Weighting):
    """Eq. (6) with continuous w1, w2 in [0, 1], evaluated literally in log space.

        alpha_{i,n} = N_i(x_n)^w1 [ sum_{d<=min(dmax,n)} nu_{i,n-d+1} p_i(d) (prod_{s=n-d+1}^{n-1} N_i(x_s))^(w1 w2) ]^w2
        nu_{i,1} = pi_i,  nu_{i,t} = sum_j alpha_{j,t-1} a_ji

    (w1, w2) = (1, 0) is GMM, (1, 1) HSMM and (0, 1) tHSMM. ``form="paper"`` normalizes alpha (a
    segment of i ends at n); ``form="occupancy"`` replaces p_i(d) by the survivor sum_{d'>=d} p_i(d')
    in the readout, which is the state occupancy at the corners. The history is stored relative to
    a common scale exp(c) so that nothing underflows, also for w2 < 1 where the recursion is not
    homogeneous.
    """

    name = "generalized"

    def __init__(self, gaussians: GaussianSet, startprob, transmat, duration_pmf, w1: float, w2: float,
                 form: str = DEFAULT_HSMM_FORM):
        w1, w2 = _unit_number("w1", w1), _unit_number("w2", w2)
        if not isinstance(form, str) or form not in HSMM_FORMS:
            raise ValueError(f"unknown HSMM form {form!r}; valid forms: {', '.join(HSMM_FORMS)}")
        self.gaussians, self.w1, self.w2, self.form = gaussians, float(w1), float(w2), form
        self.log_startprob = _log(np.asarray(startprob, dtype=float))
        self.log_transmat = _log(renewing_transmat(transmat))
        pmf = np.asarray(duration_pmf, dtype=float)
        self.dmax = pmf.shape[1]
        self.log_pmf = _log(pmf).T                                       # (dmax, K)
        self.log_survivor = _log(np.cumsum(pmf[:, ::-1], axis=1)[:, ::-1]).T
        super().__init__(gaussians.n_states, gaussians.n_dims)

    # state: [n, c, log alpha~_{n} (K), log nu~ history (dmax, K; lag 0 = newest), log N history (dmax, K)]
    def _split(self, state):
        k, dm = self.n_states, self.dmax
        return (state[0], state[1], state[2:2 + k], state[2 + k:2 + k + dm * k].reshape(dm, k),
                state[2 + k + dm * k:].reshape(dm, k))

    def initial_state(self):
        k, dm = self.n_states, self.dmax
        state = np.zeros(2 + k + 2 * dm * k)
        state[2 + k:2 + k + dm * k] = -np.inf
        return state

    def advance(self, state, x):
        n, c, log_alpha, nu_hist, l_hist = self._split(state)
        k, dm, w1, w2 = self.n_states, self.dmax, self.w1, self.w2
        log_nu = self.log_startprob - c if n == 0 else logsumexp(log_alpha[:, None] + self.log_transmat, axis=0)
        nu_hist = np.vstack([log_nu[None, :], nu_hist[:-1]])
        windows = np.zeros((dm, k))                   # sum of log N_i(x_s), s = n-d+2 .. n (before this step)
        np.cumsum(l_hist[:-1], axis=0, out=windows[1:])
        l_now = log_densities(self.gaussians, x) if w1 > 0 else np.zeros(k)

        def bracket(log_dur):
            terms = nu_hist + log_dur + (w1 * w2) * windows
            return logsumexp(terms, axis=0)

        if w2 == 0.0:
            new_alpha = w1 * l_now
            h = _normalize_log(new_alpha)
        else:
            new_alpha = w1 * l_now + w2 * bracket(self.log_pmf) + (w2 - 1.0) * c
            h_occ = _normalize_log(w1 * l_now + w2 * bracket(self.log_survivor))
            h = _normalize_log(new_alpha) if self.form == "paper" else h_occ
            if h is None:
                h = h_occ
        if h is None:
            h = np.full(k, 1.0 / k)
        shift = np.max(new_alpha)
        if np.isfinite(shift):
            new_alpha = new_alpha - shift
            nu_hist = nu_hist - shift
            c = c + shift
        l_hist = np.vstack([l_now[None, :], l_hist[:-1]])
        new_state = np.concatenate([[n + 1, c], new_alpha, nu_hist.ravel(), l_hist.ravel()])
        return new_state, h


class TimeSpaceWeighting(Weighting):
    """The time-space knob: ``time = lam`` in [0, 1] says how much the task cares about time.

    Two experts share the HSMM: the spatial one, the GMM posterior ``hs_i ~ N_i(x)`` (eq. 3), and
    the temporal one, a duration clock (the tHSMM recursion over state and remaining duration:
    durations and transitions, no position). The weights are their mixture,

        h_i = ((1 - lam_i) hs_i + lam_i ht_i) / sum_k ((1 - lam_k) hs_k + lam_k ht_k),

    and the clock counts time only as much as lam says (:mod:`hsmm_drake._clock_kernel`): once
    it is more than one state ahead of the position it ticks at rate lam (it waits, in part, for
    the arm), and it does not start a segment of a state that cares more about time than the
    state the position is in before the position gets there.

    - ``lam = 0`` is the GMM weighting and ``lam = 1`` the tHSMM weighting, exactly (at the
      corners the same kernels compute the same numbers).
    - Monotone by construction: the clock's tick rate ``lam + (1 - lam) free`` grows with lam, so
      during a hold its progress grows with lam, and the weights move from the held state (GMM)
      towards the clock's in proportion to lam. The reproduction's skip and lag after a hold are
      measured (tests/benchmarks/bench_knob.py).
    - ``lam`` may be one value per state (K,): a hold in a space-driven part then delays the
      whole rest of the task and a hold in a time-driven part is caught up.
    - Each expert is a proper normalised filter and so is the mixture; a step costs O(K dmax + K^2).

    Where is the HSMM? Its weights are the normalised *product* of the position likelihood and a
    duration prediction that is itself conditioned on all past positions; the knob *mixes* the two
    experts' posteriors, and its clock never weighs a position. A product is not a mixture of its
    factors (where the experts disagree, as during a hold, the product is confined to states both
    allow and the mixture is not), so the HSMM is not a point of this family; it stays its own
    mechanism. Measured under the paper's hold, it behaves like a small lam (README).
    """

    name = "timespace"

    def __init__(self, gaussians: GaussianSet, startprob, transmat, duration_pmf, time, horizon: float = 3.0):
        k = gaussians.n_states
        if isinstance(time, (bool, str, bytes, np.bool_)):
            raise TypeError(f"time must be a number in [0, 1] or {k} such numbers, got {type(time).__name__} {time!r}")
        try:
            lam = np.asarray(time, dtype=float)
        except (TypeError, ValueError):
            raise TypeError(f"time must be a number in [0, 1] or {k} such numbers, got {time!r}") from None
        if lam.dtype == bool:
            raise TypeError("time must hold numbers, not booleans")
        if lam.ndim == 0:
            lam = np.full(k, float(lam))
        if lam.shape != (k,) or not np.all(np.isfinite(lam)) or np.any((lam < 0) | (lam > 1)):
            raise ValueError(f"time must be a number in [0, 1] or {k} such numbers (one per state), got {time!r}")
        self.gaussians, self.time = gaussians, lam
        self.clock = HSMMWeighting(gaussians, startprob, transmat, duration_pmf, transition_only=True)
        self.phases = state_phases(self.clock, horizon)
        order = np.argsort(self.phases, kind="stable")
        previous = np.empty(k, dtype=int)
        previous[order] = order[np.maximum(np.arange(k) - 1, 0)]
        self._behind_of = np.ascontiguousarray(self.phases[:, None] < self.phases[None, :], dtype=float)
        self._free_of = np.ascontiguousarray(self.phases[:, None] >= self.phases[previous][None, :], dtype=float)
        self._thsmm = bool(np.all(lam == 1.0))
        self._gmm = bool(np.all(lam == 0.0))
        super().__init__(k, gaussians.n_dims)

    def initial_state(self):
        return self.clock.initial_state()

    def advance(self, state, x):
        if self._thsmm:                          # the corners compute what their filters compute
            return self.clock.advance(state, x)
        log_b = log_densities(self.gaussians, x)
        clock = self.clock
        new, h = _clock_kernel.timespace_step(state.reshape(clock.n_states, clock.dmax), log_b, self.time,
                                              self._behind_of, self._free_of, clock.transmat, clock.pmf)
        return new.ravel(), (_kernels.softmax(log_b) if self._gmm else h)


def state_phases(clock: "HSMMWeighting", horizon: float = 3.0) -> np.ndarray:
    """(K,) the mean step at which each state holds the tHSMM clock's weight (its phase)."""
    n = max(2, int(np.ceil(horizon * _expected_steps(clock))))
    H = clock.run(np.zeros((n, clock.n_dims)))
    mass = H.sum(axis=0)
    steps = np.arange(1, n + 1, dtype=float)
    return np.where(mass > 0, (steps @ H) / np.maximum(mass, 1e-300), float(n))


def _expected_steps(clock) -> float:
    means = clock.pmf @ np.arange(1, clock.dmax + 1, dtype=float)
    return float(means.sum())


def _hsmm_of(model, name):
    if not isinstance(model, GaussianHSMM):
        raise ValueError(f"the {name!r} weighting needs a GaussianHSMM, got {type(model).__name__}")
    return model


def _hmm_of(model, name):
    if isinstance(model, GaussianHSMM):
        return model.to_hmm()
    if isinstance(model, GaussianHMM):
        return model
    raise ValueError(f"the {name!r} weighting needs a GaussianHMM or GaussianHSMM, got {type(model).__name__}")




def _pmf(model, options):
    dmax = options.pop("dmax", None)
    scale = _validate.real("duration_scale", options.pop("duration_scale", 1.0), low=1e-6, high=1e6)
    if dmax is not None:
        dmax = _validate.integer("dmax", dmax, low=1)
    else:
        dmax = int(np.ceil(model.dmax_ * scale))
    if model.n_states * dmax > _MAX_FILTER:
        raise ValueError(f"dmax={dmax} gives a filter of K * dmax = {model.n_states * dmax} numbers, more than "
                         f"{_MAX_FILTER}")
    return model.duration_pmf(dmax, scale)


def _default_n_steps(model):
    if isinstance(model, GaussianHSMM):
        if len(model.terminal_states) == 0:
            raise ValueError("the 'time' weighting needs n_steps for an HSMM without a terminal state "
                             "(its expected length is undefined)")
        return model.expected_length()
    length = getattr(model, "mean_length_", None)
    if length is None:
        raise ValueError("the 'time' weighting needs n_steps for a model without explicit durations")
    return length


def make_weighting(name: str, model, **options) -> Weighting:
    """Build a weighting mechanism from its name and a fitted model.

    Args:
        name: one of "time", "gmm", "hmm", "thmm", "hsmm", "thsmm", "generalized", "timespace".
        model: a fitted GaussianMixture, GaussianHMM or GaussianHSMM; its output Gaussians are shared.
        options: ``n_steps``, ``sigma``, ``centres`` (time); ``form``, ``dmax``, ``duration_scale`` (hsmm, thsmm,
            generalized); ``w1``, ``w2`` (generalized); ``time`` (timespace: a number in [0, 1], or
            one per state; ``dmax``, ``duration_scale`` too).
    """
    if not isinstance(name, str):
        raise TypeError(f"the weighting mechanism must be named by a string, got {type(name).__name__} {name!r}")
    if name not in MECHANISMS:
        raise ValueError(f"unknown weighting mechanism {name!r}; valid names: {', '.join(MECHANISMS)}")
    if not isinstance(model, (GaussianMixture, GaussianHMM, GaussianHSMM)):
        raise TypeError(f"make_weighting needs a GaussianMixture, GaussianHMM or GaussianHSMM, got {type(model).__name__}")
    if not hasattr(model, "means_"):
        raise _validate.NotFittedError(f"this {type(model).__name__} is not fitted: call fit() or from_params() first")
    options = dict(options)
    gaussians = model.gaussians
    if name == "time":
        n_steps = options.pop("n_steps", None)
        n_steps = _default_n_steps(model) if n_steps is None else _validate.real("n_steps", n_steps, low=1.0)
        sigma = options.pop("sigma", None)
        if sigma is not None and np.ndim(sigma) == 0:
            sigma = _validate.real("sigma", sigma, low=0.0, low_open=True)
        w = TimeWeighting(model.n_states, gaussians.n_dims, n_steps, sigma, options.pop("centres", None))
    elif name == "gmm":
        w = GMMWeighting(gaussians)
    elif name in ("hmm", "thmm"):
        hmm = _hmm_of(model, name)
        w = HMMWeighting(gaussians, hmm.startprob_, hmm.transmat_, transition_only=name == "thmm")
    elif name in ("hsmm", "thsmm"):
        hsmm = _hsmm_of(model, name)
        form = options.pop("form", DEFAULT_HSMM_FORM)
        w = HSMMWeighting(gaussians, hsmm.startprob_, hsmm.transmat_, _pmf(hsmm, options),
                          transition_only=name == "thsmm", form=form)
    elif name == "timespace":
        hsmm = _hsmm_of(model, name)
        if "time" not in options:
            raise ValueError("the 'timespace' weighting needs time=lam (a number in [0, 1], or one per state)")
        w = TimeSpaceWeighting(gaussians, hsmm.startprob_, hsmm.transmat_, _pmf(hsmm, options), options.pop("time"))
    else:
        hsmm = _hsmm_of(model, name)
        if "w1" not in options or "w2" not in options:
            raise ValueError("the 'generalized' weighting needs w1 and w2 (numbers in [0, 1])")
        w1, w2, form = options.pop("w1"), options.pop("w2"), options.pop("form", DEFAULT_HSMM_FORM)
        w = GeneralizedWeighting(gaussians, hsmm.startprob_, hsmm.transmat_, _pmf(hsmm, options), w1, w2, form)
    if options:
        raise ValueError(f"unknown options for the {name!r} weighting: {sorted(options)}")
    return w
