"""The melody and the railway on other arms, beside the WAM (a script, not collected by pytest).

    PYTHONPATH=. python tests/benchmarks/bench_arms.py [--arms wam panda ur5] [--runs 10]
        [--railway panda] [--railway-runs 10] [--processes 2] [--json PATH]

Per arm of --arms (the melody): learns the skill from two kinesthetic demonstrations on that arm,
reproduces it unperturbed with tHSMM and GMM (timed: the real-time factor, build included), then
--runs holds of 1.1 s per weighting, beginning 0.1-0.6 s after the arm leaves white (the same
draws for every arm and weighting), in parallel processes. Each run logs the arm's joint state
and commanded torque at the control rate. Per arm of --railway: the railway's GMM reproduction
with --railway-runs holds in the first curve (as ``hsmm-drake railway``'s sweep).

Targets (the issue's), checked at the end:
    melody: every press in order; tHSMM's leave-white -> reach-red within 0.3 s of its
            unperturbed value, GMM's delayed by >= 0.8 s; no joint beyond its position limit
            (the smallest margin over the run >= 0); commanded torques within the effort limits;
            real-time factor at least half the WAM's (side by side, same process)
    railway: GMM keeps the train on the track in every run
"""

import argparse
import json
import multiprocessing
import platform
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from hsmm_drake.scenes import robot_task
from hsmm_drake.scenes.melody import KEY, MelodyTask
from hsmm_drake.scenes.railway_task import RailwayTask
from hsmm_drake.scenes.station import controller_of
from hsmm_drake.skill import Skill

HOLD = 1.1


class _Limits:
    """Mixin: log the arm's state and commanded torque; the result carries their extremes."""

    def add_monitors(self, builder, station):
        from pydrake.systems.primitives import LogVectorOutput

        monitors = super().add_monitors(builder, station)
        h = station.GetSubsystemByName("controller").control_period
        monitors["state_log"] = LogVectorOutput(station.GetOutputPort("wam.state"), builder, h)
        monitors["torque_log"] = LogVectorOutput(station.GetOutputPort("wam.torque_commanded"), builder, h)
        return monitors

    def make_result(self, common, run, context):
        result = super().make_result(common, run, context)
        arm = controller_of(run.station).plant
        n = arm.num_positions()
        q = run.monitors["state_log"].FindLog(context).data()[:n]
        tau = run.monitors["torque_log"].FindLog(context).data()
        low, high = arm.GetPositionLowerLimits()[:, None], arm.GetPositionUpperLimits()[:, None]
        margin = np.minimum(q - low, high - q)
        result.limits = {"min_limit_margin_rad": float(margin.min()),
                         "joint_at_min_margin": int(np.argmin(margin.min(axis=1))) + 1,
                         "max_torque_over_effort": float((np.abs(tau) / arm.GetEffortUpperLimits()[:, None]).max())}
        return result


class LoggedMelody(_Limits, MelodyTask):
    pass


class LoggedRailway(_Limits, RailwayTask):
    pass


def _worker(args):
    kind, robot, model, weighting, start, duration = args
    warnings.filterwarnings("ignore", category=RuntimeWarning)
    task = (LoggedMelody if kind == "melody" else LoggedRailway)(robot=robot)
    result = robot_task.run(task, Skill.load(model), weighting, start, duration)
    return {"weighting": weighting, "hold_start": start, "hold_duration": duration,
            **result.metrics(), **result.limits}


def _run_all(jobs, processes):
    ctx = multiprocessing.get_context("spawn")          # Drake objects are not fork-safe
    with ctx.Pool(processes) as pool:
        return list(pool.map(_worker, jobs))


def _timed_normal(task, skill, weighting):
    t0 = time.perf_counter()
    result = robot_task.run(task, skill, weighting)
    return result, task.run_duration / (time.perf_counter() - t0)


def melody_arm(robot, runs, processes, folder, seed=0):
    t0 = time.perf_counter()
    task = LoggedMelody(robot=robot)
    skill = robot_task.learn(task)
    model = skill.save(Path(folder) / f"melody_{robot}.npz", {"task": "melody", "robot": robot})
    learn_s = time.perf_counter() - t0
    robot_task.run(task, skill, "thsmm", duration=1.0)          # warm up (numba caches, imports)
    normal, rtf = {}, {}
    for w in ("thsmm", "gmm"):
        normal[w], rtf[w] = _timed_normal(task, skill, w)
    melody_arm.skills[robot] = (task, skill)
    rng = np.random.default_rng(seed)
    offsets = rng.uniform(0.1, 0.6, runs)
    jobs = []
    for w in ("thsmm", "gmm"):
        release = normal[w].white_release
        if release is None:
            raise RuntimeError(f"{robot}: the normal {w} run never released white")
        jobs += [("melody", robot, str(model), w, float(release + o), HOLD) for o in offsets]
    t1 = time.perf_counter()
    held = _run_all(jobs, processes)
    out = {"robot": robot, "learn_s": learn_s, "sweep_s": time.perf_counter() - t1, "weightings": {}}
    for w in ("thsmm", "gmm"):
        runs_w = [r for r in held if r["weighting"] == w]
        base = normal[w].timing.get(KEY)
        intervals = [r["timing"].get(KEY) for r in runs_w]
        delays = [None if (i is None or base is None) else i - base for i in intervals]
        out["weightings"][w] = {
            "normal_interval_s": base, "normal_order_correct": normal[w].timing.get("order_correct"),
            "normal_limits": normal[w].limits, "real_time_factor": rtf[w],
            "held_intervals_s": intervals, "delays_s": delays,
            "order_correct": sum(bool(r["timing"].get("order_correct")) for r in runs_w), "runs": len(runs_w),
            "min_limit_margin_rad": min([r["min_limit_margin_rad"] for r in runs_w] + [normal[w].limits["min_limit_margin_rad"]]),
            "max_torque_over_effort": max([r["max_torque_over_effort"] for r in runs_w]
                                          + [normal[w].limits["max_torque_over_effort"]])}
    return out


melody_arm.skills = {}


def interleaved_rtf(repeats):
    """The real-time factor of each arm's unperturbed tHSMM reproduction, timed in turn (arm after
    arm, ``repeats`` rounds; the median), so that every arm sees the same load of the machine."""
    walls = {robot: [] for robot in melody_arm.skills}
    for _ in range(repeats):
        for robot, (task, skill) in melody_arm.skills.items():
            walls[robot].append(task.run_duration / _timed_normal(task, skill, "thsmm")[1])
    return {robot: melody_arm.skills[robot][0].run_duration / float(np.median(w)) for robot, w in walls.items()}


def railway_arm(robot, runs, processes, folder, seed=0):
    t0 = time.perf_counter()
    task = LoggedRailway(robot=robot)
    skill = robot_task.learn(task)
    model = skill.save(Path(folder) / f"railway_{robot}.npz", {"task": "railway", "robot": robot})
    learn_s = time.perf_counter() - t0
    normal, rtf = _timed_normal(task, skill, "gmm")
    jobs = [("railway", robot, str(model), j.weighting, j.hold_start, j.hold_duration)
            for j in task.hold_jobs({"gmm": normal}, runs, seed)]
    held = _run_all(jobs, processes)
    return {"robot": robot, "learn_s": learn_s, "normal_derailed": normal.track["derailed"],
            "normal_completed": normal.track["completed"], "real_time_factor": rtf,
            "derailed": sum(r["track"]["derailed"] for r in held), "completed": sum(r["track"]["completed"] for r in held),
            "runs": len(held), "max_lateral_deviation_m": max(r["track"]["max_lateral_deviation"] for r in held),
            "min_limit_margin_rad": min(r["min_limit_margin_rad"] for r in held),
            "max_torque_over_effort": max(r["max_torque_over_effort"] for r in held)}


def _fmt(x, digits=2):
    return "-" if x is None else f"{x:.{digits}f}"


def report(melody, railway, rtf=None):
    print(f"\nmelody, holds of {HOLD} s after the arm leaves white (leave white -> reach red, s)")
    print(f"{'arm':7s} {'weighting':9s} {'normal':>7s} {'delay mean [min, max]':>24s} {'order':>6s} "
          f"{'limit margin rad':>17s} {'|tau|/effort':>13s} {'RTF':>5s}")
    checks = []
    rtf = rtf or {m["robot"]: m["weightings"]["thsmm"]["real_time_factor"] for m in melody}
    wam_rtf = rtf.get("wam")
    for m in melody:
        for w, s in m["weightings"].items():
            d = [x for x in s["delays_s"] if x is not None]
            delay = "-" if not d else f"{np.mean(d):.2f} [{min(d):.2f}, {max(d):.2f}]"
            print(f"{m['robot']:7s} {w:9s} {_fmt(s['normal_interval_s']):>7s} {delay:>24s} "
                  f"{s['order_correct']:>3d}/{s['runs']:<2d} {s['min_limit_margin_rad']:>17.3f} "
                  f"{s['max_torque_over_effort']:>13.3f} {s['real_time_factor']:>5.2f}")
            ok_delay = len(d) == s["runs"] and (max(abs(x) for x in d) <= 0.3 if w == "thsmm" else min(d) >= 0.8)
            checks.append((f"{m['robot']} {w}: every press in order", s["order_correct"] == s["runs"]))
            checks.append((f"{m['robot']} {w}: " + ("within 0.3 s of unperturbed" if w == "thsmm"
                                                     else "delayed >= 0.8 s"), ok_delay))
            checks.append((f"{m['robot']} {w}: no joint beyond its limit", s["min_limit_margin_rad"] >= 0))
            checks.append((f"{m['robot']} {w}: torques within effort", s["max_torque_over_effort"] <= 1 + 1e-9))
        if wam_rtf and m["robot"] != "wam":
            ratio = rtf[m["robot"]] / wam_rtf
            checks.append((f"{m['robot']}: real-time factor {ratio:.2f} x the WAM's (>= 0.5)", ratio >= 0.5))
    for r in railway:
        print(f"\nrailway on {r['robot']} (GMM, {r['runs']} holds in the first curve): derailed {r['derailed']}/{r['runs']}, "
              f"completed {r['completed']}/{r['runs']}, max lateral deviation {1000 * r['max_lateral_deviation_m']:.1f} mm, "
              f"limit margin {r['min_limit_margin_rad']:.3f} rad, |tau|/effort {r['max_torque_over_effort']:.3f}, "
              f"RTF {r['real_time_factor']:.2f}")
        checks.append((f"railway {r['robot']} gmm: on track in every run", r["derailed"] == 0 and not r["normal_derailed"]))
    print()
    for name, ok in checks:
        print(f"  {'PASS' if ok else 'FAIL'}  {name}")
    return checks


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--arms", nargs="*", default=["wam", "panda", "ur5"])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--railway", nargs="*", default=["panda"])
    parser.add_argument("--railway-runs", type=int, default=10)
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--rtf-repeats", type=int, default=3,
                        help="rounds of the interleaved real-time-factor timing (0: use the first runs)")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore", category=RuntimeWarning)
    folder = tempfile.mkdtemp(prefix="bench_arms_")
    melody, railway = [], []
    for robot in args.arms:
        print(f"melody on {robot} ...", flush=True)
        melody.append(melody_arm(robot, args.runs, args.processes, folder))
    for robot in args.railway:
        print(f"railway on {robot} ...", flush=True)
        railway.append(railway_arm(robot, args.railway_runs, args.processes, folder))
    rtf = interleaved_rtf(args.rtf_repeats) if args.rtf_repeats else None
    if rtf:
        print("real-time factor, tHSMM melody, interleaved median: "
              + ", ".join(f"{robot} {value:.2f}" for robot, value in rtf.items()))
    checks = report(melody, railway, rtf)
    out = {"machine": platform.platform(), "melody": melody, "railway": railway, "interleaved_rtf": rtf,
           "checks": [{"check": name, "pass": bool(ok)} for name, ok in checks]}
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
        print(f"json: {args.json}")
    return 0 if all(ok for _, ok in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
