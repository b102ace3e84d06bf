"""Speed of the melody task (a script, not collected by pytest).

    python tests/benchmarks/bench_melody.py [--model PATH] [--runs 10] [--processes 2]
                                            [--breakdown] [--json PATH]

Prints (targets in brackets):
    rtf            one reproduction (tHSMM, no perturbation, no recording): simulated time over
                   the wall time of Simulator.AdvanceTo (>= 10), median of --repeats, and end to end
                   with the build
    sweep_seconds  the sweep of diagrams/melody.py: --runs holds x 2 weightings in parallel (<= 300)
With --breakdown, also the exclusive time of each Python system in one reproduction (_breakdown.py).
Without --model the skill is learned first (two kinesthetic demonstrations).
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
from hsmm_drake.scenes.melody import MelodyTask
from hsmm_drake.skill import Skill

TASK = MelodyTask()


def build(skill, weighting="thsmm"):
    return robot_task.build_run(TASK, skill, weighting)


def time_reproduction(skill, duration):
    return timed(lambda: build(skill), duration)[0]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", type=Path, default=None)
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--processes", type=int, default=None)
    parser.add_argument("--repeats", type=int, default=3, help="reproductions timed (the median is reported)")
    parser.add_argument("--breakdown", action="store_true")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore", category=RuntimeWarning, module="hsmm_drake.learning")
    duration = TASK.run_duration
    tmp = tempfile.TemporaryDirectory()
    if args.model is None:
        t0 = time.perf_counter()
        skill = robot_task.learn(TASK)
        model = skill.save(Path(tmp.name) / "melody_model.npz")
        print(f"learned in {time.perf_counter() - t0:.1f} s")
    else:
        model, skill = args.model, Skill.load(args.model)

    time_reproduction(skill, 1.0)                          # warm up (imports, numba caches)
    timings = [time_reproduction(skill, duration) for _ in range(args.repeats)]
    median = report_reproductions(timings)
    out = {"machine": platform.platform(), "processor": platform.processor(), "reproduction": median,
           "reproductions": timings}

    if args.breakdown:
        with instrument() as breakdown:
            built = build(skill)
            t0 = time.perf_counter()
            built.simulate(duration)
            wall = time.perf_counter() - t0
        rows = breakdown.report(wall, round(duration / built.scenario.control_period))
        print_breakdown(rows, wall, duration)
        out["breakdown"] = {"wall_s": wall, "rows": rows}

    normal = {w: robot_task.run(TASK, skill, w) for w in TASK.weightings}
    jobs = TASK.hold_jobs(normal, args.runs, seed=0)
    t0 = time.perf_counter()
    robot_task.sweep(TASK, model, jobs, args.processes)
    sweep_s = time.perf_counter() - t0
    print(f"sweep: {len(jobs)} runs ({args.runs} holds x 2 weightings) in {sweep_s:.1f} s (target <= 300)")
    out.update(sweep_seconds=sweep_s, sweep_runs=len(jobs))
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
        print(f"json: {args.json}")


if __name__ == "__main__":
    main()
