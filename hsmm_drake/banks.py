"""A bank of linear systems per weighting, fitted to the weights that weighting executes.

The paper fits one bank of K systems to the HSMM's state posteriors along the demonstrations
(smoothed: each sample's weights know the whole demonstration) and drives it with every weighting.
A reproduction's weights are not those posteriors: GMM sees only the current state, HMM and HSMM
only the past, TIME only the clock. Where two moments of a demonstration look alike (a stroke
that stops and turns back, a crossing, a closed shape's start and end) the blend a weighting
executes there mixes systems the posteriors kept apart, so the field it drives is not the field
that was fitted.

A bank per mechanism fits the field that mechanism executes: its weighting is run along every
demonstration exactly as along a reproduction (the same filter, started the same way), and the
systems are fitted to those weights with the same constraints as the shared bank (the same
certificate, or the same via points and capture radius, and the same metric frequency). Each
bank carries its own guarantee, proved after solving; a weighting only ever drives its own.

With ``banks="auto"`` a mechanism drives, of its own bank and the shared systems, the ones that
reproduce the demonstrations best among those that arrive (:func:`choose_banks`). At the second
order the space-driven weightings' banks are also fitted in metrics of other frequencies: the
metric sets how stiff every system must be, and the stiffness that reproduces best differs from
one weighting to another (on the V of tests/benchmarks/_letters.py, GMM's error was 2.7 times
the DMP's at the shared systems' frequency and 1.5 times at a quarter of it). Where none
arrives because inner systems trap the point (each comes to rest inside its own state's region,
where a point slowed by a hold settles), those systems are pinned to the rest point of the
system that follows and refitted before certified systems are tried (on the H, GMM's error went
from 8.2 times the DMP's, certified, to 3.7 times, pinned).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from ._rollout_kernel import weights_along
from .learning.solve_together import raise_unexpected, run_together
from .learning.stable_ds import StableFitError

FIT_ERRORS = (ValueError, StableFitError)
"""What a bank's fit may raise: that candidate is then left out."""
BANKS = ("auto", "per_weighting", "shared")
"""``Skill.fit(banks=...)``: each mechanism's own bank where it is measured better, every
mechanism's own bank, or the paper's one bank for all."""
BANK_MECHANISMS = ("time", "gmm", "hmm", "hsmm", "thsmm")
"""The weightings that get a bank of their own; any other weighting drives the shared one."""
FREQUENCY_MECHANISMS = ("gmm", "hmm", "hsmm")
"""With ``banks="auto"``, the mechanisms whose own systems are fitted at several metric frequencies
(the others at the shared systems'): the space-driven ones, whose reproduction depends most on it."""
FREQUENCY_START = 1
"""The climb over the frequencies starts at this index and the one two above it."""
CAPTURE_GROWTH = (2.0, 4.0)
"""A bank that does not arrive is tried with its capture radius this many times larger."""
PIN_CANDIDATES = 2
"""Where no bank arrives, the banks of this many frequencies (lowest RMSE first) are refitted with
their trapping systems pinned (:func:`trapping_systems`) before certified systems are fitted."""
PIN_ROUNDS = 2
"""Rounds of pinning per bank: a refit can move other rest points into their own states."""


def executed_weights(skill, name: str, states) -> list[np.ndarray]:
    """The weights mechanism ``name`` computes along each demonstration state sequence, step by
    step as along a reproduction (each from a fresh filter)."""
    weighting = skill.weighting(name)
    out = []
    for z in states:                                  # each from a fresh filter
        h = weights_along(weighting, z)
        out.append(weighting.run(z) if h is None else h)
    return out


def choose_banks(skill, fit_bank, states, demos, mode: str, *, min_travel: float, tolerance: float,
                 shared_arrives=(), fit_certified=None, frequencies=(), prefitted=None) -> tuple[dict, dict]:
    """The banks of ``skill`` (a dict name -> LinearSystems) and a report per mechanism.

    Args:
        skill: the skill with its shared systems.
        fit_bank: (weights (list of (N_m, K)), frequency or None, pins=None) -> LinearSystems,
            the shared systems' fit with other weights (and, second order, another metric
            frequency; ``pins``, a dict state -> (D,) rest point for inner systems); may raise
            ValueError or StableFitError (that candidate is then left out).
        states: the demonstrations' states (what the weightings observe).
        demos: the demonstrations (positions) the rollouts are compared with.
        mode: "per_weighting" keeps every bank that can be fitted, a tuple of names those of
            these mechanisms (both at the shared systems' frequency). "auto" chooses, per
            mechanism, among the shared systems and a bank at each of ``frequencies`` (or at the
            shared frequency when there are none) the systems whose rollouts reproduce ``demos``
            with the lowest time-aligned RMSE among those that arrive
            (:meth:`~hsmm_drake.skill.Skill.arrival_check`) and travel at least ``min_travel``
            of the demonstrated path (unless the shared systems do not either). Systems that do
            not arrive are tried with a capture radius :data:`CAPTURE_GROWTH` times larger.
        shared_arrives: the mechanisms under which the shared systems are known to arrive (their
            check is then not repeated).
        tolerance: certified or pinned systems reproducing more than ``tolerance`` squared times
            worse than the best candidate are ``costly``.
        fit_certified: weights -> certified LinearSystems, or None: fitted where nothing else
            arrives, and kept if they arrive.
        prefitted: with a tuple ``mode``, name -> what ``fit_bank(weights, None)`` gave for each
            (systems or the error), fitted already.

    Returns:
        ``(banks, report)``; ``report[name]`` has ``kept`` (the mechanism drives systems other
        than the shared ones); the RMSEs measured (``rmse``, the chosen systems', ``rmse_own``, the best
        bank's, ``rmse_shared``, ``rmse_certified``); ``omega``, the metric frequency of the bank kept;
        ``capture_factor`` or ``shared_capture_factor`` when the bank or the shared systems
        arrived only with a wider capture radius; ``pinned``, the inner systems pinned out of
        their traps when no other bank arrived; ``certified`` when the certified fallback was
        kept (``costly`` when the pinned or certified systems' RMSE exceeds ``tolerance``
        squared times the best candidate's);
        ``error`` when no bank could be fitted; and, in "auto", ``arrives``, whether the systems
        the mechanism drives in the end arrive, and ``arrival_checks``, the systems checked
        ("own", "shared", "certified") and whether each arrived.
    """
    banks, report = {}, {}
    keep_all = not isinstance(mode, str)          # a tuple of names: those keep their own, always
    names = mode if keep_all else BANK_MECHANISMS
    if keep_all or mode == "per_weighting":
        if keep_all and prefitted is not None:
            outcomes = [prefitted[name] for name in names]
        else:
            weights = {name: executed_weights(skill, name, states) for name in names}
            outcomes = run_together([functools.partial(fit_bank, weights[n], None) for n in names])
        for name, fitted in zip(names, raise_unexpected(outcomes, FIT_ERRORS)):
            if isinstance(fitted, FIT_ERRORS):
                report[name] = {"error": str(fitted)[:200], "kept": False}
            else:
                banks[name], report[name] = fitted, {"kept": True}
        return banks, report
    weights = {name: executed_weights(skill, name, states) for name in names}
    # the first frequencies each mechanism's climb tries (bracket_minimum's start), fitted together
    grids = {name: _grid(frequencies, name) for name in names}
    first = [(name, i) for name in names for i in bracket_starts(len(grids[name]), FREQUENCY_START)]
    prefitted = {}
    outcomes = run_together([functools.partial(fit_bank, weights[n], grids[n][i]) for n, i in first])
    for (name, i), fitted in zip(first, raise_unexpected(outcomes, FIT_ERRORS)):
        prefitted.setdefault(name, {})[i] = fitted
    # each mechanism's choice on a thread of its own: they share nothing but the skill, whose
    # rollout filters are per mechanism, so their fits' programs are solved together as they come
    choices = run_together([functools.partial(_auto_choice, skill, name, fit_bank, weights[name], demos, frequencies,
                                              min_travel, tolerance, name in shared_arrives, fit_certified,
                                              prefitted[name]) for name in names])
    for name, (chosen, row) in zip(names, raise_unexpected(choices)):
        report[name] = row
        if chosen is not None:
            banks[name] = chosen
    return banks, report


class _Candidate:
    """Systems a mechanism could drive, with their measured reproduction and arrival."""

    def __init__(self, skill, name, kind, systems, omega=None, factor=1.0, pins=None):
        self.kind, self.systems, self.omega, self.factor = kind, systems, omega, factor
        self.pins = {} if pins is None else pins
        self.trial = skill if kind == "shared" and factor == 1.0 else dataclasses.replace(skill, banks={name: systems})
        self.name, self._arrives = name, None

    def measure(self, demos):
        check = self.trial.reproduction_check((self.name,), demos=demos)
        self.rmse, self.travel = check["rmse"], check["travel_ratio"]
        return self

    def arrives(self, demos) -> bool:
        if self._arrives is None:
            self._arrives = _arrives(self.trial, self.name, demos)
        return self._arrives

    def wider(self, skill, factor, demos):
        """These systems with a capture radius ``factor`` times wider, arming beyond
        :func:`capture_limit`."""
        radius = factor * self.systems.capture_radius
        arming = radius > capture_limit(self.systems, [d[0] for d in skill.demos] + [skill.start])
        wide = dataclasses.replace(self.systems, capture_radius=radius,
                                   capture_arming=self.systems.capture_arming or arming)
        return _Candidate(skill, self.name, self.kind, wide, self.omega, factor, self.pins).measure(demos)


def capture_limit(systems, starts) -> float:
    """The widest capture radius that acts from the start without holding a movement at any
    start in ``starts`` (positions, at rest): half the metric distance from the goal of the
    nearest; infinite without a goal. A wider capture must arm (``capture_arming`` of
    :class:`~hsmm_drake.learning.stable_ds.LinearSystems`): a movement that starts
    close to its own goal (a closed shape: an O, a D) would otherwise be handed to the last system,
    which holds it there, before it has left."""
    if systems.goal is None:
        return math.inf
    M = systems.contraction_metric
    D = systems.n_positions
    nearest = math.inf
    for x in starts:
        e = np.zeros(systems.n_dims)
        e[:D] = np.asarray(x, dtype=float) - systems.goal[:D]
        nearest = min(nearest, math.sqrt(max(0.0, float(e @ e if M is None else e @ M @ e))))
    return 0.5 * nearest


def _grid(frequencies, name) -> tuple:
    """The metric frequencies a mechanism's own bank is fitted at (None: the shared systems')."""
    return tuple(frequencies) if frequencies and name in FREQUENCY_MECHANISMS else (None,)


def _auto_choice(skill, name, fit_bank, weights, demos, frequencies, min_travel, tolerance, shared_known,
                 fit_certified, prefitted=None):
    """``(systems or None for the shared ones, report row)`` of "auto" for one mechanism;
    ``prefitted``: index -> the bank (or the error) of that frequency, fitted already."""
    row, errors = {}, []
    shared = _Candidate(skill, name, "shared", skill.systems).measure(demos)
    if shared_known:
        shared._arrives = True
    row["rmse_shared"] = shared.rmse
    candidates, fitted = [shared], {}
    grid = _grid(frequencies, name)
    prefitted = dict(prefitted or {})

    def own_at(index):
        if index not in fitted:
            fitted[index] = None
            try:
                bank = prefitted.pop(index) if index in prefitted else fit_bank(weights, grid[index])
                if isinstance(bank, Exception):
                    raise bank
            except FIT_ERRORS as err:
                errors.append(str(err)[:200])
            else:
                fitted[index] = _Candidate(skill, name, "own", bank, grid[index]).measure(demos)
                candidates.append(fitted[index])
        return np.inf if fitted[index] is None else fitted[index].rmse

    # the RMSE is about unimodal in the log of the frequency
    bracket_minimum(own_at, len(grid), FREQUENCY_START)
    travel_needed = min_travel if shared.travel >= min_travel else 0.0
    best = _first_arriving(skill, candidates, travel_needed, demos)
    if best is None and len(fitted) < len(grid):      # none of those arrives: every frequency
        for index in range(len(grid)):
            own_at(index)
        best = _first_arriving(skill, candidates, travel_needed, demos)
    lowest = min(c.rmse for c in candidates)
    # none arrives, or only systems far less accurate than the best: pin the best banks' traps
    if (best is None or best.rmse > tolerance ** 2 * lowest) and not skill.systems.certified:
        pinned = _pinned_arriving(skill, name, fit_bank, weights, [c for c in candidates if c.kind == "own"],
                                  travel_needed, demos, candidates)
        if pinned is not None and (best is None or pinned.rmse < best.rmse):
            # like a certificate, the pins' price where nothing else arrives: beyond tolerance
            # squared, another K may do better (where something did, the pins only improve on it)
            row["pinned"], row["costly"] = sorted(pinned.pins), best is None and pinned.rmse > tolerance ** 2 * lowest
            best = pinned
    own = [c for c in candidates if c.kind == "own"]
    if own:
        row["rmse_own"] = min(c.rmse for c in own)
    elif errors:
        row["error"] = errors[0]
    checks = {} if shared._arrives is None else {"shared": shared._arrives}
    own_chosen = best is not None and best.kind == "own"       # (perhaps with a wider capture)
    if own_chosen or any(c._arrives is not None for c in own):
        checks["own"] = own_chosen or any(c._arrives for c in own)
    if fit_certified is not None and best is None:
        try:
            certified = _Candidate(skill, name, "certified", fit_certified(weights))
        except FIT_ERRORS as err:
            row["certified_error"] = str(err)[:200]
        else:
            # (certified systems that stay put arrive only where the movement starts near its goal)
            certified.measure(demos)
            checks["certified"] = certified.travel >= travel_needed and certified.arrives(demos)
            if checks["certified"]:
                best = certified
                row["rmse_certified"] = certified.rmse
                # the certificate's price: beyond tolerance squared, another K may do better
                row["certified"], row["costly"] = True, certified.rmse > tolerance ** 2 * lowest
    row["arrives"], row["arrival_checks"] = best is not None, checks
    if best is None:                               # nothing arrives: the shared systems
        best = shared
    if best.kind == "own":
        omega = best.omega if best.omega is not None else _frequency(best.systems)
        if omega is not None:                      # second order only
            row["omega"] = omega
        row["rmse_own"] = best.rmse
    if best.factor != 1.0:
        row["capture_factor" if best.kind == "own" else "shared_capture_factor"] = best.factor
    row["kept"], row["rmse"] = best is not shared, best.rmse
    return (None if best is shared else best.systems), row


def rest_points(systems) -> np.ndarray:
    """(K, D) the positions where each system comes to rest (first order: ``A_i x + b_i = 0``;
    second order: zero velocity and zero acceleration)."""
    D = systems.n_dims // systems.order
    rows = slice(D * (systems.order - 1), systems.n_dims)
    return np.array([np.linalg.solve(A[rows, :D], -b[rows]) for A, b in zip(systems.A, systems.b)])


def trapping_systems(skill, systems) -> list[int]:
    """The inner systems whose rest point lies where their own state owns the weights (the GMM
    weighting at rest there): a point that slows down in that state's region, after a hold or a
    push, is drawn to that rest point and stays there, short of the goal."""
    gmm = skill.weighting("gmm")
    D = skill.n_positions
    trapped = []
    for i, x in enumerate(rest_points(systems)[:-1]):
        gmm.reset()
        h = gmm.step(np.concatenate([x, np.zeros(systems.n_dims - D)]))
        if int(np.argmax(h)) == i:
            trapped.append(i)
    return trapped


def successors(skill) -> np.ndarray:
    """(K,) for each state the one that follows it in the demonstrations (by when each state is
    occupied; the states' order without learned timing); the last state follows itself."""
    centres = skill.time_centres
    order = np.argsort(centres, kind="stable") if centres is not None else np.arange(skill.n_states)
    nxt = np.empty(skill.n_states, dtype=int)
    nxt[order[:-1]] = order[1:]
    nxt[order[-1]] = order[-1]
    return nxt


def _pinned_arriving(skill, name, fit_bank, weights, own, travel_needed, demos, candidates):
    """The best of the banks ``own`` (:data:`PIN_CANDIDATES` of lowest RMSE) refitted with each
    trapping system pinned to the rest point of the system that follows it (the last one's is the
    goal): the first that arrives, or None. Each refit is added to ``candidates``."""
    nxt = successors(skill)
    found = []
    for base in sorted(own, key=lambda c: c.rmse)[:PIN_CANDIDATES]:
        systems, pins = base.systems, {}
        for _ in range(PIN_ROUNDS):
            new = [i for i in trapping_systems(skill, systems) if i not in pins]
            if not new:
                break
            rest = rest_points(systems)
            pins = {**pins, **{i: rest[nxt[i]] for i in new}}
            try:
                systems = fit_bank(weights, base.omega, pins=pins)
            except FIT_ERRORS:
                break
            pinned = _Candidate(skill, name, "own", systems, base.omega, pins=dict(pins)).measure(demos)
            candidates.append(pinned)
            arriving = _first_arriving(skill, [pinned], travel_needed, demos)
            if arriving is not None:
                found.append(arriving)
                break
    return min(found, key=lambda c: c.rmse, default=None)


def bracket_starts(n: int, start: int = 1) -> list[int]:
    """The indices :func:`bracket_minimum` evaluates first, before any value is known."""
    first = min(max(start, 0), n - 1)
    return sorted({first, min(first + 2, n - 1)})


def bracket_minimum(value, n: int, start: int = 1) -> int:
    """The index of the least of ``value(0) .. value(n - 1)`` for a unimodal sequence, calling
    ``value`` on few indices: from ``start`` and ``start + 2``, the bracket round the best so far
    (between its nearest evaluated neighbours) is narrowed until every index in it is evaluated.
    ``value`` may cache; each index is asked for at most once by this search."""
    seen = {}

    def at(i):
        if i not in seen:
            seen[i] = value(i)
        return seen[i]

    for index in bracket_starts(n, start):
        at(index)
    while True:
        best = min(seen, key=lambda i: (seen[i], i))
        left = max([i for i in seen if i < best], default=-1)
        right = min([i for i in seen if i > best], default=n)
        inside = [i for i in range(left + 1, right) if i not in seen]
        if not inside:
            return best
        wider_side = 1 if right - best > best - left else -1
        at(min(inside, key=lambda i: (abs(i - best), -wider_side * i)))


def _first_arriving(skill, candidates, travel_needed, demos):
    """The candidate of lowest RMSE that travels far enough and arrives, a capture radius up to
    :data:`CAPTURE_GROWTH` times wider allowed (its RMSE measured so); None if none does."""
    best = None
    for c in sorted(candidates, key=lambda c: c.rmse):
        if best is not None and best.rmse <= c.rmse:
            break
        if c.travel < travel_needed:
            continue
        if c.arrives(demos):
            return c
        for factor in CAPTURE_GROWTH if c.systems.capture_radius > 0 else ():
            wide = c.wider(skill, factor, demos)
            if best is not None and wide.rmse >= best.rmse:
                break
            if wide.travel >= travel_needed and wide.arrives(demos):
                best = wide
                break
    return best


def _frequency(systems):
    from .learning.second_order import metric_frequency

    return None if systems.order != 2 else metric_frequency(systems.metric, systems.n_dims // 2)


def _arrives(skill, name, demos) -> bool:
    check = skill.arrival_check((name,), demos=demos)
    return check["arrived"] == check["of"]
