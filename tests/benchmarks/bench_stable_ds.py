"""Benchmark of the stable linear-system fit (hsmm_drake.learning.stable_ds).

Times, as the median over ``--repeats`` runs after one warm-up, the least-squares
initialisation, the Drake program build, the solve and the end-to-end
``fit_stable_linear_systems`` call for two cases and both formulations:

    * K=6,  D=2, one demonstration of 1000 samples      (target 0.2 s)
    * K=11, D=3, two demonstrations of 1000 samples each (target 1 s)

Usage::

    python tests/benchmarks/bench_stable_ds.py [--json out.json] [--repeats N] [--solver clarabel|scs]

Not collected by pytest (file name ``bench_*``; no ``test_`` functions).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # run from a source checkout

CASES = (  # (name, K, D, number of demos, samples per demo, target seconds)
    ("K=6 D=2 1x1000", 6, 2, 1, 1000, 0.2),
    ("K=11 D=3 2x1000", 11, 3, 2, 1000, 1.0),
)
FORMULATIONS = ("blended", "per_state")


def make_demos(K: int, D: int, n_demos: int, n: int, seed: int = 0):
    """Noisy demonstrations of a smooth curve with time-based softmax weights (tHSMM-like)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n)
    centres = np.linspace(0.0, 1.0, K)
    logits = -((t[:, None] - centres[None]) ** 2) / (2 * (0.6 / K) ** 2)
    H = np.exp(logits - logits.max(axis=1, keepdims=True))
    H /= H.sum(axis=1, keepdims=True)
    freq = 1.0 + np.arange(D)
    X, Y, W = [], [], []
    for _ in range(n_demos):
        phase = rng.normal(scale=0.1, size=D)
        x = np.sin(np.pi * freq * t[:, None] + phase) * (1 - t[:, None])  # ends at the origin
        xd = np.gradient(x, t, axis=0) + rng.normal(scale=0.01, size=x.shape)
        X.append(x)
        Y.append(xd)
        W.append(H)
    return X, Y, W


def _drake_version() -> str:
    """Installed Drake distribution version (pydrake has no __version__)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("drake")
    except PackageNotFoundError:
        return "unknown"


def median_time(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of fn over ``repeats`` calls, after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_case(sd, X, Y, W, formulation: str, solver: str, eps: float, repeats: int) -> dict:
    """Time each stage of the fit for one case (the stage functions are the module's own)."""
    Xs, Ys, Hs = sd._validate_demos(X, Y, W)
    data = sd._prepare(Xs, Ys, Hs, None)
    W_init = sd._weighted_least_squares(data)

    def stage_init():
        return sd._weighted_least_squares(sd._prepare(Xs, Ys, Hs, None))

    def stage_build():
        return sd._build_program(data, formulation, eps)

    built = []  # a fresh program per solve, built outside the timed region

    def stage_solve():
        prog, z = built.pop() if built else sd._build_program(data, formulation, eps)
        return sd._solve(prog, z, W_init, solver)

    def timed_solve() -> float:
        stage_solve()  # warm-up
        times = []
        for _ in range(repeats):
            built.append(sd._build_program(data, formulation, eps))
            t0 = time.perf_counter()
            stage_solve()
            times.append(time.perf_counter() - t0)
        return statistics.median(times)

    def total():
        return sd.fit_stable_linear_systems(X, Y, W, eps=eps, formulation=formulation, solver=solver)

    fit = total()
    return {
        "ls_init_s": median_time(stage_init, repeats),
        "build_s": median_time(stage_build, repeats),
        "solve_s": timed_solve(),
        "total_s": median_time(total, repeats),
        "solver": fit.solver,
        "max_sym_eig": float(fit.max_symmetric_eigenvalues().max()),
        "init_max_sym_eig": float(sd._max_sym_eig(fit.A_init).max()),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", type=Path, help="write the results to this JSON file")
    parser.add_argument("--repeats", type=int, default=20, help="timed repeats per stage (median)")
    parser.add_argument("--solver", default="clarabel", choices=("clarabel", "scs"))
    parser.add_argument("--eps", type=float, default=1e-3)
    args = parser.parse_args(argv)

    t0 = time.perf_counter()
    import pydrake  # noqa: F401  (first Drake import, excluded from the targets)
    from pydrake.solvers import MathematicalProgram  # noqa: F401

    from hsmm_drake.learning import stable_ds as sd

    import_s = time.perf_counter() - t0

    rows = []
    for name, K, D, n_demos, n, target in CASES:
        X, Y, W = make_demos(K, D, n_demos, n)
        for formulation in FORMULATIONS:
            res = bench_case(sd, X, Y, W, formulation, args.solver, args.eps, args.repeats)
            res.update(case=name, K=K, D=D, n_samples=n_demos * n, formulation=formulation,
                       target_s=target, passed=res["total_s"] <= target)
            rows.append(res)

    header = f"{'case':<17} {'formulation':<10} {'LS init':>9} {'build':>9} {'solve':>9} {'total':>9} {'target':>7}  result  max eig (init)"
    print(f"stable_ds benchmark: solver={args.solver}, eps={args.eps:g}, median of {args.repeats} "
          f"after 1 warm-up; first Drake import {import_s * 1e3:.0f} ms (excluded)")
    print(header)
    print("-" * len(header))
    for r in rows:
        print(f"{r['case']:<17} {r['formulation']:<10} {r['ls_init_s'] * 1e3:7.2f}ms {r['build_s'] * 1e3:7.2f}ms "
              f"{r['solve_s'] * 1e3:7.2f}ms {r['total_s'] * 1e3:7.2f}ms {r['target_s']:6.1f}s  "
              f"{'PASS' if r['passed'] else 'FAIL':<6}  {r['max_sym_eig']:.4g} ({r['init_max_sym_eig']:.3g})")
    ok = all(r["passed"] for r in rows)
    print("ALL PASS" if ok else "SOME FAIL")

    if args.json:
        meta = {"python": platform.python_version(), "numpy": np.__version__,
                "drake": _drake_version(), "platform": platform.platform(),
                "solver": args.solver, "eps": args.eps, "repeats": args.repeats, "drake_import_s": import_s}
        args.json.write_text(json.dumps({"meta": meta, "results": rows}, indent=2))
        print(f"wrote {args.json}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
