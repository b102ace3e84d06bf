"""Speed of the model railway task (a script, not collected by pytest).

    python tests/benchmarks/bench_railway.py [--model PATH] [--runs 10] [--processes 2]
                                             [--breakdown] [--json PATH]

Prints (targets of the railway issue in brackets):
    rtf            one reproduction (GMM, no perturbation, no recording): simulated time over the
                   wall time of Simulator.AdvanceTo (>= 10), median of --repeats, and end to end with
                   the diagram build
    sweep_seconds  the sweep of diagrams/railway.py: --runs holds x 2 weightings in parallel (<= 300)
With --breakdown, also the exclusive time of each Python system in one reproduction (_breakdown.py).
Without --model the skill is learned first (two kinesthetic demonstrations, ~7 s).
"""

import argparse
import json
import platform
import tempfile
import time
import warnings
from pathlib import Path

from _breakdown import instrument, print_breakdown, report_reproductions
from _breakdown import time_reproduction as timed

from hsmm_drake.scenes.railway_task import (RailwayConfig, build_railway_diagram, learn, run_railway,
                                            sweep_jobs, sweep_worker)
from hsmm_drake.scenes.robot_task import run_parallel
from hsmm_drake.skill import Skill


def time_reproduction(skill, config, weighting="gmm", control_period=0.002):
    times, built, simulator = timed(lambda: build_railway_diagram(skill, config, weighting,
                                                                  control_period=control_period),
                                    config.run_duration)
    assert built.monitors["track"].derailment(simulator.get_context()) is None
    return times


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", type=Path, default=None)
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--processes", type=int, default=None)
    parser.add_argument("--repeats", type=int, default=3, help="reproductions timed (the median is reported)")
    parser.add_argument("--breakdown", action="store_true")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--control-period", type=float, default=0.002,
                        help="plant and control step (s) of the timed reproductions; the paper's is 0.002")
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore", category=RuntimeWarning, module="hsmm_drake.learning")
    config = RailwayConfig()
    tmp = tempfile.TemporaryDirectory()
    if args.model is None:
        t0 = time.perf_counter()
        skill = learn(config)
        model = skill.save(Path(tmp.name) / "railway_model.npz")
        print(f"learned in {time.perf_counter() - t0:.1f} s")
    else:
        model, skill = args.model, Skill.load(args.model)

    time_reproduction(skill, config)                       # warm up (imports, numba caches)
    timings = [time_reproduction(skill, config, control_period=args.control_period) for _ in range(args.repeats)]
    median = report_reproductions(timings)
    out = {"machine": platform.platform(), "processor": platform.processor(), "reproduction": median,
           "control_period": args.control_period,
           "reproductions": timings}

    if args.breakdown:
        with instrument() as breakdown:
            built = build_railway_diagram(skill, config, "gmm")
            t0 = time.perf_counter()
            built.simulate(config.run_duration)
            wall = time.perf_counter() - t0
        rows = breakdown.report(wall, round(config.run_duration / built.scenario.control_period))
        print_breakdown(rows, wall, config.run_duration)
        out["breakdown"] = {"wall_s": wall, "rows": rows}

    normal = {w: run_railway(skill, config, w) for w in ("thsmm", "gmm")}
    jobs = sweep_jobs(model, normal, args.runs, seed=0)
    t0 = time.perf_counter()
    sweep = run_parallel(sweep_worker, jobs, args.processes, label="railway")
    sweep_s = time.perf_counter() - t0
    derailed = {w: sum(r["track"]["derailed"] for r in sweep if r["weighting"] == w) for w in ("gmm", "thsmm")}
    print(f"sweep: {len(jobs)} runs ({args.runs} holds x 2 weightings) in {sweep_s:.1f} s (target <= 300); "
          f"derailed: gmm {derailed['gmm']}/{args.runs}, thsmm {derailed['thsmm']}/{args.runs}")
    out.update(sweep_seconds=sweep_s, sweep_runs=len(jobs), sweep_derailed=derailed)
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
        print(f"json: {args.json}")


if __name__ == "__main__":
    main()
