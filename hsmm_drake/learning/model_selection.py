"""Choosing the number of states with an information criterion (the paper's footnote 9 asks for BIC).

Each estimator has ``bic(demos)`` and ``aic(demos)``; ``select_n_states`` fits one model per
candidate K and keeps the lowest criterion.
"""

from __future__ import annotations

import math

import numpy as np

from ._checks import check_demonstrations, check_n_states
from .hsmm import GaussianHSMM

CRITERIA = ("bic", "aic")


def information_criteria(model, demos) -> dict:
    """log-likelihood, number of free parameters, BIC and AIC of a fitted model (one scoring pass).

    BIC = -2 log L + p log(n) and AIC = -2 log L + 2 p, with p = ``model.n_parameters()`` and n
    the total number of samples.
    """
    demos = check_demonstrations(demos, n_dims=model.means_.shape[1])
    n = sum(len(x) for x in demos)
    ll = float(model.score(demos))
    p = model.n_parameters()
    return {"log_likelihood": ll, "n_parameters": p, "n_samples": n,
            "bic": -2.0 * ll + p * math.log(n), "aic": -2.0 * ll + 2.0 * p}


def select_n_states(demos, candidates, estimator=GaussianHSMM, criterion: str = "bic", **estimator_kwargs):
    """Fit ``estimator(n_states=k, **estimator_kwargs)`` for every candidate k; keep the lowest criterion.

    Args:
        demos: list of (N_m, D) demonstrations.
        candidates: the numbers of states to try (integers >= 1).
        estimator: GaussianHSMM (default), GaussianHMM or GaussianMixture, or any class with the
            same constructor and ``fit``/``score``/``n_parameters``.
        criterion: "bic" (default) or "aic".
        estimator_kwargs: passed to every estimator (e.g. ``reg``, ``dmax``, ``left_to_right``).

    Returns:
        (best_k, table): table is a list with one dict per candidate, in the order given:
        n_states, log_likelihood, n_parameters, n_samples, bic, aic, converged, n_iter, and
        ``error`` (a message) for a candidate that could not be fitted (it is never chosen).

    Raises:
        ValueError: no candidates, a bad candidate or criterion, or no candidate could be fitted.

    Note: the criteria count every sample as independent given its state. Samples of a smooth
    demonstration are strongly correlated, so on such data BIC keeps improving with more states
    (measured: the largest of 2..12 for 27 of the 30 LASA shapes, 22 and 20 states for the melody
    and railway demonstrations where the paper used 11 and 8; see
    tests/benchmarks/bench_model_selection.py). It recovers K on data that follow the model.
    """
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
    try:
        candidates = [check_n_states(k) for k in candidates]
    except TypeError:
        raise ValueError(f"candidates must be an iterable of integers >= 1, got {candidates!r}") from None
    if not candidates:
        raise ValueError("candidates is empty: give at least one number of states")
    demos = check_demonstrations(demos)
    table = []
    for k in candidates:
        row = {"n_states": k}
        try:
            model = estimator(n_states=k, **estimator_kwargs).fit(demos)
        except ValueError as err:           # e.g. more states than samples, or an impossible demonstration
            row.update({"error": str(err), criterion: math.inf})
            table.append(row)
            continue
        row.update(information_criteria(model, demos))
        row.update({"converged": bool(model.converged_), "n_iter": int(model.n_iter_)})
        table.append(row)
    scores = np.array([row[criterion] for row in table], dtype=float)
    if not np.isfinite(scores).any():
        raise ValueError("no candidate could be fitted: " + "; ".join(f"K={r['n_states']}: {r['error']}" for r in table))
    return table[int(np.argmin(scores))]["n_states"], table
