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

from hsmm_drake.scenes import robot_task
from hsmm_drake.scenes.railway_task import RailwayTask
from hsmm_drake.skill import Skill

TASK = RailwayTask()


def time_reproduction(skill, config, weighting="gmm", control_period=0.002):
    times, built, simulator = timed(lambda: robot_task.build_run(TASK, skill, weighting,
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
    config = TASK.config
    tmp = tempfile.TemporaryDirectory()
    if args.model is None:
        t0 = time.perf_counter()
        skill = robot_task.learn(TASK)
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
            built = robot_task.build_run(TASK, skill, "gmm")
            t0 = time.perf_counter()
            built.simulate(config.run_duration)
            wall = time.perf_counter() - t0
        rows = breakdown.report(wall, round(config.run_duration / built.scenario.control_period))
        print_breakdown(rows, wall, config.run_duration)
        out["breakdown"] = {"wall_s": wall, "rows": rows}

    normal = {w: robot_task.run(TASK, skill, w) for w in TASK.weightings}
    jobs = TASK.hold_jobs(normal, args.runs, seed=0)
    t0 = time.perf_counter()
    sweep = robot_task.sweep(TASK, model, jobs, args.processes)
    sweep_s = time.perf_counter() - t0
    derailed = {w: sum(r.metrics["track"]["derailed"] for r in sweep if r.job.weighting == w) for w in ("gmm", "thsmm")}
    print(f"sweep: {len(jobs)} runs ({args.runs} holds x 2 weightings) in {sweep_s:.1f} s (target <= 300); "
          f"derailed: gmm {derailed['gmm']}/{args.runs}, thsmm {derailed['thsmm']}/{args.runs}")
    out.update(sweep_seconds=sweep_s, sweep_runs=len(jobs), sweep_derailed=derailed)
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
        print(f"json: {args.json}")


if __name__ == "__main__":
    main()
