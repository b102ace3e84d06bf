"""Which number of states BIC picks, and whether EM converges, on LASA and on the robot demonstrations.

    LASA    all 30 shapes, ``load_lasa(shape, 200)`` (7 demonstrations of 200 samples): the K = 6
            HSMM fit with the default settings (iterations, converged before the cap?), and the K
            that ``select_n_states`` picks by BIC among ``--lasa-candidates`` (and by AIC).
    robots  the melody (paper: K = 11) and railway (paper: K = 8) demonstrations, learned as
            ``robot_task.learn_skill`` does (every ``downsample``-th sample, reg = 1e-4 m^2 absolute,
            n_iter = 300): convergence of the paper's K, and the K picked by BIC among
            ``--robot-candidates``. The demonstrations are recorded with the Drake teacher (about
            4 s each task) unless ``--robot-demos`` names an .npz written by an earlier run.

Usage::

    python tests/benchmarks/bench_model_selection.py [--json out.json] [--shapes Sshape,Line]
        [--lasa-candidates 2-12] [--robot-candidates 2-30] [--robot-demos demos.npz] [--no-robots]

Not collected by pytest (file name ``bench_*``; no ``test_`` functions).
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

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # run from a source checkout

from hsmm_drake.data import load_lasa  # noqa: E402
from hsmm_drake.learning import GaussianHSMM, select_n_states  # noqa: E402

LASA_SHAPES = ("Angle BendedLine CShape DoubleBendedLine GShape JShape JShape_2 Khamesh LShape Leaf_1 Leaf_2 Line "
               "NShape PShape RShape Saeghe Sharpc Sine Snake Spoon Sshape Trapezoid WShape Worm Zshape heee "
               "Multi_Models_1 Multi_Models_2 Multi_Models_3 Multi_Models_4").split()
PAPER_K = {"melody": 11, "railway": 8}


def k_range(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def shown(k, candidates):
    """A pick at the largest candidate is marked '+': the criterion was still decreasing there."""
    return f"{k}+" if k == max(candidates) else str(k)


def pick(table, criterion):
    finite = [r for r in table if np.isfinite(r.get(criterion, np.inf))]
    return min(finite, key=lambda r: r[criterion])["n_states"]


def bench_lasa(shapes, candidates) -> list[dict]:
    rows = []
    for shape in shapes:
        demos, _ = load_lasa(shape, 200)
        t0 = time.perf_counter()
        model = GaussianHSMM(6).fit(demos)
        fit_s = time.perf_counter() - t0
        best, table = select_n_states(demos, candidates)
        rows.append({"shape": shape, "k6_iterations": model.n_iter_, "k6_converged": bool(model.converged_),
                     "k6_cap": model.n_iter, "k6_seconds": fit_s, "bic_k": best, "aic_k": pick(table, "aic"),
                     "table": table})
    return rows


def robot_demos(path: Path | None):
    if path is not None and path.exists():
        data = np.load(path)
        return {"melody": [data["melody0"], data["melody1"]], "railway": [data["railway0"], data["railway1"]]}
    from hsmm_drake.scenes import melody, railway_task
    out = {"melody": melody.record_demonstrations(melody.MelodyConfig())[0],
           "railway": railway_task.record_demonstrations(railway_task.RailwayConfig())[0]}
    if path is not None:
        np.savez(path, melody0=out["melody"][0], melody1=out["melody"][1],
                 railway0=out["railway"][0], railway1=out["railway"][1])
    return out


def bench_robots(path, candidates) -> list[dict]:
    from hsmm_drake.scenes.melody import MelodyConfig
    from hsmm_drake.scenes.railway_task import RailwayConfig
    configs = {"melody": MelodyConfig(), "railway": RailwayConfig()}
    rows = []
    for task, raw in robot_demos(path).items():
        config = configs[task]
        demos = [np.asarray(x, dtype=float)[::config.downsample] for x in raw]
        kwargs = {"reg": config.reg, "reg_scale": 1.0, "n_iter": 300}       # as robot_task.learn_skill
        model = GaussianHSMM(config.n_states, **kwargs).fit(demos)
        best, table = select_n_states(demos, candidates, **kwargs)
        rows.append({"task": task, "paper_k": PAPER_K[task], "samples": [len(x) for x in demos],
                     "paper_k_iterations": model.n_iter_, "paper_k_converged": bool(model.converged_),
                     "cap": 300, "stop_reason": model.monitor_.stop_reason, "bic_k": best, "aic_k": pick(table, "aic"),
                     "table": table})
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", type=Path, help="write the results to this JSON file")
    parser.add_argument("--shapes", help="comma-separated LASA shapes (default: all 30)")
    parser.add_argument("--lasa-candidates", default="2-12")
    parser.add_argument("--robot-candidates", default="2-30")
    parser.add_argument("--robot-demos", type=Path, help="an .npz of the robot demonstrations (written if missing)")
    parser.add_argument("--no-robots", action="store_true")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore", RuntimeWarning)      # EM and dmax warnings are reported in the table
    shapes = args.shapes.split(",") if args.shapes else LASA_SHAPES
    results = {"machine": platform.platform(), "python": platform.python_version()}
    t0 = time.perf_counter()
    lasa = results["lasa"] = bench_lasa(shapes, k_range(args.lasa_candidates))
    print(f"LASA, 7 x 200 samples per shape: K = 6 fit (default settings) and the K chosen among "
          f"{args.lasa_candidates} ({time.perf_counter() - t0:.0f} s)")
    print(f"{'shape':18s} {'K=6 iterations':>14s} {'converged':>9s} {'BIC K':>6s} {'AIC K':>6s}")
    lc = k_range(args.lasa_candidates)
    for r in lasa:
        print(f"{r['shape']:18s} {r['k6_iterations']:14d} {str(r['k6_converged']):>9s} {shown(r['bic_k'], lc):>6s} "
              f"{shown(r['aic_k'], lc):>6s}")
    its = [r["k6_iterations"] for r in lasa]
    conv = sum(r["k6_converged"] for r in lasa)
    picks = np.array([r["bic_k"] for r in lasa])
    print(f"converged before the cap ({lasa[0]['k6_cap']}): {conv}/{len(lasa)}; iterations median {np.median(its):.0f}, "
          f"max {max(its)}; BIC picks K median {np.median(picks):.0f} (range {picks.min()}-{picks.max()}), "
          f"{int(np.sum(picks == max(lc)))} at the largest candidate")
    results["lasa_summary"] = {"converged": conv, "shapes": len(lasa), "iterations_median": float(np.median(its)),
                               "iterations_max": int(max(its)), "bic_k_median": float(np.median(picks))}
    if not args.no_robots:
        robots = results["robots"] = bench_robots(args.robot_demos, k_range(args.robot_candidates))
        print(f"\nrobot demonstrations (2 each), candidates {args.robot_candidates}")
        print(f"{'task':8s} {'samples':>12s} {'paper K':>7s} {'iterations':>10s} {'converged':>9s} {'BIC K':>6s} {'AIC K':>6s}")
        rc = k_range(args.robot_candidates)
        for r in robots:
            print(f"{r['task']:8s} {str(r['samples']):>12s} {r['paper_k']:7d} {r['paper_k_iterations']:10d} "
                  f"{str(r['paper_k_converged']):>9s} {shown(r['bic_k'], rc):>6s} {shown(r['aic_k'], rc):>6s}")
    print("('+': the largest candidate; the criterion was still decreasing there)")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
