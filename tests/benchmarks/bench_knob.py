"""The time-space knob (``make_weighting("timespace", model, time=lam)``) between its corners.

    python tests/benchmarks/bench_knob.py [--shapes Sshape,Angle] [--workers 2] [--json out.json]

For the S-shape experiment (from the demonstrations' mean start, against their mean path) and for
every LASA shape (from each demonstration's start, against that demonstration, averaged), over 11
values of lam with the paper's hold (iterations 95-160 of 260):

- skipped fraction of the path after the hold (``metrics.skipped_fraction``, tolerance 10 % of the
  span): should not decrease with lam (by more than 0.02);
- timing lag after the hold (``metrics.timing_lag``: 1 = delayed by the whole hold, 0 = on
  time): should not increase with lam (by more than 0.02);
  both against the same weighting's unperturbed reproduction: what the hold changed;
- unperturbed RMSE (T = 200): at most the worse corner's plus 10 %.

It also reports the HSMM's skip and lag and the lam closest to them, and the step time of the knob
beside the HSMM's at K = 11, dmax = 100 (median of repeats, numba kernels).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_lasa import lasa_shapes  # noqa: E402

LAMS = np.linspace(0.0, 1.0, 11)
HOLD, T_PERTURBED, T_NORMAL = (95, 160), 260, 200


def hold_metrics(skill, weighting_factory, start, path):
    """Skip and lag measured against the same weighting's unperturbed reproduction (what the skill
    would have done without the hold), so a corner's own inaccuracy is not counted as skipping;
    RMSE of the unperturbed reproduction against ``path``."""
    from hsmm_drake.metrics import skipped_fraction, timing_lag

    span = float(np.linalg.norm(np.ptp(np.vstack(skill.demos), axis=0)))
    Xn, _ = skill.rollout(weighting_factory(), start, T_PERTURBED)
    Xp, _ = skill.rollout(weighting_factory(), start, T_PERTURBED, hold=[HOLD])
    first, last = HOLD
    return (skipped_fraction(Xp[last:], Xn, Xp[first - 1], 0.1 * span),
            timing_lag(Xp, Xn, Xn, HOLD),
            float(np.sqrt(np.mean(np.sum((Xn[:len(path)] - path) ** 2, axis=1)))))


def curves(skill, cases):
    """(11, 3) knob curve and (3,) HSMM point, averaged over the (start, path) cases."""
    knob = np.mean([[hold_metrics(skill, lambda lam=lam: skill.weighting("timespace", time=lam), s, p)
                     for lam in LAMS] for s, p in cases], axis=0)
    hsmm = np.mean([hold_metrics(skill, lambda: skill.weighting("hsmm"), s, p) for s, p in cases], axis=0)
    return knob, hsmm


def evaluate(args) -> dict:
    shape, experiment = args
    warnings.filterwarnings("ignore")
    from hsmm_drake.data import load_lasa
    from hsmm_drake.scenes.s_shape import SShapeConfig, learn

    if experiment:
        skill = learn(SShapeConfig())
        cases = [(skill.start, np.mean(skill.demos, axis=0))]
    else:
        demos, dt = load_lasa(shape, T_NORMAL)
        from hsmm_drake.skill import Skill
        skill = Skill.fit(demos, dt, 6, order=1)
        cases = [(x[0], x) for x in demos]
    knob, hsmm = curves(skill, cases)
    skip, lag, rmse = knob.T
    flags = {"skip_monotone": bool(np.all(np.diff(skip) >= -0.02)),
             "lag_monotone": bool(np.all(np.diff(lag) <= 0.02)),
             "rmse_bounded": bool(np.all(rmse <= 1.1 * max(rmse[0], rmse[-1])))}
    nearest = float(LAMS[np.argmin(np.abs(skip - hsmm[0]) + np.abs(lag - hsmm[1]))])
    return {"shape": "S-shape experiment" if experiment else shape, "stability": skill.stability,
            "skip": skip.tolist(), "lag": lag.tolist(), "rmse": rmse.tolist(),
            "hsmm": {"skip": float(hsmm[0]), "lag": float(hsmm[1]), "rmse": float(hsmm[2]), "nearest_lam": nearest},
            **flags}


def step_times(K=11, D=3, dmax=100, repeats=7, n=2000) -> dict:
    """Median step time (us) of the knob and of the HSMM filter on one random model."""
    from hsmm_drake.learning import GaussianHSMM
    from hsmm_drake.weighting import make_weighting

    rng = np.random.default_rng(0)
    A = np.zeros((K, K))
    A[np.arange(K - 1), np.arange(1, K)] = 1.0
    model = GaussianHSMM.from_params(np.eye(K)[0], A, rng.normal(size=(K, D)), np.array([np.eye(D)] * K),
                                     rng.uniform(20, 40, K), rng.uniform(10, 30, K), dmax=dmax)
    X = rng.normal(size=(n, D))
    out = {}
    for label, name, opts in (("hsmm", "hsmm", {}), ("timespace (lam = 0.5)", "timespace", {"time": 0.5}),
                              ("timespace (per state)", "timespace", {"time": np.linspace(0, 1, K)})):
        w = make_weighting(name, model, **opts)
        state = w.initial_state()
        for x in X[:50]:                                   # compile / warm up
            state, _ = w.advance(state, x)
        runs = []
        for _ in range(repeats):
            state = w.initial_state()
            t0 = time.perf_counter()
            for x in X:
                state, _ = w.advance(state, x)
            runs.append((time.perf_counter() - t0) / n * 1e6)
        out[label] = float(np.median(runs))
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--shapes", help="comma-separated LASA shapes (default: all 30)")
    parser.add_argument("--workers", type=int, default=2, help="processes over shapes (default 2)")
    parser.add_argument("--json", type=Path, help="write the results here")
    args = parser.parse_args(argv)
    shapes = args.shapes.split(",") if args.shapes else lasa_shapes()
    jobs = [("Sshape", True)] + [(s, False) for s in shapes]
    t0 = time.perf_counter()
    if args.workers > 1:
        with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
            results = pool.map(evaluate, jobs, chunksize=1)
    else:
        results = [evaluate(j) for j in jobs]
    print(f"time-space knob, lam = {', '.join(f'{v:g}' for v in LAMS)}; hold {HOLD[0]}-{HOLD[1]} of {T_PERTURBED}")
    print(f"{'shape':19s} {'stab':5s} {'skip (lam 0 .. 1)':58s} {'lag':58s} {'rmse 0/mid/1':15s} flags  hsmm~lam")
    for r in results:
        flags = "".join(c if r[k] else c.lower() for c, k in (("S", "skip_monotone"), ("L", "lag_monotone"),
                                                              ("R", "rmse_bounded")))
        rm = r["rmse"]
        print(f"{r['shape']:19s} {r['stability'][:4]:5s} {' '.join(f'{v:4.2f}' for v in r['skip'])} "
              f"{' '.join(f'{v:5.2f}' for v in r['lag'])} {rm[0]:4.1f}/{max(rm):4.1f}/{rm[-1]:4.1f}  {flags}"
              f"   {r['hsmm']['nearest_lam']:.1f}")
    n = len(results)
    summary = {k: int(sum(r[k] for r in results)) for k in ("skip_monotone", "lag_monotone", "rmse_bounded")}
    print(f"\nof {n}: skip non-decreasing {summary['skip_monotone']} ({summary['skip_monotone'] / n:.0%}), "
          f"lag non-increasing {summary['lag_monotone']} ({summary['lag_monotone'] / n:.0%}), RMSE within the "
          f"worse corner + 10 % {summary['rmse_bounded']} ({summary['rmse_bounded'] / n:.0%})")
    steps = step_times()
    print("step time (us, K = 11, D = 3, dmax = 100, median of 7 x 2000 steps): "
          + ", ".join(f"{k} {v:.2f}" for k, v in steps.items())
          + f"; ratio to the HSMM {steps['timespace (lam = 0.5)'] / steps['hsmm']:.2f} (uniform), "
          f"{steps['timespace (per state)'] / steps['hsmm']:.2f} (per state)")
    print(f"({time.perf_counter() - t0:.0f} s)")
    if args.json:
        args.json.write_text(json.dumps({"results": results, "summary": summary, "step_us": steps}, indent=1))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
