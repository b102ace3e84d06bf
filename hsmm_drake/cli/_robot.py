"""What ``hsmm-drake melody`` and ``hsmm-drake railway`` share: one experiment driver for any
:class:`~hsmm_drake.scenes.robot_task.RobotTask`.

learn (or load ``--model``) -> a normal and a held reproduction per weighting (the held one
recorded to HTML) -> a sweep of holds in parallel -> metrics.json, the Fig. 3 figure, a table.
The task's module supplies the summary of a weighting's sweep, the table and extra outputs.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Callable

import numpy as np

from ..progress import progress_bar, say
from ._common import (TASK_DIMS, add_common, add_robot, add_weighting, check_common, check_int, check_model_file,
                      check_model_robot, check_real, check_weightings, number, setup_logging, weightings)


def add_robot_arguments(parser, task_cls, out: str) -> None:
    add_common(parser, out=out)
    add_robot(parser)
    defaults = task_cls.config_type()
    parser.add_argument("--states", type=int, default=defaults.n_states,
                        help=f"number of states K (default: {defaults.n_states}, the paper's)")
    add_weighting(parser, " and ".join(task_cls.weightings))
    parser.add_argument("--hold", type=float, nargs=2, default=None, metavar=("START", "DURATION"),
                        help="the showcase run's hold, in s (default: the task's rule)")
    parser.add_argument("--hold-duration", type=float, default=defaults.hold_duration,
                        help=f"duration (s) of the default hold (default: {defaults.hold_duration})")
    parser.add_argument("--runs", type=int, default=10,
                        help="holds in the sweep, each with every weighting (default: 10; 0: no sweep)")
    parser.add_argument("--processes", type=int, default=None, help="worker processes of the sweep "
                                                                    "(default: the machine's cores)")
    parser.add_argument("--model", type=Path, default=None,
                        help="reproduce a saved model file instead of learning (skips the demonstrations)")
    parser.add_argument("--no-html", action="store_true", help="skip the Meshcat recordings")


def check_robot_arguments(args, task_cls) -> None:
    """Every option of a robot task's command, before the demonstrations are recorded."""
    check_common(args)
    check_int("--states", args.states, low=1, high=1000)
    check_weightings(args, task_cls.weightings)
    check_int("--runs", args.runs, low=0)
    check_int("--processes", args.processes, low=1)
    check_real("--hold-duration", args.hold_duration, low=0.0, low_open=True)
    task = task_cls(n_states=args.states, seed=args.seed, hold_duration=args.hold_duration)
    end = task.run_duration
    if args.hold_duration >= end:
        raise ValueError(f"--hold-duration {args.hold_duration:g} s must be shorter than the run ({end:g} s)")
    if args.hold is not None:
        start, duration = args.hold
        check_real("--hold START", start, low=0.0)
        check_real("--hold DURATION", duration, low=0.0, low_open=True)
        if start >= end:
            raise ValueError(f"--hold {start:g} {duration:g}: the hold must begin before the run ends ({end:g} s)")
    if args.model is not None:
        check_model_file("--model", args.model, task.name, TASK_DIMS.get(task.name))


def stats(values) -> dict:
    v = np.array([x for x in values if x is not None], dtype=float)
    if not len(v):
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0}
    return {"mean": float(v.mean()), "std": float(v.std()), "min": float(v.min()), "max": float(v.max()),
            "n": int(len(v))}


@dataclasses.dataclass
class Experiment:
    """Everything a robot experiment produced (for the task's own outputs and table)."""

    task: object
    skill: object
    model_path: Path
    choices: list
    normal: dict
    held: dict
    sweep: list
    sweep_seconds: float
    real_time_factor: dict
    outputs: dict


def run_robot(args, task_cls, summarize: Callable, figure: Callable, extra: Callable | None = None) -> Experiment:
    """Runs the experiment of ``task_cls`` with the command-line ``args``.

    ``summarize(experiment, key) -> dict``: the summary of one weighting;
    ``figure(experiment, path)``: writes the Fig. 3 figure;
    ``extra(experiment)``: further outputs (WAV files, scans), called before the metrics are written.
    """
    from ..recording import quiet_meshcat, write_html
    from ..scenes import robot_task
    from ..skill import Skill

    setup_logging(args.verbose)
    task = task_cls(n_states=args.states, seed=args.seed, hold_duration=args.hold_duration, robot=args.robot)
    choices = weightings(args, task.weightings)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if args.model is not None:
        check_model_robot(args.model, args.robot)
        skill = Skill.load(args.model)
        model_path = args.model
        say(f"loaded {args.model}: K = {skill.n_states} states")
    else:
        skill = robot_task.learn(task, progress=True)
        model_path = skill.save(out / f"{task.name}_model.npz", {"task": task.name, "robot": args.robot})
        say(f"learned K = {skill.n_states} states from {len(skill.demos)} demonstrations in "
            f"{time.perf_counter() - t0:.1f} s")

    normal, held, rtf, outputs = {}, {}, {}, {"model": model_path}
    with progress_bar(2 * len(choices), f"{task.name}: reproductions", "run") as bar:
        for choice in choices:
            t1 = time.perf_counter()
            normal[choice.key] = robot_task.run(task, skill, choice)
            rtf[choice.key] = task.run_duration / (time.perf_counter() - t1)
            bar.update(1)
            start, duration = args.hold if args.hold else task.default_hold(normal[choice.key])
            meshcat = None if args.no_html else quiet_meshcat()
            held[choice.key] = robot_task.run(task, skill, choice, start, duration, meshcat)
            bar.update(1)
            if meshcat is not None:
                outputs[f"html {choice.key}"] = write_html(
                    meshcat, out / f"{task.name}_{choice.key}.html",
                    f"{task.name}: {choice.label}, held {start:.2f}-{start + duration:.2f} s"
                    + (f"; {task.recording_note}" if task.recording_note else ""))
            say(f"{choice.label}: normal: {normal[choice.key].summary().split(': ', 1)[-1]}")
            say(f"{' ' * len(choice.label)}  held:   {held[choice.key].summary().split(': ', 1)[-1]}")

    sweep, sweep_s = [], 0.0
    if args.runs > 0:
        jobs = task.hold_jobs(normal, args.runs, args.seed)
        t2 = time.perf_counter()
        sweep = robot_task.sweep(task, model_path, jobs, args.processes, progress=True,
                                 log=say if args.verbose else None)
        sweep_s = time.perf_counter() - t2
    experiment = Experiment(task, skill, model_path, choices, normal, held, sweep, sweep_s, rtf, outputs)
    if extra is not None:
        extra(experiment)
    summary = {c.key: summarize(experiment, c.key) | {"label": c.label, "normal_real_time_factor": rtf[c.key]}
               for c in choices}
    metrics = {
        "task": task.name, "config": task.config.to_dict(),
        "summary": summary,
        "normal": {k: r.metrics() for k, r in normal.items()},
        "held": {k: r.metrics() for k, r in held.items()},
        "sweep": [{"weighting": s.job.weighting, "run": s.job.run, "hold_start": s.job.hold_start,
                   "hold_duration": s.job.hold_duration, **s.job.extra, **s.metrics} for s in sweep],
        "sweep_seconds": sweep_s,
        "learning": {"duration_means_s": (skill.hsmm.duration_means_ * skill.dt).tolist(),
                     "em_stop": getattr(getattr(skill.hsmm, "monitor_", None), "stop_reason", None),
                     "eps": task.config.eps, "attractors": task.config.attractors},
    }
    from ._common import write_json

    outputs["metrics"] = write_json(out / "metrics.json", metrics)
    outputs["figure"] = figure(experiment, out / f"fig3_{task.name}.png")
    experiment.outputs = outputs
    experiment.summary = summary
    return experiment


def sweep_runs(experiment: Experiment, key: str) -> list:
    return [s for s in experiment.sweep if s.job.weighting == key]


def format_stats(s: dict, digits: int = 2, scale: float = 1.0) -> str:
    if not s["n"]:
        return "-"
    return f"{number(s['mean'] * scale, digits)} +- {number(s['std'] * scale, digits)}"
