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

With ``banks="auto"`` a mechanism keeps its bank only where, measured, it reproduces the
demonstrations better than the shared one and arrives wherever the shared one does
(:func:`choose_banks`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ._rollout_kernel import weights_along
from .learning.stable_ds import StableFitError

BANKS = ("auto", "per_weighting", "shared")
"""``Skill.fit(banks=...)``: each mechanism's own bank where it is measured better, every
mechanism's own bank, or the paper's one bank for all."""
BANK_MECHANISMS = ("time", "gmm", "hmm", "hsmm", "thsmm")
"""The weightings that get a bank of their own; any other weighting drives the shared one."""
CAPTURE_GROWTH = (2.0, 4.0)
"""A bank that does not arrive is tried with its capture radius this many times larger."""


def executed_weights(skill, name: str, states) -> list[np.ndarray]:
    """The weights mechanism ``name`` computes along each demonstration state sequence, step by
    step as along a reproduction (each from a fresh filter)."""
    weighting = skill.weighting(name)
    out = []
    for z in states:                                  # each from a fresh filter
        h = weights_along(weighting, z)
        out.append(weighting.run(z) if h is None else h)
    return out


def choose_banks(skill, fit_bank, states, demos, mode: str, *, arrival_mechanisms, min_travel: float,
                 tolerance: float, shared_arrives=(), fit_certified=None) -> tuple[dict, dict]:
    """The banks of ``skill`` (a dict name -> LinearSystems) and a report per mechanism.

    Args:
        skill: the skill with its shared systems.
        fit_bank: weights (list of (N_m, K)) -> LinearSystems, the shared systems' fit with other
            weights; may raise ValueError or StableFitError (the mechanism then keeps the shared).
        states: the demonstrations' states (what the weightings observe).
        demos: the demonstrations (positions) the rollouts are compared with.
        mode: "per_weighting" keeps every bank that can be fitted, a tuple of names those of
            these mechanisms. "auto" keeps a bank only
            if its rollouts reproduce ``demos`` with a lower time-aligned RMSE than the shared
            systems', travel at least ``min_travel`` of the demonstrated path (or the shared ones
            do not either), and, for ``arrival_mechanisms``, arrive
            (:meth:`~hsmm_drake.skill.Skill.arrival_check`) or the shared systems do not either;
            a bank that arrives where the shared systems do not is kept within ``tolerance`` of
            their RMSE. Systems that do not arrive are tried with a capture radius
            :data:`CAPTURE_GROWTH` times larger (the bank, then the shared systems).
        shared_arrives: the mechanisms under which the shared systems are known to arrive (their
            check is then not repeated).
        fit_certified: weights -> certified LinearSystems, or None. "auto" only: when neither
            the bank nor the shared systems arrive under one of ``arrival_mechanisms``, that
            mechanism gets certified systems fitted to its weights if they arrive (every
            weighting arrives with a certificate; the others keep theirs).

    Returns:
        ``(banks, report)``; ``report[name]`` has ``kept``; the RMSEs measured (``rmse_own``,
        ``rmse_shared``, ``rmse_certified``); ``capture_factor`` or ``shared_capture_factor``
        when the bank or the shared systems arrived only with a wider capture radius;
        ``certified`` when the certified fallback was kept (``costly`` when its RMSE exceeds
        ``tolerance`` squared times the via-point systems'); ``error`` when a fit failed; and,
        for ``arrival_mechanisms`` in "auto", ``arrives``, whether the systems the mechanism
        drives in the end arrive, and ``arrival_checks``, the systems checked ("own",
        "shared", "certified") and whether each arrived.
    """
    banks, report = {}, {}
    keep_all = not isinstance(mode, str)          # a tuple of names: those keep their own, always
    for name in mode if keep_all else BANK_MECHANISMS:
        weights = executed_weights(skill, name, states)
        try:
            bank = fit_bank(weights)
        except (ValueError, StableFitError) as err:
            bank, report[name] = None, {"error": str(err)[:200]}
        if keep_all or mode == "per_weighting":
            if bank is not None:
                banks[name] = bank
            report[name] = dict(report.get(name, {}), kept=bank is not None)
            continue
        row = report.setdefault(name, {})
        shared = skill.reproduction_check((name,), demos=demos)
        row["rmse_shared"] = shared["rmse"]
        checks = {"shared": True} if name in shared_arrives else {}

        def arrives(which, candidate):
            if which not in checks:
                trial = skill if candidate is None else dataclasses.replace(skill, banks={name: candidate})
                checks[which] = _arrives(trial, name, demos)
            return checks[which]

        keep = False
        if bank is not None:
            own = dataclasses.replace(skill, banks={name: bank}).reproduction_check((name,), demos=demos)
            row["rmse_own"] = own["rmse"]
            follows = own["travel_ratio"] >= min_travel or shared["travel_ratio"] < min_travel
            keep = own["rmse"] < shared["rmse"] and follows
            if name in arrival_mechanisms and (keep or own["rmse"] <= tolerance * shared["rmse"]):
                wider = None if arrives("own", bank) else _wider_capture(skill, name, bank, demos)
                if wider is not None:
                    bank, own, row["capture_factor"] = wider
                    checks["own"], row["rmse_own"] = True, own["rmse"]
                    keep = own["rmse"] < shared["rmse"] and follows
                if not arrives("own", bank) and arrives("shared", None):
                    keep = False
                elif arrives("own", bank) and not arrives("shared", None):
                    keep = own["rmse"] <= tolerance * shared["rmse"] and follows
        if keep:
            banks[name] = bank
        if name in arrival_mechanisms:
            arrived = arrives("own", bank) if keep else arrives("shared", None)
            wider = None if arrived or keep else _wider_capture(skill, name, skill.systems, demos)
            if wider is not None:              # the shared systems, handed over from farther out
                banks[name], _, row["shared_capture_factor"] = wider
                keep, arrived = True, True
            if not arrived and fit_certified is not None:
                try:
                    certified = fit_certified(weights)
                except (ValueError, StableFitError) as err:
                    row["certified_error"] = str(err)[:200]
                else:
                    if arrives("certified", certified):
                        trial = dataclasses.replace(skill, banks={name: certified})
                        row["rmse_certified"] = trial.reproduction_check((name,), demos=demos)["rmse"]
                        banks[name], keep, arrived, row["certified"] = certified, True, True, True
                        # the certificate's price: beyond tolerance squared, another K may do better
                        row["costly"] = row["rmse_certified"] > tolerance ** 2 * min(
                            row.get("rmse_own", np.inf), row["rmse_shared"])
            row["arrives"], row["arrival_checks"] = arrived, dict(checks)
        row["kept"] = keep
    return banks, report


def _wider_capture(skill, name, bank, demos):
    """``(bank, reproduction check, factor)``: ``bank`` with its capture radius ``CAPTURE_GROWTH``
    times larger, the first factor that arrives; None if none does. A rollout that rests just
    outside half the capture ball, where an inner system's pull balances the last one's, is
    handed over to the last system from farther out; the ball stays forward invariant, so the
    guarantee is the same."""
    if bank.capture_radius <= 0:
        return None
    for factor in CAPTURE_GROWTH:
        wider = dataclasses.replace(bank, capture_radius=factor * bank.capture_radius)
        trial = dataclasses.replace(skill, banks={name: wider})
        if _arrives(trial, name, demos):
            return wider, trial.reproduction_check((name,), demos=demos), factor
    return None


def _arrives(skill, name, demos) -> bool:
    check = skill.arrival_check((name,), demos=demos)
    return check["arrived"] == check["of"]
