"""A skill: one HSMM and stable linear systems learned from demonstrations.

``Skill.fit(demos, dt)`` learns the output Gaussians, durations and transitions shared by every
weighting mechanism (the paper's protocol), and K linear systems that make the movement arrive
at the demonstrations' goal. ``skill.rollout(weighting, ...)`` reproduces the movement with a
kinematic point, ``x_{n+1} = x_n + dt * sum_i h_i (A_i x_n + b_i)``, optionally held still over
step intervals; it equals the Drake diagram weighter -> bank -> point step for step. By default
the state is (position, velocity) and the systems drive the acceleration (``order=2``, the
paper's footnote 1; :mod:`hsmm_drake.learning.second_order`); ``order=1`` is the paper's
position-only state, which the robot tasks use. At the second order each weighting may also
drive K systems of its own, fitted to the weights it computes along the demonstrations
(``banks="auto"``, :mod:`hsmm_drake.banks`). What follows is written for the first order and
holds on the full state at the second, for every set of systems.

Stability formulations (``stability=``):

``"certified"``
    Every system is pinned to the goal x* and contracts in one learned metric P
    (:func:`~hsmm_drake.learning.lyapunov.estimate_lyapunov_matrix`, then
    ``A_i^T P + P A_i <= -2 eps P``). V = (x - x*)^T P (x - x*) decreases along the blend for any
    convex weights, so **every** weighting (TIME, GMM, HMM, tHMM, HSMM, tHSMM, generalized, the
    time-space knob) and any hold converges to x*: the certificate is checked from eigenvalues
    after solving and stored with the systems. It follows the demonstrations only as far as
    they descend V; a path that crosses itself or moves away from the goal for a while is cut.
``"via_points"``
    The systems' offsets are free (each contracts towards its own point, in the identity
    metric) except the last one, pinned to the goal, and the blend hands over to the last
    system within a capture radius of the goal. Guaranteed to arrive: every weighting whose
    weights end on the last state, that is TIME (its last kernel dominates as time grows), tHMM
    (the last state is absorbing), tHSMM and HSMM (every other state's duration is bounded by
    dmax, so after the sum of the dmax all probability is on the terminal state) and the
    generalized form with w2 > 0 (the same bound); for these the blend becomes the last system,
    which contracts to the goal. GMM and HMM weights depend on the position alone or mostly,
    so they may come to rest where another system's pull balances the last one: they are
    guaranteed to arrive only once they enter the capture radius (half of it is forward
    invariant). Accurate on any path a blend can follow.
``"auto"`` (default)
    Fit both and keep the certified systems unless their reproduction of the demonstrations
    (time-aligned RMSE of the GMM, HSMM and tHSMM rollouts from each demonstration's start) is
    worse than the via-point systems' by more than ``auto_tolerance`` (25 %), or they do not
    follow the demonstrations: their rollouts travel less than 60 % of the demonstrated path
    (``MIN_TRAVEL_RATIO``; a closed shape, which starts at its goal, gives a certified skill that
    stays put) while the via-point systems' do. Arrival decides too (:meth:`Skill.arrival_check`:
    GMM and HMM from the demonstrations' starts, from 8 displaced starts and after a hold):
    certified systems that do not arrive give way to via-point systems that do, and via-point
    systems that do not arrive give way to certified ones that do if these are within
    ``auto_tolerance`` squared.
    With ``n_states="auto"``, when neither arrives, the search's other candidates within
    ``auto_tolerance`` of its best score are tried, best first, and the first that arrives is kept.
    The search ranks with a looser EM and one metric: where the skill learned in full reproduces
    far worse than the search measured under some mechanism (beyond ``auto_tolerance``
    squared), the next two candidates are learned in full too and the one that arrives with the
    lowest mean error is kept (:func:`_confirmed_choice`).
    Measured on the 30 LASA shapes (tests/benchmarks/bench_lasa.py), this keeps the certificate
    wherever it costs little accuracy and gives it up where the data move away from the goal.

Both hand over to the last system within a capture radius of the goal (certified systems too:
V's sublevel sets are invariant under any convex weights, so the handover keeps the proof, and
the last system's faster margin makes the arrival quick).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import _rollout_kernel
from .banks import BANK_MECHANISMS, BANKS, capture_limit, choose_banks, executed_weights
from .learning import GaussianHSMM, select_n_states
from .learning._em import TOL as HSMM_TOL
from .learning.lyapunov import estimate_lyapunov_matrix
from .learning.model_selection import CRITERIA
from .learning.second_order import fit_second_order_systems, metric_frequency, state_of
from .learning.solve_together import raise_unexpected, run_together
from .learning.stable_ds import LinearSystems, StableFitError, fit_stable_linear_systems
from .weighting import DEFAULT_HSMM_FORM, HSMM_FORMS, Weighting, make_weighting

STABILITIES = ("auto", "certified", "via_points")
ORDERS = (1, 2)
TIME_KERNELS = ("learned", "equal")
ATTRACTORS = ("free", "segment_ends")
AUTO_MECHANISMS = ("gmm", "hsmm", "thsmm")
AUTO_STATE_MECHANISMS = ("time", "gmm", "hmm", "hsmm", "thsmm")
"""The weightings whose reproduction scores a number of states for ``n_states="auto"``: all of them,
so that K follows the data for every mechanism, not for one."""
TERMINAL_RATE = 3.0
"""The last system contracts at least this many times per mean demonstration duration (1/s x s):
a movement handed to it after a hold or a push still arrives within 1 % of the span by three
times the movement's length. The other systems keep the slow common margin eps."""
ARRIVAL_MECHANISMS = ("gmm", "hmm")
"""The weightings ``stability="auto"`` checks for arrival: the ones that depend on the position
(TIME, HSMM and tHSMM end on the last state whatever the systems)."""
VELOCITY_SPREAD = 2.0
"""The default ``velocity_spread``. Measured with tests/benchmarks/bench_lasa.py's protocol (RMSE
over the DMP's, GMM / HMM / HSMM): the 34 shapes were the same at 2, 2.5 and 3 (0.95 / 0.94 /
0.89 at 2, 0.94 / 0.94 / 0.90 at 3); on the 16 letters of tests/benchmarks/_letters.py drawn
twice (seeds 0 and 1), 2 was the best of 1.75, 2, 2.25, 2.5 and 3 (1.64 / 1.47 / 1.14 over both
draws, against 1.99 / 1.54 / 1.29 at 3): a narrower spread tells the passes of a retraced
stroke apart by their velocity. The figures are not smooth in the spread; every rollout arrived
at each of them."""
MIN_TRAVEL_RATIO = 0.6
"""``stability="auto"`` keeps the certificate only if its rollouts travel at least this fraction of
the demonstrations' path length (median), or if the via-point systems' do not either."""


def _single_threaded_blas(function):
    """Run ``function`` with one BLAS thread: learning multiplies small matrices (2000 x 30), which
    threads do not speed up, and on a busy machine OpenBLAS's threads slowed one such product from
    0.1 ms to 160 ms (measured here with two benchmark workers running)."""
    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        controller = _blas_controller()
        if controller is None:       # pragma: no cover - threadpoolctl is a dependency
            return function(*args, **kwargs)
        with controller.limit(limits=1, user_api="blas"):
            return function(*args, **kwargs)
    return wrapper


@functools.lru_cache(maxsize=1)
def _blas_controller():
    """threadpoolctl's view of the loaded BLAS libraries, found once (a search of the process's
    libraries takes about 4 ms, and a fit with ``n_states="auto"`` enters the wrapper some ten times)."""
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:              # pragma: no cover - threadpoolctl is a dependency
        return None
    return ThreadpoolController()


@dataclass
class Skill:
    """A learned skill: the shared HSMM, the linear systems and the sample period.

    Attributes:
        hsmm: the fitted :class:`~hsmm_drake.learning.GaussianHSMM` (its Gaussians, durations
            and transitions are shared by every weighting).
        systems: the :class:`~hsmm_drake.learning.stable_ds.LinearSystems`.
        dt: the sample period of the demonstrations (s), the step of a rollout.
        start: (D,) default start of a rollout, the demonstrations' mean start.
        n_steps: default length of a rollout, the demonstrations' mean length (samples).
        form: the HSMM forward variable's form used for names given to :meth:`weighting`.
        stability: "certified" or "via_points" (what :meth:`fit` chose).
        demos: the demonstrations (empty after :meth:`load`).
        fit_report: what :meth:`fit` measured to choose (violation fraction, training errors).
        order: 1 (the state is the position) or 2 (position and velocity: the HSMM's Gaussians,
            the weightings and the systems live on z = (x, v), the systems drive the acceleration).
        time_centres, time_widths: (K,) steps: where the TIME weighting's kernels sit and their
            standard deviations, from when each state is occupied in the demonstrations
            (:func:`state_timing`); None: the paper's equal spacing.
        banks: mechanism name -> :class:`~hsmm_drake.learning.stable_ds.LinearSystems` fitted
            to the weights that mechanism computes along the demonstrations
            (:mod:`hsmm_drake.banks`); a named weighting without an entry uses ``systems``.
    """

    hsmm: GaussianHSMM
    systems: LinearSystems
    dt: float
    start: np.ndarray
    n_steps: int
    form: str = DEFAULT_HSMM_FORM
    stability: str = "via_points"
    demos: list = field(default_factory=list)
    fit_report: dict = field(default_factory=dict)
    order: int = 1
    time_centres: np.ndarray | None = None
    time_widths: np.ndarray | None = None
    banks: dict = field(default_factory=dict)

    # -- learning -------------------------------------------------------------------------------
    @classmethod
    @_single_threaded_blas
    def fit(cls, demos, dt: float, n_states: int | str = "auto", *, stability: str = "auto", eps: float | None = None,
            formulation: str = "blended", attractors: str = "free", capture: float = 0.05,
            form: str = DEFAULT_HSMM_FORM, order: int | None = None, velocity_spread: float = VELOCITY_SPREAD,
            time_kernels: str = "learned", terminal_rate: float | None = TERMINAL_RATE,
            auto_tolerance: float = 1.25, hsmm_options: dict | None = None,
            candidates=None, omega: float | None = None, banks: str | tuple | None = None) -> "Skill":
        """Learn a skill from demonstrations of any lengths.

        Args:
            demos: list of (N_m, D) arrays sampled every ``dt`` seconds.
            dt: the sample period (s).
            n_states: number of states K, or "bic" / "aic": the candidate with the lowest criterion
                (:func:`hsmm_drake.learning.select_n_states`). On smooth demonstrations both keep
                improving with K (samples along a path are not independent), so they tend to pick
                the largest candidate: the range of ``candidates`` is then the real choice.
            stability: "auto", "certified" or "via_points" (module docstring).
            eps: contraction margin (1/s) of every system. None: 0.4 / (mean demonstration
                duration), slow against the movement, so it barely constrains the fit, yet a
                free system's attractor stays within a few path lengths.
            formulation: "blended" (fit the field actually executed) or "per_state".
            attractors: the via-point systems' own points: "free" (fitted offsets) or
                "segment_ends" (each system contracts towards where its state's segment ends,
                :func:`segment_ends`); the last is the goal either way.
            capture: capture radius of the via-point systems, as a fraction of the diagonal of
                the demonstrations' bounding box.
            form: the HSMM form for named weightings ("occupancy" or "paper").
            auto_tolerance: "auto" keeps the certificate while its training error is at most
                this many times the via-point systems'.
            order: 1, the state is the position (the paper's experiments), or 2, the state is
                (position, velocity): the HSMM is learned on both, every weighting observes both
                and the systems drive the acceleration
                (:mod:`hsmm_drake.learning.second_order`). A point can then pass the same place
                twice in opposite directions and follow the demonstrated speed. None (the
                default): 2, or 1 with a warning when no second-order skill can be learned from
                the demonstrations (too few or too coarse samples for the contracting
                second-order systems; ``fit_report["order_fallback"]`` says why). Order 2 is the
                default:
                measured (tests/benchmarks/bench_lasa.py, 34 shapes, K chosen by "auto"), order
                2 reproduces more accurately than order 1 under every weighting. The robot
                tasks keep order 1 (the paper's experiments).
            velocity_spread: second order only: the weightings observe the velocity with this
                many times the demonstrations' spread (:func:`spread_velocities`), since a
                reproduction's speed departs from the demonstrated one more than its position
                (the default: :data:`VELOCITY_SPREAD`).
            time_kernels: "learned": the TIME weighting's kernels sit where and as long as each
                state is occupied in the demonstrations (:func:`state_timing`), so TIME blends
                the systems over the stretches they were fitted on; "equal": the paper's kernels,
                equally spaced with half the spacing as their width.
            terminal_rate: the last system's margin, in 1 / (mean duration) (:data:`TERMINAL_RATE`);
                None: the common margin eps, as before.
            hsmm_options: extra keyword arguments of :class:`GaussianHSMM`.
            candidates: the numbers of states tried with ``n_states="auto"`` (default
                :data:`AUTO_STATES`), ``"bic"`` or ``"aic"`` (default 2 to 12).
            omega: second order only: the reference frequency (1/s) of the systems' metric
                (:func:`hsmm_drake.learning.second_order.reference_metric`); None: the best of
                ``OMEGA_FACTORS`` per mean duration by the constrained cost
                (``fit_report["omega"]`` says which). The search over K fixes it at the first
                candidate's choice, and the skill keeps it. With "auto" banks and no ``omega``
                given, the own systems of the space-driven weightings are also fitted at other
                frequencies (:data:`BANK_OMEGA_FACTORS`) and the one that reproduces best and
                arrives is kept (``fit_report["banks"][name]["omega"]``).
            banks: "auto" (each of :data:`hsmm_drake.banks.BANK_MECHANISMS` gets linear systems
                fitted to the weights it computes along the demonstrations; it drives, of those and
                the shared systems, the ones that reproduce best among those that arrive;
                :mod:`hsmm_drake.banks`),
                "per_weighting" (kept always), a tuple of mechanism names (those keep their
                own, always) or "shared" (one set of systems for every weighting, the
                paper's). None (the default): "auto" at the second order, "shared" at the
                first, whose experiments compare the weightings on one set of systems.
                ``fit_report["banks"]`` says what was measured and kept. With
                ``n_states="auto"`` and own systems, the search scores each candidate with
                the own systems of :data:`SEARCH_BANKS`.

        Returns:
            The skill; ``skill.fit_report`` says what was measured and chosen.
        """
        if order is None:                 # the default: second order where it can be learned
            if omega is not None:         # second-order options are checked before, not lost in, a fallback
                _check_rate(omega, "omega")
            _check_spread(velocity_spread)
            kwargs = dict(stability=stability, eps=eps, formulation=formulation, attractors=attractors,
                          capture=capture, form=form, velocity_spread=velocity_spread, time_kernels=time_kernels,
                          terminal_rate=terminal_rate, auto_tolerance=auto_tolerance, hsmm_options=hsmm_options,
                          candidates=candidates, banks=banks)
            try:
                return cls.fit(demos, dt, n_states, order=2, omega=omega, **kwargs)
            except (ValueError, StableFitError) as err:
                skill = cls.fit(demos, dt, n_states, order=1, **kwargs)    # bad input fails here too
                reason = str(err) if len(str(err)) <= 200 else str(err)[:200] + " ..."
                warnings.warn(f"no second-order skill could be learned ({reason}); learned a first-order one "
                              "(fit_report['order_fallback'] has the whole reason)", RuntimeWarning, stacklevel=2)
                skill.fit_report["order_fallback"] = str(err)
                return skill
        t0 = time.perf_counter()
        demos, dt = _check_demos(demos, dt)
        if stability not in STABILITIES:
            raise ValueError(f"unknown stability {stability!r}; valid: {', '.join(STABILITIES)}")
        if attractors not in ATTRACTORS:
            raise ValueError(f"unknown attractors {attractors!r}; valid: {', '.join(ATTRACTORS)}")
        if form not in HSMM_FORMS:
            raise ValueError(f"unknown HSMM form {form!r}; valid forms: {', '.join(HSMM_FORMS)}")
        if isinstance(order, bool) or order not in ORDERS:
            raise ValueError(f"order must be 1 (position) or 2 (position and velocity), got {order!r}")
        banks = ("auto" if order == 2 else "shared") if banks is None else _check_banks(banks)
        duration = float(np.mean([len(x) for x in demos])) * dt
        eps = 0.4 / duration if eps is None else eps
        terminal = eps if terminal_rate is None else max(eps, _check_rate(terminal_rate) / duration)
        fixed_omega = omega is not None
        if fixed_omega:
            if order != 2:
                raise ValueError("omega is the second-order metric's frequency: it needs order=2")
            omega = _check_rate(omega, "omega")
        report, warm = {}, None
        fit_options = dict(eps=eps, formulation=formulation, attractors=attractors, capture=capture, form=form,
                           order=order, velocity_spread=velocity_spread, time_kernels=time_kernels,
                           terminal_rate=terminal_rate, hsmm_options=hsmm_options, omega=omega,
                           banks="shared")   # for other K: the search ranks them on the shared systems
        states = demos if order == 1 else [state_of(x, dt) for x in demos]
        if isinstance(n_states, str):
            if n_states == "auto":
                n_states, table, warm, searched_omega = _states_by_reproduction(
                    cls, demos, dt, AUTO_STATES if candidates is None else candidates, fit_options,
                    with_banks=banks != "shared")
                report["n_states_table"] = table
                omega = searched_omega if omega is None else omega    # the search's metric, not chosen again
            elif n_states in CRITERIA:
                n_states, table = select_n_states(states, range(2, 13) if candidates is None else candidates,
                                                  criterion=n_states, **(hsmm_options or {}))
                report["n_states_table"] = [{k: row[k] for k in ("n_states", "bic", "aic") if k in row}
                                            for row in table]
            else:
                raise ValueError(f"n_states must be an integer or one of auto, {', '.join(CRITERIA)}, got {n_states!r}")
        hsmm = _fit_hsmm(n_states, hsmm_options, states, warm)
        velocities = [np.gradient(x, dt, axis=0) if len(x) > 1 else np.zeros_like(x) for x in states]
        weights = hsmm.predict_proba_all(states)
        observer = hsmm if order == 1 else spread_velocities(hsmm, velocity_spread)
        if time_kernels not in TIME_KERNELS:
            raise ValueError(f"unknown time_kernels {time_kernels!r}; valid: {', '.join(TIME_KERNELS)}")
        timing = state_timing(weights) if time_kernels == "learned" else (None, None)
        goal = np.mean([x[-1] for x in demos], axis=0)
        start = np.mean([x[0] for x in demos], axis=0)
        n_steps = int(round(np.mean([len(x) for x in demos])))
        span = float(np.linalg.norm(np.ptp(np.vstack(demos), axis=0)))
        report.update(eps=eps, formulation=formulation, requested=stability, attractors=attractors, n_states=n_states,
                      order=order)

        def systems_of(kind, weights, frequency=None, pins=None):
            inner = ([None] * (n_states - 1) if attractors == "free"
                     else [e[:len(goal)] for e in segment_ends(hsmm, states)[:-1]])
            if pins:                      # inner systems pinned to these rest points (banks.py)
                inner = [pins.get(i, t) for i, t in enumerate(inner)]
            if order == 2:
                D = len(goal)
                accelerations = [v[:, D:] for v in velocities]
                certified = kind == "certified"
                options = dict(duration=duration, eps=eps, step=dt, formulation=formulation,
                               target=goal if certified else inner + [goal], certified=certified,
                               terminal_eps=terminal)
                try:
                    systems = fit_second_order_systems(states, accelerations, weights,
                                                       omega=omega if frequency is None else frequency, **options)
                except StableFitError:
                    if frequency is not None or fixed_omega or omega is None:
                        raise
                    # the search's frequency fails for this formulation: the best of the candidates
                    systems = fit_second_order_systems(states, accelerations, weights, omega=None, **options)
                if not certified:
                    radius = capture * span * math.sqrt(systems.metric[0, 0])
                    systems = dataclasses.replace(systems, capture_radius=radius)
            elif kind == "certified":
                estimate = estimate_lyapunov_matrix(demos, velocities, goal)
                report.update(violation_fraction=estimate.violation_fraction, lyapunov_exists=estimate.exists)
                systems = fit_stable_linear_systems(demos, velocities, weights, eps=eps, target=goal,
                                                    lyapunov=estimate.P, step=dt, formulation=formulation,
                                                    terminal_eps=terminal)
            else:
                systems = fit_stable_linear_systems(demos, velocities, weights, eps=eps, target=inner + [goal],
                                                    capture_radius=capture * span, step=dt,
                                                    formulation=formulation, terminal_eps=terminal)
            if kind == "certified":       # V's sublevel sets are invariant: the handover keeps the proof
                position_block = systems.contraction_metric[:len(goal), :len(goal)]
                radius = capture * span * math.sqrt(float(np.linalg.eigvalsh(position_block)[0]))
                systems = dataclasses.replace(systems, capture_radius=radius)
            # a movement that starts close to its goal (a closed shape) leaves before the handover
            if systems.capture_radius > capture_limit(systems, [x[0] for x in demos] + [start]):
                systems = dataclasses.replace(systems, capture_arming=True)
            return systems

        def make(kind):
            return cls(observer, systems_of(kind, weights), dt, start, n_steps, form, kind, demos, order=order,
                       time_centres=timing[0], time_widths=timing[1])

        prefitted = None
        if stability != "auto" and not isinstance(banks, str) and (order == 1 or omega is not None):
            # a fixed set of own banks (the search's candidates) in a known metric: the weights
            # they are fitted to need only the HSMM, so they are fitted with the shared systems
            probe = cls(observer, None, dt, start, n_steps, form, stability, demos, order=order,
                        time_centres=timing[0], time_widths=timing[1])
            own = {name: executed_weights(probe, name, states) for name in banks}
            made = run_together([functools.partial(make, stability)] +
                                [functools.partial(systems_of, stability, own[name]) for name in banks])
            raise_unexpected(made[:1])             # (the banks' errors are choose_banks' to report)
            skill, prefitted = made[0], dict(zip(banks, made[1:]))
        elif stability != "auto":
            skill = make(stability)
        else:
            made = raise_unexpected(run_together([functools.partial(make, kind) for kind in ("certified", "via_points")]))
            candidates = dict(zip(("certified", "via_points"), made))
            checks = {kind: s.reproduction_check(demos=_spread_subset(demos, AUTO_DEMOS))
                      for kind, s in candidates.items()}
            errors = {kind: c["rmse"] for kind, c in checks.items()}
            report["training_rmse"] = errors
            report["travel_ratio"] = {kind: c["travel_ratio"] for kind, c in checks.items()}
            follows = {kind: c["travel_ratio"] >= MIN_TRAVEL_RATIO for kind, c in checks.items()}
            keep = errors["certified"] <= auto_tolerance * errors["via_points"] and (
                follows["certified"] or not follows["via_points"])
            # a skill that follows and arrives beats one that does not, whatever the errors
            arrives = {"via_points": candidates["via_points"].arrival_check(demos=_spread_subset(demos, AUTO_DEMOS))}
            if arrives["via_points"]["arrived"] < arrives["via_points"]["of"] or keep:
                arrives["certified"] = candidates["certified"].arrival_check(demos=_spread_subset(demos, AUTO_DEMOS))
            good = {kind: follows[kind] and a["arrived"] == a["of"] for kind, a in arrives.items()}
            report["arrives"] = {kind: a["arrived"] == a["of"] for kind, a in arrives.items()}
            if keep and good["via_points"] and not good["certified"]:
                keep = False
            elif not keep and good.get("certified", False) and not good["via_points"] and banks == "shared":
                # (with banks, a mechanism whose via-point systems do not arrive gets certified
                # systems of its own, and the others keep the more accurate via points)
                keep = errors["certified"] <= auto_tolerance ** 2 * errors["via_points"]
            skill = candidates["certified" if keep else "via_points"]
        report["chosen"] = skill.stability
        if order == 2:
            report["omega"] = metric_frequency(skill.systems.metric, skill.n_positions)
            if omega is None:       # every bank in the metric of the shared systems' frequency
                omega = report["omega"]
        if banks != "shared":
            subset = _spread_subset(demos, AUTO_DEMOS)
            skill.banks, report["banks"] = choose_banks(
                skill, lambda h, w, pins=None: systems_of(skill.stability, h, w, pins), states, subset, banks,
                frequencies=[f / duration for f in BANK_OMEGA_FACTORS] if order == 2 and not fixed_omega else (),
                min_travel=MIN_TRAVEL_RATIO, tolerance=auto_tolerance, prefitted=prefitted,
                shared_arrives=ARRIVAL_MECHANISMS if report.get("arrives", {}).get(skill.stability) else (),
                fit_certified=(lambda h: systems_of("certified", h))
                if stability == "auto" and skill.stability != "certified" else None)
            if banks == "auto" and "arrives" in report:
                report["arrives_with_banks"] = all(row.get("arrives", True) for row in report["banks"].values())
                report["costly_fallbacks"] = [name for name, row in report["banks"].items() if row.get("costly")]
        skill.fit_report = report
        if "n_states_table" in report and not _arrives(report, skill.stability):
            # no formulation of this K both arrives and reproduces (or a mechanism arrives only
            # with certified systems that reproduce far worse): another K of the search may
            skill = _arriving_alternative(cls, demos, dt, skill, auto_tolerance,
                                          dict(fit_options, auto_tolerance=auto_tolerance, banks=banks))
        if "n_states_table" in report and banks == "auto" and CONFIRM_CANDIDATES:
            skill = _confirmed_choice(cls, demos, dt, skill, auto_tolerance,
                                      dict(fit_options, auto_tolerance=auto_tolerance, banks=banks))
        skill.fit_report["seconds"] = time.perf_counter() - t0
        return skill

    # -- reproduction ---------------------------------------------------------------------------
    @property
    def goal(self) -> np.ndarray | None:
        """(D,) where every reproduction is meant to end (the last system's attractor's position)."""
        goal = self.systems.goal
        return None if goal is None else goal[:self.n_positions]

    @property
    def n_states(self) -> int:
        return self.hsmm.n_states

    @property
    def n_positions(self) -> int:
        """Number of position coordinates D (the state has D x order coordinates)."""
        return self.systems.n_dims // self.order

    def systems_for(self, weighting) -> LinearSystems:
        """The linear systems a weighting drives: the mechanism's own bank (:attr:`banks`) for a
        name that has one, or a weighting :meth:`weighting` made from such a name without
        options; the shared ``systems`` otherwise."""
        name = weighting if isinstance(weighting, str) else getattr(weighting, "bank_name", None)
        return self.banks.get(name, self.systems) if isinstance(name, str) else self.systems

    def weighting(self, weighting, **options) -> Weighting:
        """A fresh weighting: a name of :data:`hsmm_drake.weighting.MECHANISMS` (with options) or
        a :class:`~hsmm_drake.weighting.Weighting`, which is reset and returned. Made from a name
        without options, it drives that mechanism's bank (:meth:`systems_for`)."""
        if isinstance(weighting, Weighting):
            if options:
                raise ValueError("options are only for a weighting given by name")
            if (weighting.n_states, weighting.n_dims) != (self.n_states, self.systems.n_dims):
                raise ValueError(f"the weighting has K={weighting.n_states}, D={weighting.n_dims}; "
                                 f"the skill has K={self.n_states}, D={self.systems.n_dims}")
            weighting.reset()
            return weighting
        if not isinstance(weighting, str):
            raise TypeError(f"weighting must be a mechanism name or a Weighting, got {type(weighting).__name__}")
        bank_name = None if options else weighting       # the mechanism as its own bank was fitted to it
        if weighting in ("hsmm", "thsmm", "generalized"):
            options.setdefault("form", self.form)
        if weighting == "time":
            options.setdefault("n_steps", self.n_steps)
            if self.time_centres is not None and "centres" not in options:
                options["centres"] = self.time_centres
                options.setdefault("sigma", self.time_widths)
        made = make_weighting(weighting, self.hsmm, **options)
        made.bank_name = bank_name
        return made

    def _filter(self, weighting) -> Weighting:
        """:meth:`weighting` for a rollout: a mechanism name's filter is built once (building one
        costs more than a short rollout) and reset for every rollout; rebuilt if the HSMM, the
        form or the timing was replaced."""
        if not isinstance(weighting, str):
            return self.weighting(weighting)
        key = (self.hsmm, self.time_centres, self.time_widths, self.form, self.n_steps)
        cached = self.__dict__.setdefault("_filters", {}).get(weighting)
        if cached is None or any(a is not b for a, b in zip(cached[0][:3], key)) or cached[0][3:] != key[3:]:
            cached = self._filters[weighting] = (key, self.weighting(weighting))
        else:
            cached[1].reset()
        return cached[1]

    def rollout(self, weighting, x0=None, n_steps: int | None = None, hold=None) -> tuple[np.ndarray, np.ndarray]:
        """Reproduce the movement with a kinematic point; returns positions X (n, D), weights H (n, K).

        Step n (1-based, the paper's iteration) reads x_n, computes h_n and, unless n lies in
        one of the ``hold`` intervals (first, last), inclusive, moves to
        ``x_{n+1} = x_n + dt * f(x_n, h_n)``. X[n-1] = x_n and H[n-1] = h_n, as the Drake
        diagram weighter -> bank -> :class:`~hsmm_drake.systems.point_plant.KinematicPointPlant`
        logs them. The weighting never learns of the hold. An arming capture
        (``LinearSystems.capture_arming``) acts from the first step at which the state has been
        twice its radius from the goal, as the Drake bank's latch does.

        Args:
            weighting: a mechanism name or a :class:`~hsmm_drake.weighting.Weighting`.
            x0: (D,) start (default: the demonstrations' mean start).
            n_steps: number of steps (default: the demonstrations' mean length).
            hold: sequence of (first, last) step intervals during which the point is held.
        """
        w = self._filter(weighting)
        D = self.n_positions
        x = self.start.copy() if x0 is None else _check_point(x0, D, "x0")
        n_steps = self.n_steps if n_steps is None else _check_count(n_steps, "n_steps")
        held = np.zeros(n_steps + 1, dtype=bool)
        for first, last in _check_holds(hold):
            held[first:min(last, n_steps) + 1] = True
        return self._integrate(w, x, n_steps, held, systems=self.systems_for(weighting))

    def _integrate(self, w, x, n_steps, held, settled: float = 0.0, systems: LinearSystems | None = None):
        """The loop of :meth:`rollout` from position x, driving ``systems`` (default: the shared
        ones); with ``settled`` > 0 it stops early once the state is that close to the goal in
        the systems' metric (X and H are then shorter)."""
        D = self.n_positions
        systems = self.systems if systems is None else systems
        if self.order == 2:
            x = np.concatenate([x, np.zeros(D)])
        w.check_position(x)
        fast = _rollout_kernel.rollout(w, x, n_steps, held, settled, systems, self.order, self.dt)
        if fast is not None:                        # the same loop, compiled
            return fast
        X, H = np.empty((n_steps, D)), np.empty((n_steps, self.n_states))
        into, dt, f = systems.velocity_into, self.dt, np.empty(systems.n_dims)
        goal, M = systems.goal, systems.contraction_metric
        armed = False                               # the capture's (LinearSystems.capture_arming)
        for n in range(n_steps):
            if not math.isfinite(x.sum()):
                w.check_position(x)                 # names the problem
            w._state, h = w.advance(w._state, x)    # Weighting.step without re-checking the shape
            X[n], H[n] = x[:D], h
            armed = armed or systems.arms_at(x)
            if settled > 0.0 and armed:
                e = x - goal
                if float(e @ (e if M is None else M @ e)) <= settled * settled:
                    return X[:n + 1], H[:n + 1]
            if held[n + 1]:
                if self.order == 2:
                    x[D:] = 0.0               # held still: no velocity
            elif self.order == 1:
                into(x, h, f, armed)
                x = x + dt * f
            else:                             # (x, v) <- (x + dt v, v + dt a), as the point plant
                into(x, h, f, armed)
                x = x.copy()                  # a new array: a weighting may keep the last one
                x[:D] += dt * x[D:]
                x[D:] += dt * f[D:]
        return X, H

    def training_error(self, mechanisms=AUTO_MECHANISMS) -> float:
        """Mean time-aligned RMSE of rollouts from each demonstration's start against it."""
        return self.reproduction_check(mechanisms)["rmse"]

    def reproduction_check(self, mechanisms=AUTO_MECHANISMS, demos=None) -> dict:
        """How rollouts from each demonstration's start follow it: ``rmse``, the mean time-aligned
        RMSE, and ``travel_ratio``, the median over rollouts of the length of the path the
        rollout travels over the demonstration's (a skill that stays put travels nothing; one
        that lags far behind travels much less than the demonstration in the same time).
        ``demos``: the demonstrations to compare with (default: the skill's own)."""
        demos = self.demos if demos is None else demos
        if not demos:
            raise ValueError("the skill keeps no demonstrations (it was loaded from a file)")
        errors, ratios = [], []
        for name in mechanisms:
            for demo in demos:
                X, _ = self.rollout(name, demo[0], len(demo))
                errors.append(math.sqrt(float(np.mean(np.sum((X - demo) ** 2, axis=1)))))
                travelled = float(np.sum(np.linalg.norm(np.diff(X, axis=0), axis=1)))
                shown = float(np.sum(np.linalg.norm(np.diff(demo, axis=0), axis=1)))
                ratios.append(travelled / shown if shown > 0 else 1.0)
        return {"rmse": float(np.mean(errors)), "travel_ratio": float(np.median(ratios))}

    def arrival_check(self, mechanisms=ARRIVAL_MECHANISMS, demos=None, displaced: int = 8,
                      horizon: float = 3.0, tolerance: float = 0.01, hold: bool = True) -> dict:
        """Whether rollouts end at the goal: from each demonstration's start, from ``displaced``
        starts at a quarter of the span from the default start (2-D: evenly round a circle;
        otherwise along the axes, both ways, then the diagonals) and, with ``hold``, from the
        default start held still over the middle third of the movement's length (steps T // 3
        to 2 T // 3), each for ``horizon`` times the movement's length; a rollout arrives when it
        ends within ``tolerance`` of the span (the diagonal of the bounding box of the skill's
        demonstrations, all of them even when ``demos`` is a few) from the goal. A rollout
        without a hold stops early once the capture is armed and it is inside half the capture
        ball and close enough in the systems' metric that it cannot leave the tolerance again.
        Returns ``arrived`` and ``of`` (counts) and ``worst``, the largest distance over the span
        where a rollout stopped. Stops at the first rollout that does not arrive (``arrived`` is
        then a lower bound)."""
        demos = self.demos if demos is None else demos
        if not demos:
            raise ValueError("the skill keeps no demonstrations (it was loaded from a file)")
        if self.goal is None:
            raise ValueError("these systems have no goal (the last system is free): nothing to arrive at")
        # the span, and so the displaced starts and the tolerance, of every demonstration the
        # skill keeps, whichever of them are rolled out from their starts
        span = float(np.linalg.norm(np.ptp(np.vstack(self.demos or demos), axis=0)))
        starts = [d[0] for d in demos] + [self.start + 0.25 * span * u
                                          for u in _spread_directions(self.n_positions, displaced)]
        steps = max(2, int(round(horizon * self.n_steps)))
        no_hold = np.zeros(steps + 1, dtype=bool)
        runs = [(x0, no_hold) for x0 in starts]
        if hold:
            held = no_hold.copy()
            held[self.n_steps // 3:min(2 * self.n_steps // 3, steps) + 1] = True
            runs.append((self.start, held))
        arrived, worst = 0, 0.0
        for name in mechanisms:
            # half the capture ball is forward invariant and the metric distance does not grow in
            # it: a rollout inside it and within tolerance there stays within tolerance
            systems = self.systems_for(name)
            M = systems.contraction_metric
            low = 1.0 if M is None else float(np.linalg.eigvalsh(M)[0])
            settled = min(0.5 * systems.capture_radius, tolerance * span * math.sqrt(low))
            for x0, held in runs:
                X, _ = self._integrate(self._filter(name), _check_point(x0, self.n_positions, "start"),
                                       steps, held, settled if held is no_hold else 0.0, systems)
                distance = float(np.linalg.norm(X[-1] - self.goal)) / span
                worst = max(worst, distance)
                if not distance <= tolerance:
                    return {"arrived": arrived, "of": len(runs) * len(mechanisms), "worst": worst}
                arrived += 1
        return {"arrived": arrived, "of": arrived, "worst": worst}

    def with_goal(self, goal) -> "Skill":
        """The skill carried to end at ``goal``: its image under the similarity that fixes the start.

        With x0 the default start, S = sigma R is the rotation and uniform scaling that maps
        ``old goal - x0`` to ``goal - x0`` (a translation when the old goal is the start). Every
        part moves with it (every bank of :attr:`banks` as the shared systems): Gaussians
        (``x0 + S (mu - x0)``, ``S Sigma S^T``) and systems (``A_i <- R A_i R^T``, the field
        ``S f(S^-1 (x - x0) + x0)``); the certificate's metric becomes ``R P R^T`` and the capture radius scales by sigma. A reproduction of the moved
        skill is the image of a reproduction of this one, for every weighting (GMM weights at
        S-images are the same, the common det S cancels in the normalisation), so every
        guarantee of this skill holds for the moved one, with the same margin.
        """
        goal = _check_point(goal, self.n_positions, "goal")
        if self.goal is None:
            raise ValueError("these systems have no goal (the last system is free): nothing to move")
        x0, D = self.start, self.n_positions
        here = self.goal[:D]
        old, new = here - x0, goal - x0
        hsmm = copy.deepcopy(self.hsmm)
        full = np.concatenate([goal, np.zeros(self.systems.n_dims - D)])
        if np.linalg.norm(old) <= 1e-12 * max(1.0, np.linalg.norm(new)):
            shift = np.zeros(self.systems.n_dims)
            shift[:D] = goal - here                       # start = goal: translate everything
            hsmm.means_ = self.hsmm.means_ + shift

            def carry(sy):
                return sy.transformed(np.eye(len(shift)), 1.0, shift=shift)
        else:
            sigma = np.linalg.norm(new) / np.linalg.norm(old)
            R = np.kron(np.eye(self.order), rotation_between(old, new))   # positions and velocities alike
            S = sigma * R
            centre = np.concatenate([x0, np.zeros(self.systems.n_dims - D)])
            hsmm.means_ = centre + (self.hsmm.means_ - centre) @ S.T
            hsmm.covars_ = np.einsum("ij,kjl,ml->kim", S, self.hsmm.covars_, S)

            def carry(sy):
                return sy.transformed(R, sigma, centre=centre)

        def moved(sy):
            systems = carry(sy)
            b = systems.b.copy()
            pinned = slice(None) if systems.certified else slice(-1, None)
            b[pinned] = -np.einsum("kij,j->ki", systems.A[pinned], full)      # attractors exactly on the goal
            return systems.with_offsets(b, full)

        return Skill(hsmm, moved(self.systems), self.dt, self.start.copy(), self.n_steps,
                     self.form, self.stability, [], dict(self.fit_report, moved_goal=goal.tolist()), self.order,
                     self.time_centres, self.time_widths, {name: moved(sy) for name, sy in self.banks.items()})

    # -- Drake and files ------------------------------------------------------------------------
    def policy(self, weighting, sampled: bool = False, period: float | None = None):
        """The skill as a Drake Diagram: input ``position`` (D), outputs ``velocity_command`` (D)
        and ``weights`` (K) (an :class:`HsmmWeighter` feeding a :class:`LinearSystemBank`).

        A second-order skill reads ``position`` and ``velocity`` (D each; a robot's measured tip
        velocity) and outputs ``acceleration_command`` (D) and ``weights``."""
        from pydrake.systems.framework import DiagramBuilder
        from pydrake.systems.primitives import Demultiplexer, Multiplexer

        from .systems.bank import LinearSystemBank
        from .systems.weighter import HsmmWeighter

        builder = DiagramBuilder()
        weighter = builder.AddNamedSystem("weighter", HsmmWeighter(self.weighting(weighting),
                                                                   period or self.dt, sampled=sampled))
        bank = builder.AddNamedSystem("bank", LinearSystemBank.from_systems(self.systems_for(weighting),
                                                                                 period or self.dt))
        builder.Connect(weighter.GetOutputPort("weights"), bank.GetInputPort("weights"))
        if self.order == 1:
            builder.ExportInput(weighter.GetInputPort("position"), "position")
            builder.ConnectInput("position", bank.GetInputPort("position"))
            builder.ExportOutput(bank.GetOutputPort("velocity_command"), "velocity_command")
        else:
            D = self.n_positions
            state = builder.AddNamedSystem("state", Multiplexer([D, D]))
            builder.ExportInput(state.get_input_port(0), "position")
            builder.ExportInput(state.get_input_port(1), "velocity")
            builder.Connect(state.get_output_port(0), weighter.GetInputPort("position"))
            builder.Connect(state.get_output_port(0), bank.GetInputPort("position"))
            split = builder.AddNamedSystem("split", Demultiplexer([D, D]))
            builder.Connect(bank.GetOutputPort("velocity_command"), split.get_input_port(0))
            builder.ExportOutput(split.get_output_port(1), "acceleration_command")
        builder.ExportOutput(weighter.GetOutputPort("weights"), "weights")
        diagram = builder.Build()
        diagram.set_name("skill_policy")
        return diagram

    def save(self, path, metadata: dict | None = None) -> Path:
        """Write the skill, with its banks, to a validated model file (:func:`hsmm_drake.io.save_model`)."""
        from .io import save_model

        meta = dict(metadata or {})
        meta["skill"] = {"dt": self.dt, "start": self.start.tolist(), "n_steps": self.n_steps, "form": self.form,
                         "stability": self.stability, "order": self.order}
        if self.time_centres is not None:
            meta["skill"]["time_centres"] = np.asarray(self.time_centres, float).tolist()
            meta["skill"]["time_widths"] = np.asarray(self.time_widths, float).tolist()
        return save_model(path, self.hsmm, self.systems, meta, self.banks)

    @classmethod
    def load(cls, path) -> "Skill":
        """Read a skill written by :meth:`save`."""
        from .io import ModelFileError, load_model_with_banks

        hsmm, systems, meta, banks = load_model_with_banks(path)
        info = meta.get("skill")
        if systems is None or not isinstance(info, dict):
            raise ModelFileError(f"{path}: holds no linear systems or no skill record (not written by Skill.save)")
        try:
            dt = _check_period(info["dt"])
            order = info.get("order", 1)
            if order != systems.order:
                raise ValueError(f"order {order!r} differs from the systems' order {systems.order}")
            start = _check_point(info["start"], systems.n_dims // systems.order, "skill start")
            n_steps = _check_count(info["n_steps"], "skill n_steps")
            form, stability = info["form"], info["stability"]
            timing = [info.get(k) for k in ("time_centres", "time_widths")]
            if (timing[0] is None) != (timing[1] is None):
                raise ValueError("time_centres and time_widths come together")
            if timing[0] is not None:
                timing = [np.array(t, dtype=float) for t in timing]
                if any(t.shape != (hsmm.n_states,) or not np.all(np.isfinite(t)) for t in timing) \
                        or np.any(timing[1] <= 0):
                    raise ValueError(f"time_centres/time_widths must be {hsmm.n_states} finite steps (widths > 0)")
            if form not in HSMM_FORMS or stability not in STABILITIES[1:]:
                raise ValueError(f"unknown form {form!r} or stability {stability!r}")
        except (KeyError, TypeError, ValueError) as err:
            raise ModelFileError(f"{path}: malformed skill record ({err})") from None
        return cls(hsmm, systems, dt, start, n_steps, form, stability, order=order, time_centres=timing[0],
                   time_widths=timing[1], banks=banks)


AUTO_DEMOS = 5
"""``stability="auto"`` compares the candidates on at most this many demonstrations (spread over them)."""
BANK_OMEGA_FACTORS = (4.0, 6.0, 9.0, 12.0, 18.0, 24.0)
"""With ``banks="auto"`` at the second order, the metric frequencies (in 1 / mean duration) at which
the own systems of :data:`hsmm_drake.banks.FREQUENCY_MECHANISMS` are fitted and compared by
reproduction (a stiffer metric forces stiffer systems: on the letters of
tests/benchmarks/_letters.py the best frequency ranged over all of them)."""


def _spread_directions(D: int, n: int) -> np.ndarray:
    """(n, D) unit directions spread evenly: round a circle in 2-D; otherwise the axes, both
    ways, then the two main diagonals (at most 2 D + 2)."""
    if D == 2:
        angles = 2.0 * np.pi * np.arange(n) / n
        return np.column_stack([np.cos(angles), np.sin(angles)])
    diagonal = np.ones((1, D)) / math.sqrt(D)
    return np.vstack([np.eye(D), -np.eye(D), diagonal, -diagonal])[:n]


def _spread_subset(demos, n: int) -> list:
    """At most n of the demonstrations, evenly spread over the list (all of them if fewer)."""
    if len(demos) <= n:
        return list(demos)
    return [demos[int(i)] for i in np.linspace(0, len(demos) - 1, n).round()]


AUTO_STATES = (6, 8, 10, 12, 14, 16, 18, 20)
"""The numbers of states ``n_states="auto"`` tries, in this order, until reproduction stops improving."""
AUTO_IMPROVEMENT = 0.05
AUTO_PATIENCE = 2
"""The search stops after this many candidates in a row that improve on the best by less than
``AUTO_IMPROVEMENT``: reproduction does not improve smoothly with K (on the 34 shapes of
tests/benchmarks/bench_lasa.py, stopping at the first such candidate cost GMM 0.4x the DMP's RMSE
against the best K of each shape; waiting for a second one, 0.01x)."""


def _states_by_reproduction(cls, demos, dt, candidates, options, with_banks: bool = False) -> tuple:
    """The number of states after which reproducing the demonstrations stops improving:
    ``(K, table, the HSMM of K, the metric frequency the candidates shared or None)``.

    Candidates are tried in increasing order, each a skill with via-point systems learned from
    every demonstration (EM to ten times the final tolerance: the search only ranks) and scored
    by the time-aligned RMSE of the rollouts of every weighting (``AUTO_STATE_MECHANISMS``) from
    (at most five of) the demonstrations' starts. The search stops after ``AUTO_PATIENCE``
    candidates in a row that improve on the best so far by less than 5 % (``AUTO_IMPROVEMENT``),
    or at one that would leave fewer than ``4 (D order + 1)`` samples per state, and keeps the best.
    When no candidate can be learned (too few samples), fewer states are tried, from the smallest
    candidate down, and the first that can is kept.
    """
    candidates = sorted({int(k) for k in candidates})
    if not candidates or candidates[0] < 1:
        raise ValueError(f"n_states candidates must be integers >= 1, got {candidates!r}")
    scored = _spread_subset(demos, AUTO_DEMOS)
    # the search only ranks the candidates: EM to a looser tolerance, a tenth of the final one
    search_hsmm = dict(options.get("hsmm_options") or {})
    search_hsmm["tol"] = 10.0 * search_hsmm.get("tol", HSMM_TOL)
    samples = sum(len(x) for x in demos)
    per_state = 4 * (demos[0].shape[1] * options["order"] + 1)
    table, best, stale = [], None, 0
    # too little data for every candidate: fewer states, from the smallest candidate down, the first that fits
    fallback = list(range(candidates[0] - 1, 0, -1))
    queue = list(candidates)
    while queue:
        k = queue.pop(0)
        if best is not None and samples < per_state * k:
            break
        try:
            skill = cls.fit(demos, dt, k, stability="via_points", **dict(
                options, hsmm_options=search_hsmm, banks=SEARCH_BANKS if with_banks else "shared"))
        except (ValueError, StableFitError) as err:
            table.append({"n_states": k, "error": str(err)})
            if best is None:
                if not queue and fallback:
                    queue, fallback = fallback, []
                continue
            break
        if k < candidates[0]:
            queue = []                            # a fallback: the first that fits is kept
        if options["order"] == 2 and options.get("omega") is None:
            options = dict(options, omega=skill.fit_report["omega"])   # one metric for every candidate
        scores = _search_scores(skill, scored)
        rmse = float(np.mean(list(scores.values())))
        table.append({"n_states": k, "rmse": rmse, "scores": scores})
        improved = best is None or rmse < (1.0 - AUTO_IMPROVEMENT) * best[1]
        if best is None or rmse < best[1]:
            learned = skill.hsmm                  # the weightings' copy: EM's own model is the unspread one
            if options["order"] == 2:
                learned = _scale_velocities(learned, 1.0 / options["velocity_spread"])
            best = (k, rmse, learned)
        stale = 0 if improved else stale + 1
        if stale >= AUTO_PATIENCE:
            break
    if best is None:
        raise ValueError(f"no candidate number of states could be learned: {table}")
    return best[0], table, best[2], options.get("omega")


SEARCH_BANKS = ("gmm", "hmm", "hsmm")
"""The mechanisms whose own systems the search over K fits (and scores with the better of their
own and the shared): the space-driven weightings, whose executed weights depart most from the
posteriors; the time-driven ones keep the shared systems there (the search runs one fit per
candidate, and each set of systems is one more constrained fit)."""


def _check_banks(banks):
    """A name of BANKS, or a tuple of names of BANK_MECHANISMS (those keep their own systems)."""
    if isinstance(banks, str):
        if banks not in BANKS:
            raise ValueError(f"unknown banks {banks!r}; valid: {', '.join(BANKS)} or a tuple of mechanism names")
        return banks
    if isinstance(banks, (tuple, list)) and banks and all(isinstance(b, str) for b in banks):
        unknown = [b for b in banks if b not in BANK_MECHANISMS]
        if unknown:
            raise ValueError(f"banks: no own systems for {', '.join(map(repr, unknown))}; "
                             f"valid: {', '.join(BANK_MECHANISMS)}")
        return tuple(banks)
    raise ValueError(f"banks must be one of {', '.join(BANKS)} or a tuple of mechanism names, got {banks!r}")


def _search_scores(skill, demos) -> dict:
    """A candidate's scores: per mechanism of ``AUTO_STATE_MECHANISMS``, the time-aligned RMSE of
    the rollouts from the starts of ``demos`` with the better of its own systems and the shared
    ones (what ``banks="auto"`` would choose between). The candidate's score is their mean."""
    shared = dataclasses.replace(skill, banks={}) if skill.banks else skill
    scores = {}
    for name in AUTO_STATE_MECHANISMS:
        rmse = shared.reproduction_check((name,), demos=demos)["rmse"]
        if name in skill.banks:
            rmse = min(rmse, skill.reproduction_check((name,), demos=demos)["rmse"])
        scores[name] = rmse
    return scores


CONFIRM_CANDIDATES = 2
"""How many other candidates of the search are learned in full when the skill of the chosen K
reproduces far worse than the search measured it (:func:`_confirmed_choice`)."""


def _final_scores(skill) -> dict | None:
    """Per mechanism, the RMSE of the systems the skill's mechanism drives, as ``banks="auto"``
    measured it (on the search's demonstrations); None without that report."""
    rows = skill.fit_report.get("banks", {})
    if not all(name in rows and "rmse" in rows[name] for name in AUTO_STATE_MECHANISMS):
        return None
    return {name: rows[name]["rmse"] for name in AUTO_STATE_MECHANISMS}


def _confirmed_choice(cls, demos, dt, skill, tolerance, options) -> "Skill":
    """The search ranks the candidates with a looser EM and the systems of one metric; the skill
    learned in full at the chosen K can reproduce far worse under a mechanism (a bifurcation: GMM
    takes a different branch of a retraced stroke). Where a mechanism's RMSE exceeds ``tolerance``
    squared times what the search measured for it at that K, the next :data:`CONFIRM_CANDIDATES`
    candidates of the search not yet learned in full (best score first) are, and the skill that
    arrives with the lowest mean RMSE over the mechanisms is kept. The report says what was
    compared (``n_states_confirmed``)."""
    table = skill.fit_report["n_states_table"]
    final = _final_scores(skill)
    searched = next((row for row in table if row["n_states"] == skill.n_states and "scores" in row), None)
    if final is None or searched is None:
        return skill
    worse = [name for name in final if final[name] > tolerance ** 2 * searched["scores"][name]]
    if not worse:
        return skill
    learned = {skill.n_states, skill.fit_report.get("n_states_searched")} | {
        row["n_states"] for row in skill.fit_report.get("n_states_for_arrival", [])}
    others = sorted((row for row in table if "rmse" in row and row["n_states"] not in learned),
                    key=lambda row: row["rmse"])[:CONFIRM_CANDIDATES]
    best, best_score = skill, float(np.mean(list(final.values())))
    compared = [{"n_states": skill.n_states, "rmse": best_score, "worse": worse}]
    for row in others:
        try:
            other = cls.fit(demos, dt, row["n_states"], stability="auto", **options)
        except (ValueError, StableFitError) as err:
            compared.append({"n_states": row["n_states"], "error": str(err)[:200]})
            continue
        scores = _final_scores(other)
        arrives = _arrives(other.fit_report, other.stability)
        score = None if scores is None else float(np.mean(list(scores.values())))
        compared.append({"n_states": row["n_states"], "rmse": score, "arrives": arrives})
        if arrives and score is not None and score < best_score:
            best, best_score = other, score
    if best is not skill:
        carried = {key: skill.fit_report[key] for key in ("n_states_table", "n_states_for_arrival", "n_states_searched")
                   if key in skill.fit_report}
        best.fit_report.update(carried)
        best.fit_report.setdefault("n_states_searched", skill.n_states)
    best.fit_report["n_states_confirmed"] = compared
    return best


def _arriving_alternative(cls, demos, dt, skill, tolerance, options) -> "Skill":
    """``skill`` (K from the search, stability "auto") does not arrive: the first other candidate
    of the search, best score first among those within ``tolerance`` of the best, whose skill
    arrives (:meth:`Skill.arrival_check`); ``skill`` itself when none does. The report says which
    were tried (``n_states_for_arrival``)."""
    table = skill.fit_report["n_states_table"]
    scored = [row for row in table if "rmse" in row]
    best = min(row["rmse"] for row in scored)
    tried = []
    for row in sorted(scored, key=lambda r: r["rmse"]):
        if row["n_states"] == skill.n_states or row["rmse"] > tolerance * best:
            continue
        other = cls.fit(demos, dt, row["n_states"], stability="auto", **options)
        arrives = _arrives(other.fit_report, other.stability)
        tried.append({"n_states": row["n_states"], "stability": other.stability, "arrives": arrives})
        if arrives:
            other.fit_report.update(n_states_table=table, n_states_for_arrival=tried,
                                    n_states_searched=skill.n_states)
            return other
    skill.fit_report["n_states_for_arrival"] = tried
    return skill


def _arrives(report, stability) -> bool:
    """Whether a skill of ``stability="auto"`` arrives, by its fit report; with banks, every
    mechanism arrives and none only with certified or pinned systems far less accurate than its
    best candidate (``costly_fallbacks``)."""
    if "arrives_with_banks" in report:
        return report["arrives_with_banks"] and not report.get("costly_fallbacks")
    return report.get("arrives", {}).get(stability, True)


def _fit_hsmm(n_states, hsmm_options, states, warm) -> GaussianHSMM:
    """The HSMM of ``Skill.fit``; with ``warm``, the search's model of the same K (EM stopped at a
    looser tolerance), EM goes on from it instead of starting again: EM's next iterate depends on
    the current parameters alone, so the result is the one a fresh start reaches (to rounding)."""
    options = dict(hsmm_options or {})
    if warm is None or "init_params" in options:
        return GaussianHSMM(n_states, **options).fit(states)
    hsmm = GaussianHSMM(n_states, **dict(options, init_params=""))
    for name in ("startprob_", "transmat_", "means_", "covars_", "duration_means_", "duration_vars_"):
        setattr(hsmm, name, np.array(getattr(warm, name), copy=True))
    return hsmm.fit(states)


def state_timing(weights) -> tuple[np.ndarray, np.ndarray]:
    """(K,) centres and (K,) widths (steps, the first being 1) of each state's occupancy.

    From the state posteriors of the demonstrations (a list of (N_m, K)): the centre of state i
    is the mean over demonstrations of its posterior-weighted mean step, its width half its mean
    occupancy (the paper's kernels are half their spacing wide), at least one step. A state no
    demonstration occupies sits where equal spacing would put it.
    """
    K = weights[0].shape[1]
    n_mean = float(np.mean([len(h) for h in weights]))
    mass = np.array([h.sum(axis=0) for h in weights])                          # (M, K)
    steps = [np.arange(1, len(h) + 1) for h in weights]
    first = np.array([n @ h for n, h in zip(steps, weights)])                  # (M, K)
    with np.errstate(invalid="ignore", divide="ignore"):
        centre = np.where(mass > 1e-9, first / mass, np.nan)
    equal = (np.arange(K) + 0.5) * n_mean / K
    centres = np.array([np.nanmean(centre[:, i]) if np.any(np.isfinite(centre[:, i])) else equal[i] for i in range(K)])
    widths = np.maximum(1.0, 0.5 * mass.mean(axis=0))
    return centres, widths


def spread_velocities(hsmm: GaussianHSMM, factor: float) -> GaussianHSMM:
    """A copy of a second-order HSMM whose Gaussians spread their velocity coordinates ``factor``
    times wider (``Sigma <- S Sigma S``, S = diag(1, factor)): correlations are kept, the
    position and the direction of motion still tell the states apart, and a reproduction that
    moves slower or faster than the demonstrations is not taken for another state. Measured on
    the test shapes of :mod:`hsmm_drake.shapes`: without it GMM weights hold the first state while
    the point slows to rest (``tests/benchmarks/bench_lasa.py``)."""
    return _scale_velocities(hsmm, _check_spread(factor))


def _scale_velocities(hsmm: GaussianHSMM, factor: float) -> GaussianHSMM:
    """:func:`spread_velocities` without the check (1 / factor undoes a spread)."""
    D = hsmm.means_.shape[1] // 2
    S = np.concatenate([np.ones(D), np.full(D, float(factor))])
    out = copy.deepcopy(hsmm)
    out.covars_ = hsmm.covars_ * S[None, :, None] * S[None, None, :]
    return out


def segment_ends(hsmm: GaussianHSMM, demos) -> np.ndarray:
    """(K, D): where each state's segment ends, averaged over the demonstrations.

    The end of state i in a demonstration is its last sample with i the most probable state;
    a state that is never the most probable gets its mean.
    """
    ends = [[] for _ in range(hsmm.n_states)]
    for x in demos:
        labels = hsmm.predict_proba(x).argmax(axis=1)
        for i in np.unique(labels):
            ends[i].append(x[np.flatnonzero(labels == i)[-1]])
    return np.array([np.mean(e, axis=0) if e else hsmm.means_[i] for i, e in enumerate(ends)])


def rotation_between(u, v) -> np.ndarray:
    """The rotation of smallest angle taking the direction of u to that of v (D >= 1)."""
    u = np.asarray(u, float) / np.linalg.norm(u)
    v = np.asarray(v, float) / np.linalg.norm(v)
    D = len(u)
    c = float(np.clip(u @ v, -1.0, 1.0))
    w = v - c * u
    if np.linalg.norm(w) < 1e-12:
        if c > 0 or D == 1:
            return np.eye(D) * (1.0 if c > 0 else -1.0)
        w = np.eye(D)[np.argmin(np.abs(u))]       # u and v opposite: turn by pi in some plane
        w = w - (w @ u) * u
    w /= np.linalg.norm(w)
    s = math.sqrt(max(0.0, 1.0 - c * c))
    return np.eye(D) + s * (np.outer(w, u) - np.outer(u, w)) + (c - 1.0) * (np.outer(u, u) + np.outer(w, w))


# -- validation -----------------------------------------------------------------------------------
def _check_period(dt) -> float:
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.integer, np.floating)):
        raise TypeError(f"dt must be a number of seconds, got {type(dt).__name__} {dt!r}")
    dt = float(dt)
    if not math.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt must be a finite number of seconds > 0, got {dt!r}")
    return dt


def _check_demos(demos, dt):
    from .learning._checks import check_demonstrations

    dt = _check_period(dt)
    demos = check_demonstrations(demos)
    short = [m for m, x in enumerate(demos) if len(x) < 2]
    if short:
        raise ValueError(f"demonstrations {short} have fewer than 2 samples (no velocity)")
    return demos, dt


def _check_point(x, D, name) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != (D,):
        raise ValueError(f"{name} must have shape ({D},), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contains NaN or inf: {x}")
    return x.copy()


def _check_spread(factor) -> float:
    if isinstance(factor, bool) or not isinstance(factor, (int, float, np.integer, np.floating)) \
            or not math.isfinite(factor) or not 1.0 <= factor <= 100.0:
        raise ValueError(f"velocity_spread must be a number in [1, 100], got {factor!r}")
    return float(factor)


def _check_rate(rate, name: str = "terminal_rate") -> float:
    if isinstance(rate, bool) or not isinstance(rate, (int, float, np.integer, np.floating)) \
            or not math.isfinite(rate) or rate <= 0:
        raise ValueError(f"{name} must be a finite number > 0 or None, got {rate!r}")
    return float(rate)


def _check_count(n, name) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {n!r}")
    return int(n)


def _check_holds(hold) -> list[tuple[int, int]]:
    if hold is None:
        return []
    out = []
    for interval in hold:
        try:
            first, last = interval
        except (TypeError, ValueError):
            raise ValueError(f"a hold must be a (first, last) pair of steps, got {interval!r}") from None
        first, last = _check_count(first, "hold first step"), _check_count(last, "hold last step")
        if last < first:
            raise ValueError(f"a hold interval must have last >= first, got {interval!r}")
        out.append((first, last))
    return out

