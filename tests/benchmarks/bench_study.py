"""Throughput of the perturbation study: runs per second with 1 and 2 Dask workers, the
scheduling overhead per task, the default study's wall time here and projected on 64 cores.

    python tests/benchmarks/bench_study.py [--shapes Angle,Sshape,...] [--full] [--json out.json]

Protocol. The LASA part of ``studies/perturbations.yaml`` (18 weightings x 37 perturbations per
skill) on a subset of shapes (default: every 8th of the 30, so 4 shapes, 2664 runs; their
skills are learned once first and loaded by every measured run, which is what a rerun or a
cluster does). Measured: the serial engine (pure compute), then a Dask LocalCluster of 1 and of
2 worker processes; runs/s is runs over the run phase (first batch submitted to last written).

- Scheduling overhead per task: with 1 worker there is no load imbalance, so the run phase minus
  the tasks' own compute time (measured inside each task) is what Dask and the driver (writing
  each batch's Parquet file) add; divided by the number of tasks and compared with the mean
  task. Also the round trip of an empty task (submit, run, result) on an idle cluster.
- The full default study (31 skills, 20646 runs): the subset's compute per skill and learning
  per skill, times 31, divided by the measured parallel efficiency at 2 workers; or, with
  ``--full``, the study is run (about 10 min on 2 idle cores) and its wall time measured.
- 64 cores: the extrapolated compute plus the measured overhead per task, over 64 workers, plus
  the longest learning of one skill (every skill is learned at once); never less than the
  longest single task, nor than the driver's time to fetch and write every batch (measured).

The machine's load average is printed with the results: on a shared machine every time here
grows with the other jobs.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
STUDY = ROOT / "studies" / "perturbations.yaml"


def noop(x):
    return x


def subset_study(shapes):
    from hsmm_drake.study.spec import study_from_dict

    data = yaml.safe_load(STUDY.read_text())
    lasa = next(s for s in data["skills"] if s["task"] == "lasa")
    data["skills"] = [dict(lasa, shapes=list(shapes))]
    return study_from_dict(data, "bench subset")


def learn_models(study, models: Path) -> list[float]:
    from hsmm_drake.study.tasks import learn_task

    models.mkdir(parents=True, exist_ok=True)
    seconds = []
    for skill in study.skills:
        t = time.perf_counter()
        (models / f"{skill.skill_id}.npz").write_bytes(learn_task(skill))
        seconds.append(time.perf_counter() - t)
    return seconds


def measure(study, models: Path, engine: str, workers: int) -> dict:
    from hsmm_drake.study.engine import run_study

    with tempfile.TemporaryDirectory() as tmp:
        shutil.copytree(models, Path(tmp) / "models")
        s = run_study(study, tmp, engine=engine, workers=workers, progress=False)
    tasks = sum(s.task_seconds)
    return {"engine": engine, "workers": s.workers, "runs": s.written, "failed": s.failed, "tasks": len(s.task_seconds),
            "run_phase_s": s.run_phase_seconds, "wall_s": s.wall_seconds, "task_compute_s": tasks,
            "runs_per_s": s.written / s.run_phase_seconds, "mean_task_s": tasks / max(1, len(s.task_seconds)),
            "longest_task_s": max(s.task_seconds), "efficiency": tasks / (s.run_phase_seconds * s.workers),
            "driver_s_per_task": s.driver_seconds / max(1, len(s.task_seconds))}


def round_trip(n: int = 100) -> float:
    """Mean seconds of submit -> result of an empty task on a 1-worker LocalCluster."""
    import logging

    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        client.submit(noop, -1, pure=False).result()
        t = time.perf_counter()
        for i in range(n):
            client.submit(noop, i, pure=False).result()
        return (time.perf_counter() - t) / n


def full_study(study_path: Path, workers: int) -> dict:
    from hsmm_drake.study.engine import run_study
    from hsmm_drake.study.spec import load_study

    with tempfile.TemporaryDirectory() as tmp:
        s = run_study(load_study(study_path), tmp, engine="dask", workers=workers, progress=True)
    return {"runs": s.written, "failed": s.failed, "wall_s": s.wall_seconds, "tasks": len(s.task_seconds),
            "task_compute_s": sum(s.task_seconds)}


def main(argv=None) -> int:
    import warnings

    from hsmm_drake.study.engine import make_batches
    from hsmm_drake.study.spec import lasa_shapes, load_study

    warnings.filterwarnings("ignore")
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--shapes", help="comma-separated LASA shapes (default: every 8th of the 30)")
    parser.add_argument("--full", action="store_true", help="also run the whole default study (10 min on 2 cores)")
    parser.add_argument("--json", type=Path, help="write the results as JSON")
    args = parser.parse_args(argv)
    shapes = args.shapes.split(",") if args.shapes else lasa_shapes()[::8]
    load_before = os.getloadavg()
    study = subset_study(shapes)
    full = load_study(STUDY)
    out = {"shapes": shapes, "subset_runs": len(study.runs()), "load_average_before": load_before}
    with tempfile.TemporaryDirectory() as tmp:
        models = Path(tmp) / "models"
        learn = learn_models(study, models)
        out["learn_s_per_skill"] = statistics.mean(learn)
        out["learn_s_max"] = max(learn)
        out["measurements"] = [measure(study, models, "serial", 1), measure(study, models, "dask", 1),
                               measure(study, models, "dask", 2)]
    out["noop_round_trip_s"] = round_trip()
    serial, one, two = out["measurements"]
    out["overhead_per_task_s"] = (one["run_phase_s"] - one["task_compute_s"]) / one["tasks"]
    out["overhead_fraction"] = out["overhead_per_task_s"] / one["mean_task_s"]
    # Extrapolate to the default study: compute per skill (the subset has the full study's
    # weightings x perturbations per skill) times its skills.
    n_skills = len(full.skills)
    compute = one["task_compute_s"] / len(study.skills) * n_skills
    learning = out["learn_s_per_skill"] * n_skills
    n_tasks = len(make_batches(full.runs(), full.settings.runs_per_batch))
    out["full"] = {"skills": n_skills, "runs": len(full.runs()), "tasks": n_tasks, "compute_s": compute,
                   "learn_s": learning}
    out["full"]["wall_s_here_extrapolated"] = (compute + learning) / (two["workers"] * two["efficiency"])
    per_task = compute / n_tasks + out["overhead_per_task_s"]
    # The driver handles every finished batch (fetch the rows, write a file) one after the other:
    # at 64 workers it must keep up with 64 workers' batches.
    driver = n_tasks * two["driver_s_per_task"]
    out["full"]["driver_s"] = driver
    out["full"]["wall_s_64_cores"] = out["learn_s_max"] + max(n_tasks * per_task / 64, one["longest_task_s"], driver)
    if args.full:
        out["full"]["measured"] = full_study(STUDY, 2)
    out["load_average_after"] = os.getloadavg()
    print_table(out)
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return 0


def print_table(out: dict) -> None:
    print(f"LASA study subset: {len(out['shapes'])} shapes ({', '.join(out['shapes'])}) x 18 weightings x "
          f"37 perturbations = {out['subset_runs']} runs; learning {out['learn_s_per_skill']:.2f} s per skill "
          f"(longest {out['learn_s_max']:.2f} s)")
    print(f"{'engine':8s} {'workers':>7s} {'runs/s':>8s} {'run phase s':>11s} {'tasks':>6s} {'mean task s':>11s} "
          f"{'longest s':>9s} {'efficiency':>10s}")
    for m in out["measurements"]:
        print(f"{m['engine']:8s} {m['workers']:7d} {m['runs_per_s']:8.1f} {m['run_phase_s']:11.1f} {m['tasks']:6d} "
              f"{m['mean_task_s']:11.2f} {m['longest_task_s']:9.2f} {m['efficiency']:10.0%}")
    print(f"scheduling overhead per task (1 worker): {1000 * out['overhead_per_task_s']:.1f} ms = "
          f"{100 * out['overhead_fraction']:.2f} % of a mean task; empty-task round trip "
          f"{1000 * out['noop_round_trip_s']:.1f} ms")
    f = out["full"]
    print(f"default study ({f['skills']} skills, {f['runs']} runs, {f['tasks']} tasks): compute "
          f"{f['compute_s']:.0f} s + learning {f['learn_s']:.0f} s; wall time here with 2 workers "
          f"{f['wall_s_here_extrapolated'] / 60:.1f} min (extrapolated from the subset)")
    if "measured" in f:
        m = f["measured"]
        print(f"   measured: {m['wall_s'] / 60:.1f} min for {m['runs']} runs ({m['failed']} failed)")
    print(f"projected on 64 cores: {f['wall_s_64_cores']:.0f} s (the driver's share of it: "
          f"{1000 * out['measurements'][2]['driver_s_per_task']:.1f} ms per batch, {f['driver_s']:.1f} s in all)")
    print(f"load average before / after: {out['load_average_before'][0]:.2f} / {out['load_average_after'][0]:.2f} "
          f"(on {os.cpu_count()} cores)")


if __name__ == "__main__":
    sys.exit(main())
