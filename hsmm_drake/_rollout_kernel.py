"""The rollout loop of :meth:`hsmm_drake.skill.Skill.rollout` compiled with numba, for the
weightings whose filters are compiled kernels (TIME, GMM, HMM, tHMM, HSMM, tHSMM).

It calls the same per-step kernels as the Python loop (:mod:`hsmm_drake._kernels`: the
Gaussians' log-densities, the filters' steps, the blend with its capture) in the same order,
so the two give the same numbers. Anything unusual (a state that is not finite, a point so far
from every Gaussian that every log-density is -inf, a clock beyond TIME's overflow-free range)
makes it give up, and the Python loop, with its guards and error messages, runs the rollout
instead.
"""

from __future__ import annotations

import math

import numpy as np

from . import _kernels

GMM, HMM, HSMM, TIME = 0, 1, 2, 3
ENABLED = True
"""False: every rollout runs the Python loop (the tests compare the two)."""


def _rollout_loops(kind, z0, n_steps, held, settled2, order, dt, means, chol_inv, log_norm, observe,
                   startprob, transmat, pmf, ends_at, state0, centres, sigma, safe_lo, safe_hi,
                   rows, b, goal, metric, radius, arm2, stop_metric, stop_goal, path):
    """(X, H, steps done, state, gave_up): the loop of Skill._integrate for one filter kind; with
    ``path`` (n_steps rows) the filter reads its rows instead of integrating the systems; the
    capture acts once the state has been ``arm2`` (a squared distance in ``metric``) from the goal
    (LinearSystems.arming_radius; 0: from the start), the release before."""
    Dz = z0.shape[0]
    D = Dz // order
    K = b.shape[0]
    X = np.empty((n_steps, D))
    H = np.empty((n_steps, K))
    z = z0.copy()
    state = state0.copy()
    f = np.empty(Dz)
    no_obs = np.zeros(K)
    replay = path.shape[0] > 0
    armed = not arm2 > 0.0
    for n in range(n_steps):
        if replay:
            z = path[n].copy()
        total = 0.0
        for e in range(Dz):
            total += z[e]
        if not math.isfinite(total):
            return X, H, n, state, True
        if kind == TIME:
            t = state[0] + 1.0
            if not (safe_lo < t < safe_hi):
                return X, H, n, state, True
            u = np.empty(K)
            top = -np.inf
            for i in range(K):
                d = (t - centres[i]) / sigma[i]
                u[i] = -0.5 * (d * d)
                if u[i] > top:
                    top = u[i]
            if not top > -np.inf:
                return X, H, n, state, True
            state[0] = t
            h = _kernels.softmax(u)
        else:
            if observe:
                log_b = _kernels.log_gauss(z, means, chol_inv, log_norm)
                best = -np.inf
                for i in range(K):
                    if log_b[i] > best:
                        best = log_b[i]
                if not best > -np.inf:
                    return X, H, n, state, True
            else:
                log_b = no_obs
            if kind == GMM:
                h = _kernels.softmax(log_b)
            elif kind == HMM:
                state = _kernels.hmm_advance(state, log_b, observe, startprob, transmat)
                h = state[:K].copy()
            else:
                new, h = _kernels._hsmm_step_compiled(state.reshape(K, pmf.shape[1]), log_b, observe, transmat,
                                                      pmf, ends_at)
                state = new.ravel()
        for e in range(D):
            X[n, e] = z[e]
        for i in range(K):
            H[n, i] = h[i]
        if replay:
            continue
        if not armed:
            armed = _kernels.metric_distance2(z, goal, metric) >= arm2
        if settled2 > 0.0 and armed:
            if _kernels.metric_distance2(z, stop_goal, stop_metric) <= settled2:
                return X[:n + 1], H[:n + 1], n + 1, state, False
        if held[n + 1]:
            if order == 2:
                z = z.copy()
                for e in range(D, Dz):
                    z[e] = 0.0
        else:
            _kernels.blend_velocity(rows, b, goal, metric, radius, not armed, z, h, f)
            z = z.copy()
            if order == 1:
                for e in range(Dz):
                    z[e] = z[e] + dt * f[e]
            else:
                for e in range(D):
                    z[e] += dt * z[D + e]
                for e in range(D, Dz):
                    z[e] += dt * f[e]
    return X, H, n_steps, state, False


if _kernels.HAVE_NUMBA:
    from numba import njit

    _compiled = njit(cache=True)(_rollout_loops)
else:   # pragma: no cover - exercised only without numba
    _compiled = None


def weights_along(weighting, Z) -> np.ndarray | None:
    """``weighting.run(Z)`` (N, K), the filter from its start along the rows of Z, compiled; None
    where the compiled loop does not apply or gave up."""
    Z = np.ascontiguousarray(Z, dtype=float)
    if Z.ndim != 2 or len(Z) == 0 or Z.shape[1] != weighting.n_dims:
        return None                     # Weighting.run names the problem
    weighting.reset()
    K, Dz = weighting.n_states, Z.shape[1]
    dummy = _Dummy(K, Dz)
    out = rollout(weighting, Z[0], len(Z), np.zeros(len(Z) + 1, dtype=bool), 0.0, dummy, 1, 0.0, path=Z)
    return None if out is None else out[1]


class _Dummy:
    """Systems that are never used (the filter replays a path)."""

    def __init__(self, K, Dz):
        self.contraction_metric, self.goal, self.capture_radius, self.arming_radius = None, None, 0.0, 0.0
        self._rows, self.b = np.zeros((K * Dz, Dz)), np.zeros((K, Dz))
        self._goal, self._metric = np.zeros(Dz), np.eye(Dz)


def rollout(weighting, z0, n_steps: int, held, settled: float, systems, order: int, dt: float, path=None):
    """(X, H) of the compiled loop, the weighting's filter left at its last state; None where the
    loop does not apply (no numba, another weighting) or gave up (the caller runs the Python loop)."""
    from .weighting import GMMWeighting, HMMWeighting, HSMMWeighting, TimeWeighting

    if _compiled is None or not ENABLED:
        return None
    kind = {GMMWeighting: GMM, HMMWeighting: HMM, HSMMWeighting: HSMM, TimeWeighting: TIME}.get(type(weighting))
    if kind is None:
        return None
    K, Dz = weighting.n_states, z0.shape[0]
    empty1, empty2, empty3 = np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0, 0))
    g = getattr(weighting, "gaussians", None)
    observe = kind in (GMM, TIME) or not weighting.transition_only
    means, chol_inv, log_norm = (empty2, empty3, empty1) if g is None else (g.means, g._chol_inv, g._log_norm)
    startprob = getattr(weighting, "startprob", empty1)
    transmat = getattr(weighting, "transmat", empty2)
    pmf = getattr(weighting, "pmf", np.zeros((K, 1)))
    ends_at = kind == HSMM and weighting.form == "paper"
    centres = getattr(weighting, "centres", empty1)
    sigma = getattr(weighting, "sigma", empty1)
    safe = getattr(weighting, "_safe", (0.0, 0.0))
    M = systems.contraction_metric
    goal = systems.goal if systems.goal is not None else np.zeros(Dz)
    X, H, done, state, gave_up = _compiled(
        kind, np.ascontiguousarray(z0, dtype=float), int(n_steps), np.ascontiguousarray(held), float(settled) ** 2
        if settled > 0.0 else 0.0, int(order), float(dt), means, chol_inv, log_norm, bool(observe),
        np.ascontiguousarray(startprob, dtype=float), np.ascontiguousarray(transmat, dtype=float),
        np.ascontiguousarray(pmf, dtype=float), bool(ends_at), np.ascontiguousarray(weighting._state, dtype=float),
        np.ascontiguousarray(centres, dtype=float), np.ascontiguousarray(sigma, dtype=float),
        float(safe[0]), float(safe[1]), systems._rows, systems.b, systems._goal, systems._metric,
        float(systems.capture_radius), float(systems.arming_radius) * float(systems.arming_radius),
        np.ascontiguousarray(np.eye(Dz) if M is None else M, dtype=float),
        np.ascontiguousarray(goal, dtype=float), np.zeros((0, z0.shape[0])) if path is None else path)
    if gave_up:
        return None
    weighting._state = state
    return X, H
