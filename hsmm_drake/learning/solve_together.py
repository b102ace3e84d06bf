"""Independent constrained fits run together, their convex programs solved side by side.

Learning a skill fits many sets of linear systems that do not depend on one another (a bank per
mechanism, a formulation per stability, a metric per frequency), and each is one convex program
that Drake's solver takes while holding the GIL. :func:`run_together` runs such fits each on a
thread of its own; the programs they reach are gathered and solved by Drake's
``SolveInParallel`` (one solver thread per core), so only the Python around them runs one at a
time. Each program is solved exactly as alone (the same solver, options and result), so what the
fits return does not change.
"""

from __future__ import annotations

import threading

from ._threads import n_threads

_local = threading.local()


def run_together(calls) -> list:
    """``[call() for call in calls]``, each result or the exception it raised, in order; the
    programs the calls solve (through :func:`solve`) are solved together."""
    calls = list(calls)
    if len(calls) <= 1 or n_threads() <= 1:
        return [_outcome(call) for call in calls]
    gathering = _Gathering(len(calls))
    results = [None] * len(calls)

    def work(i):
        _local.gathering = gathering
        try:
            results[i] = _outcome(calls[i])
        finally:
            _local.gathering = None
            gathering.leave()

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
    """``solver.Solve(prog, None, options)`` from ``z_init``, together with the programs of the
    other calls of :func:`run_together` when called from one of them."""
    gathering = getattr(_local, "gathering", None)
    prog.SetInitialGuess(z, z_init)
    if gathering is None:
        return solver.Solve(prog, None, options)
    return gathering.solve(solver, prog, z_init, options)


def _outcome(call):
    try:
        return call()
    except Exception as err:          # handed to the caller, which decides
        return err


class _Gathering:
    """The programs of ``running`` calls: solved as a batch once every call still running waits
    for one."""

    def __init__(self, running: int):
        self._running = running
        self._pending = []                # [solver, prog, z_init, options, result holder]
        self._condition = threading.Condition()

    def solve(self, solver, prog, z_init, options):
        holder = {}
        with self._condition:
            self._pending.append((solver, prog, z_init, options, holder))
            self._maybe_solve()
            while "result" not in holder:
                self._condition.wait()
        if "error" in holder:
            raise holder["error"]
        return holder["result"]

    def leave(self):
        with self._condition:
            self._running -= 1
            self._maybe_solve()

    def _maybe_solve(self):
        # (called with the condition held) every running call waits: solve what they wait for
        if not self._pending or len(self._pending) < self._running:
            return
        batch, self._pending = self._pending, []
        try:
            results = _solve_batch(batch)
        except Exception as err:
            for *_, holder in batch:
                holder["error"], holder["result"] = err, None
        else:
            for (*_, holder), result in zip(batch, results):
                holder["result"] = result
        self._condition.notify_all()


def _solve_batch(batch):
    from pydrake.common import Parallelism
    from pydrake.solvers import SolveInParallel

    if len(batch) == 1:
        solver, prog, _, options, _ = batch[0]
        return [solver.Solve(prog, None, options)]
    solver, _, _, options, _ = batch[0]
    if any(b[0].solver_id() != solver.solver_id() for b in batch):
        return [b[0].Solve(b[1], None, b[3]) for b in batch]
    return SolveInParallel([b[1] for b in batch], [b[2] for b in batch], [b[3] for b in batch],
                           [solver.solver_id()] * len(batch), Parallelism(min(n_threads(), len(batch))), True)
