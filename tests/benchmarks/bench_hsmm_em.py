"""Benchmark of the HSMM EM: time per iteration, peak memory on long demonstrations, exact posteriors.

Sections (every measurement runs in a fresh worker process, so that its peak memory is its own):

    em      EM time per iteration, 5 x 200 S-shape demonstrations (LASA), K = 6, 30 iterations;
            with ``--baseline REV`` the same run of the package as of git revision REV, side by
            side, the two interleaved (new, old, new, old, ...). Target: new <= 1.2 x old.
    long    one 3-D demonstration of 5,000 and of 20,000 samples (the same smooth motion recorded
            4 x longer), K = 8: peak memory (process maximum RSS and numpy's traced peak), time per
            iteration over the first 10 iterations, and a full fit with the default settings
            (iterations, convergence). Target: 20,000 samples under 1 GB. The baseline is run
            on 5,000 samples, and on 20,000 under a 6 GiB address-space limit.
    post    posteriors of random models 0, 3, 10 and 1000 sd off the data against the literal
            extended-precision smoother of tests/exact_smoothers.py: NaN count and the largest
            difference (target 0 and 1e-9).

Usage::

    python tests/benchmarks/bench_hsmm_em.py [--json out.json] [--repeats N] [--baseline REV]
                                            [--sections em,long,post]

Not collected by pytest (file name ``bench_*``; no ``test_`` functions).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
OFFSETS = (0.0, 3.0, 10.0, 1000.0)


# ---- worker side ---------------------------------------------------------------------------------
def long_demo(n: int, seed: int = 0) -> np.ndarray:
    """One smooth 3-D motion (about 0.3 m across) sampled n times, with 1 mm of noise: the same path
    for every n, as if the same movement were recorded at a higher rate or more slowly."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, n)
    freqs = np.array([[1.0, 2.0, 3.0], [1.5, 2.5, 0.5], [0.7, 1.3, 2.1]])
    phases = rng.uniform(0, 2 * np.pi, size=(3, 3))
    X = np.stack([0.1 * np.sin(2 * np.pi * freqs[d] * s[:, None] + phases[d]).sum(axis=1) for d in range(3)], axis=1)
    return X + 0.001 * rng.standard_normal(X.shape)


def worker(task: dict) -> dict:
    import resource
    import tracemalloc

    import hsmm_drake
    from hsmm_drake.learning import GaussianHSMM

    out = {"package": str(Path(hsmm_drake.__file__).parent)}
    if task.get("address_limit"):
        resource.setrlimit(resource.RLIMIT_AS, (task["address_limit"], task["address_limit"]))
    warnings.simplefilter("ignore")
    if task["kind"] == "em":
        from hsmm_drake.data import load_lasa
        demos = load_lasa("Sshape", 200)[0][:5]
        GaussianHSMM(6, n_iter=2).fit(demos)                         # compile
        times = []
        for _ in range(task["repeats"]):
            t0 = time.perf_counter()
            model = GaussianHSMM(6, n_iter=task["n_iter"], tol=0.0).fit(demos)
            times.append((time.perf_counter() - t0) / model.n_iter_ * 1e3)
        out.update(ms_per_iteration=times, dmax=model.dmax_)
    elif task["kind"] == "long":
        X = long_demo(task["n"])
        GaussianHSMM(3, n_iter=1).fit([X[:300]])                   # compile outside the measurement
        tracemalloc.start()
        t0 = time.perf_counter()
        try:
            kwargs = {"n_iter": task["n_iter"], "tol": 0.0} if task["n_iter"] else {}
            model = GaussianHSMM(8, **kwargs).fit([X])
        except MemoryError:
            out.update(error="MemoryError")
            return out
        seconds = time.perf_counter() - t0
        out.update(n=task["n"], seconds=seconds, iterations=model.n_iter_, converged=bool(model.converged_),
                   ms_per_iteration=seconds / model.n_iter_ * 1e3, dmax=model.dmax_,
                   traced_peak_mb=tracemalloc.get_traced_memory()[1] / 1e6,
                   support=[int(w) for w in np.ptp(getattr(model, "duration_support_", np.zeros((8, 2))), axis=1) + 1]
                   if hasattr(model, "duration_support_") else None)
    elif task["kind"] == "post":
        out.update(posterior_errors(task["cases"]))
    out["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3
    return out


def posterior_errors(n_cases: int) -> dict:
    sys.path.insert(0, str(REPO / "tests"))
    from exact_smoothers import hsmm_smoother
    from test_posteriors import off_data, random_gaussians, random_pmf, random_transmat

    from hsmm_drake.learning import hsmm as hsmm_module
    rows = {}
    for offset in OFFSETS:
        worst = {"compiled": 0.0, "numpy": 0.0}
        nans, cases = 0, 0
        for seed in range(n_cases):
            rng = np.random.default_rng(seed)
            K, D, dmax = int(rng.integers(2, 5)), int(rng.integers(1, 3)), int(rng.integers(2, 10))
            g = random_gaussians(rng, K, D)
            pi, A = rng.dirichlet(np.ones(K)), random_transmat(rng, K, True, bool(seed % 2))
            pmf = random_pmf(rng, K, dmax, bool(seed % 3))
            log_b = g.log_pdf(off_data(rng, g, int(rng.integers(K, 30)), offset))
            censored = bool(seed % 5 == 0)
            want = hsmm_smoother(log_b, pi, A, pmf, censored)
            if not np.isfinite(want["log_likelihood"]):
                continue
            cases += 1
            for name, path in (("compiled", hsmm_module.forward_backward), ("numpy", hsmm_module.forward_backward_numpy)):
                got = path(log_b, pi, A, pmf, censored)
                nans += int(sum(np.isnan(got[k]).sum() for k in ("gamma", "start", "trans", "durations")))
                worst[name] = max(worst[name], max(float(np.abs(got[k] - want[k]).max())
                                                   for k in ("gamma", "start", "trans", "durations")))
        rows[str(offset)] = {"cases": cases, "nan": nans, "max_abs_error_compiled": worst["compiled"],
                             "max_abs_error_numpy": worst["numpy"]}
    return {"offsets": rows}


# ---- parent side ---------------------------------------------------------------------------------
def run_worker(task: dict, baseline: Path | None = None) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(baseline if baseline else REPO) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.run([sys.executable, __file__, "--worker", json.dumps(task)], env=env,
                          capture_output=True, text=True, cwd=str(baseline or REPO))
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-1:] or ["no output"]
        return {"error": f"worker failed: {tail[0]}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def extract_baseline(rev: str) -> Path:
    target = Path(tempfile.mkdtemp(prefix="hsmm_drake_baseline_"))
    archive = subprocess.run(["git", "-C", str(REPO), "archive", rev, "hsmm_drake"], capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(target)], input=archive.stdout, check=True)
    return target


def bench_em(repeats: int, baseline: Path | None) -> dict:
    new, old = [], []
    for _ in range(2):                                  # interleaved rounds
        r = run_worker({"kind": "em", "repeats": repeats, "n_iter": 30})
        new += r.get("ms_per_iteration", [])
        if baseline:
            r_old = run_worker({"kind": "em", "repeats": repeats, "n_iter": 30}, baseline)
            old += r_old.get("ms_per_iteration", [])
    out = {"case": "5 x 200 S-shape, K=6, 30 iterations", "dmax": r.get("dmax"), "package": r.get("package"),
           "new_ms_per_iteration": statistics.median(new)}
    if old:
        out["baseline_ms_per_iteration"] = statistics.median(old)
        out["baseline_package"] = r_old.get("package")
        out["ratio_new_over_baseline"] = out["new_ms_per_iteration"] / out["baseline_ms_per_iteration"]
    return out


def bench_long(baseline: Path | None) -> list[dict]:
    rows = []
    for n in (5000, 20000):
        timed = run_worker({"kind": "long", "n": n, "n_iter": 10})
        full = run_worker({"kind": "long", "n": n, "n_iter": 0})
        row = {"n": n, "code": "new", "ms_per_iteration_first_10": timed.get("ms_per_iteration"),
               "max_rss_mb": max(timed.get("max_rss_mb", 0), full.get("max_rss_mb", 0)),
               "traced_peak_mb": max(timed.get("traced_peak_mb", 0), full.get("traced_peak_mb", 0)),
               "dmax": timed.get("dmax"), "full_fit_iterations": full.get("iterations"),
               "full_fit_converged": full.get("converged"), "full_fit_seconds": full.get("seconds"),
               "support_widths": full.get("support"), "error": timed.get("error") or full.get("error")}
        rows.append(row)
        if baseline:
            limit = 6 * 2**30 if n > 5000 else 0
            old = run_worker({"kind": "long", "n": n, "n_iter": 10, "address_limit": limit}, baseline)
            rows.append({"n": n, "code": "baseline" + (" (6 GiB limit)" if limit else ""),
                         "ms_per_iteration_first_10": old.get("ms_per_iteration"),
                         "max_rss_mb": old.get("max_rss_mb"), "traced_peak_mb": old.get("traced_peak_mb"),
                         "dmax": old.get("dmax"), "error": old.get("error")})
    return rows


def fmt(x, spec):
    return format(x, spec) if isinstance(x, (int, float)) else str(x)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", type=Path, help="write the results to this JSON file")
    parser.add_argument("--repeats", type=int, default=5, help="fits per worker in the em section")
    parser.add_argument("--baseline", help="git revision to compare with (e.g. the commit before a change)")
    parser.add_argument("--sections", default="em,long,post")
    parser.add_argument("--cases", type=int, default=200, help="random models per offset in the post section")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(json.loads(args.worker))))
        return 0
    sections = set(args.sections.split(","))
    baseline = extract_baseline(args.baseline) if args.baseline else None
    results = {"machine": platform.platform(), "python": platform.python_version(), "baseline": args.baseline}
    if "em" in sections:
        em = results["em"] = bench_em(args.repeats, baseline)
        print(f"EM time per iteration, {em['case']} (dmax {em['dmax']}), median of {2 * args.repeats} fits:")
        line = f"  new {em['new_ms_per_iteration']:.2f} ms"
        if "baseline_ms_per_iteration" in em:
            verdict = "PASS" if em["ratio_new_over_baseline"] <= 1.2 else "FAIL"
            line += (f"   baseline ({args.baseline}) {em['baseline_ms_per_iteration']:.2f} ms   "
                     f"ratio {em['ratio_new_over_baseline']:.2f} (target <= 1.20) {verdict}")
        print(line)
    if "long" in sections:
        rows = results["long"] = bench_long(baseline)
        print("\none 3-D demonstration, K = 8 (time per iteration: first 10 iterations; full fit: default settings)")
        print(f"{'N':>6s} {'code':24s} {'dmax':>5s} {'ms/iter':>8s} {'max RSS MB':>10s} {'traced MB':>9s} "
              f"{'full fit: iters':>15s} {'conv':>5s} {'s':>6s}  result")
        for r in rows:
            result = r.get("error") or ""
            if r["code"] == "new" and r["n"] == 20000 and not result:
                result = "PASS (< 1 GB)" if r["max_rss_mb"] < 1000 else "FAIL (>= 1 GB)"
            print(f"{r['n']:6d} {r['code']:24s} {fmt(r.get('dmax'), '5d'):>5s} "
                  f"{fmt(r.get('ms_per_iteration_first_10'), '8.0f'):>8s} {fmt(r.get('max_rss_mb'), '10.0f'):>10s} "
                  f"{fmt(r.get('traced_peak_mb'), '9.1f'):>9s} {fmt(r.get('full_fit_iterations'), '15d'):>15s} "
                  f"{fmt(r.get('full_fit_converged'), ''):>5s} {fmt(r.get('full_fit_seconds'), '6.1f'):>6s}  {result}")
    if "post" in sections:
        post = results["post"] = run_worker({"kind": "post", "cases": args.cases})
        print(f"\nposteriors against the extended-precision expanded-chain smoother ({args.cases} random models per offset)")
        print(f"{'offset (sd)':>11s} {'cases':>6s} {'NaN':>4s} {'max |diff| compiled':>20s} {'max |diff| numpy':>17s}")
        for offset, r in post.get("offsets", {}).items():
            print(f"{float(offset):11.0f} {r['cases']:6d} {r['nan']:4d} {r['max_abs_error_compiled']:20.2e} "
                  f"{r['max_abs_error_numpy']:17.2e}")
    if baseline:
        shutil.rmtree(baseline, ignore_errors=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
