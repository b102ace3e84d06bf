"""Benchmark: online step time of the weightings, and HSMM EM, side by side with references.

    python tests/benchmarks/bench_weighting.py [--json out.json] [--repeats 7]

Rows: the package's step (compiled kernels), the numpy fallback kernels, and the slow literal
reference of tests/literal.py (eq. (4)/(5) evaluated as printed, per step on a 60-step sequence).
Medians over repeats; the paper's MATLAB figures (0.4 ms HSMM, 0.3 ms HMM per step) are printed
beside them.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))          # tests/ for literal.py

from hsmm_drake import _kernels                                          # noqa: E402
from hsmm_drake.learning import GaussianHSMM                             # noqa: E402
from hsmm_drake.weighting import make_weighting                          # noqa: E402
from literal import densities, hmm_literal, hsmm_alpha_literal           # noqa: E402

PAPER_US = {"hsmm": 400.0, "hmm": 300.0}
TARGET_US = {("hsmm", 11): 15.0, ("hmm", 11): 5.0}


def left_right_model(K, D, dmax, rng):
    A = np.eye(K, k=1)
    return GaussianHSMM.from_params(np.eye(K)[0], A, rng.normal(size=(K, D)) * 2, np.array([np.eye(D)] * K),
                                    np.full(K, 0.4 * dmax), np.full(K, (0.1 * dmax) ** 2), dmax=dmax)


def time_steps(w, X, repeats):
    per = []
    for _ in range(repeats):
        w.reset()
        t0 = time.perf_counter()
        for x in X:
            w.step(x)
        per.append((time.perf_counter() - t0) / len(X) * 1e6)
    return float(np.median(per))


def numpy_kernel_us(name, w, X, repeats):
    """The same filter with the numpy fallback kernels (monkeypatched for this measurement)."""
    saved = (_kernels.hsmm_step, _kernels.hmm_advance, _kernels.softmax, _kernels.log_gauss)
    _kernels.hsmm_step, _kernels.hmm_advance = _kernels.hsmm_step_numpy, _kernels.hmm_advance_numpy
    _kernels.softmax, _kernels.log_gauss = _kernels.softmax_numpy, _kernels.log_gauss_numpy
    try:
        return time_steps(w, X, repeats)
    finally:
        _kernels.hsmm_step, _kernels.hmm_advance, _kernels.softmax, _kernels.log_gauss = saved


def literal_us(name, model, X):
    dens = densities(X, model.means_, model.covars_)
    t0 = time.perf_counter()
    if name in ("hsmm", "thsmm"):
        hsmm_alpha_literal(model.startprob_, model.transmat_, model.duration_pmf(), dens, name == "thsmm")
    elif name in ("hmm", "thmm"):
        hmm = model.to_hmm()
        hmm_literal(hmm.startprob_, hmm.transmat_, dens, name == "thmm")
    else:
        return float("nan")
    return (time.perf_counter() - t0) / len(X) * 1e6


def bench_steps(repeats):
    rows = []
    rng = np.random.default_rng(0)
    for K, dmax, D in ((6, 80, 2), (11, 100, 3)):
        model = left_right_model(K, D, dmax, rng)
        X = model.sample(2000, random_state=1)[0]
        for name in ("hsmm", "thsmm", "hmm", "gmm"):
            w = make_weighting(name, model)
            time_steps(w, X[:50], 1)                       # compile / warm up
            rows.append({"mechanism": name, "K": K, "dmax": dmax, "D": D,
                         "step_us": time_steps(w, X, repeats),
                         "numpy_kernels_us": numpy_kernel_us(name, w, X[:500], repeats),
                         "literal_us": literal_us(name, model, X[:60]),
                         "paper_us": PAPER_US.get(name.lstrip("t"), float("nan")),
                         "target_us": TARGET_US.get((name, K), float("nan"))})
    return rows


def bench_em(repeats):
    rng = np.random.default_rng(2)
    true = left_right_model(6, 2, 80, rng)
    true.duration_means_[:] = 33.0
    true.duration_vars_[:] = 16.0
    demos = [true.sample(200, random_state=s)[0] for s in range(5)]
    GaussianHSMM(6, n_iter=2).fit(demos)                   # compile
    totals, per_iter, iters = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = GaussianHSMM(6).fit(demos)
        dt = time.perf_counter() - t0
        totals.append(dt)
        per_iter.append(dt / m.n_iter_ * 1e3)
        iters.append(m.n_iter_)
    return {"demos": "5 x 200", "K": 6, "D": 2, "dmax": m.dmax_, "fit_s": float(np.median(totals)),
            "ms_per_iteration": float(np.median(per_iter)), "iterations": int(np.median(iters)), "target_s": 2.0}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", type=Path, help="write the results to this JSON file")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    rows, em = bench_steps(args.repeats), bench_em(max(3, args.repeats // 2))
    print(f"online step, median of {args.repeats} runs over 2000 steps (numba={_kernels.HAVE_NUMBA})")
    print(f"{'mechanism':9s} {'K':>3s} {'dmax':>4s} {'D':>2s} {'step us':>8s} {'numpy us':>9s} {'literal us':>11s} "
          f"{'paper us':>9s} {'target':>7s} {'result':>6s} {'vs literal':>10s}")
    ok = True
    for r in rows:
        res = ""
        if np.isfinite(r["target_us"]):
            res = "PASS" if r["step_us"] <= r["target_us"] else "FAIL"
            ok &= res == "PASS"
        print(f"{r['mechanism']:9s} {r['K']:3d} {r['dmax']:4d} {r['D']:2d} {r['step_us']:8.2f} {r['numpy_kernels_us']:9.2f} "
              f"{r['literal_us']:11.1f} {r['paper_us']:9.0f} {r['target_us']:7.1f} {res:>6s} "
              f"{r['literal_us'] / r['step_us']:9.0f}x")
    em_ok = em["fit_s"] <= em["target_s"]
    ok &= em_ok
    print(f"\nHSMM EM ({em['demos']}, K={em['K']}, D={em['D']}, dmax={em['dmax']}): fit {em['fit_s']:.3f} s "
          f"({em['iterations']} iterations, {em['ms_per_iteration']:.2f} ms each); target {em['target_s']} s: "
          f"{'PASS' if em_ok else 'FAIL'}")
    if args.json:
        args.json.write_text(json.dumps({"steps": rows, "em": em, "all_pass": bool(ok), "python": platform.python_version(),
                                         "numpy": np.__version__, "numba": _kernels.HAVE_NUMBA}, indent=2))
        print(f"wrote {args.json}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
