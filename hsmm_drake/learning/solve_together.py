"""Independent constrained fits run together, their convex programs solved without Python's lock.

Learning a skill fits many sets of linear systems that do not depend on one another (a bank per
mechanism, a formulation per stability, a metric per frequency), and each is one convex program.
:func:`run_together` runs such fits each on a thread of its own, and :func:`solve` solves a program
through Drake's ``SolveInParallel``, which releases the GIL while the solver works (a plain
``Solve`` holds it): one fit's program is solved while the others build theirs or solve their own,
on the other core. Each program is solved exactly as alone (the same solver, options and result),
so what the fits return does not change.
"""

from __future__ import annotations

import threading

from ._threads import n_threads


def run_together(calls) -> list:
    """``[call() for call in calls]``, each result or the exception it raised, in order, each call
    on a thread of its own (one after another with ``HSMM_DRAKE_THREADS=1``)."""
    calls = list(calls)
    if len(calls) <= 1 or n_threads() <= 1:
        return [_outcome(call) for call in calls]
    results = [None] * len(calls)

    def work(i):
        results[i] = _outcome(calls[i])

    threads = [threading.Thread(target=work, args=(i,), name=f"fit-{i}") for i in range(len(calls))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return results


def raise_unexpected(outcomes, expected=()) -> list:
    """``outcomes`` of :func:`run_together` unchanged, after raising the first exception among them
    that is not an instance of ``expected`` (those stay in the list, for the caller)."""
    for outcome in outcomes:
        if isinstance(outcome, Exception) and not isinstance(outcome, expected):
            raise outcome
    return outcomes


def solve(solver, prog, z, z_init, options):
    """``solver.Solve(prog, None, options)`` from ``z_init`` (the values of ``z``, every decision
    variable of ``prog``), the GIL released while the solver works."""
    from pydrake.common import Parallelism
    from pydrake.solvers import SolveInParallel

    prog.SetInitialGuess(z, z_init)
    return SolveInParallel([prog], [z_init], [options], [solver.solver_id()], Parallelism(1), False)[0]


def _outcome(call):
    try:
        return call()
    except Exception as err:          # handed to the caller, which decides
        return err
