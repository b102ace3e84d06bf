"""``hsmm-drake railway``: the model railway task (Sec. IV, Fig. 3 bottom): GMM keeps the train on
its track after a hold, tHSMM takes a shortcut and derails it.

Records two kinesthetic demonstrations on the simulated WAM with the train in the hand (a
compliant grasp of the pusher tip on the train's coupling), learns an HSMM (K = 8) and stable
linear systems, reproduces the task with each weighting (default GMM (w1 = 1, w2 = 0) and tHSMM
(w1 = 0, w2 = 1)) with and without a 1.1 s hold in the first curve, sweeps holds in parallel,
and writes metrics.json, fig3_railway.png/.pdf, railway_<weighting>.html (a red sphere appears
where and when the train derails) and railway_model.npz.
"""

from __future__ import annotations

from ..progress import say
from ._common import Command, check_int, number, print_outputs
from ._robot import add_robot_arguments, check_robot_arguments, run_robot, stats, sweep_runs


def add_arguments(parser) -> None:
    from ..scenes.railway_task import RailwayTask

    add_robot_arguments(parser, RailwayTask, "outputs/railway")
    parser.add_argument("--scan", type=int, default=0,
                        help="also hold (for the hold duration) at this many onsets along the whole track")


def summarize(experiment, key) -> dict:
    sweep = sweep_runs(experiment, key)
    runs = [s.metrics["track"] for s in sweep]
    derailed = [r for r in runs if r["derailed"]]
    normal = experiment.normal[key].track
    return {"normal_derailed": normal["derailed"], "held_derailed": experiment.held[key].track["derailed"],
            "sweep_derail_fraction": len(derailed) / len(runs) if runs else None,
            "sweep_derailed": f"{len(derailed)}/{len(runs)}",
            "sweep_max_lateral_deviation_m": stats([r["max_lateral_deviation"] for r in runs]),
            "sweep_max_lateral_load_N": stats([r["max_lateral_load"] for r in runs]),
            "sweep_max_lift_N": stats([r["max_lift"] for r in runs]),
            "sweep_derailment_time_after_release_s": stats(
                [r["derailment_time"] - (s.job.hold_start + s.job.hold_duration) for r, s in zip(runs, sweep)
                 if r["derailed"]]),
            "sweep_arrival_delay_s": stats(
                [r["arrival_time"] - normal["arrival_time"] for r in runs
                 if r["arrival_time"] is not None and normal["arrival_time"] is not None])}


def figure(experiment, path):
    from ..plots import railway_figure
    from ..scenes.railway_task import track

    held = experiment.held
    some = next(iter(held.values()))
    return railway_figure(path, experiment.skill, {r.label: r for r in held.values()}, track(),
                          title=f"model railway: {some.hold[1]:.1f} s hold in the first curve "
                                "(red x: hold, red star and dashed line: derailment)")


def run(args) -> int:
    from ..scenes import robot_task
    from ..scenes.railway_task import FIRST_CURVE, RailwayTask, track

    scan = []

    def scan_onsets(experiment):
        if args.scan:
            jobs = experiment.task.scan_jobs(experiment.normal, args.scan)
            scan.extend(robot_task.sweep(experiment.task, experiment.model_path, jobs, args.processes))

    experiment = run_robot(args, RailwayTask, summarize, figure, extra=scan_onsets)
    say(f"\n{'weighting':20s} {'normal':>7s} {'held':>7s} {'sweep derailed':>15s} {'dev mm mean/max':>16s} "
        f"{'load N max':>11s} {'late at end s':>14s}   (sweep of {args.runs} holds)")
    for key, s in experiment.summary.items():
        dev, delay, load = s["sweep_max_lateral_deviation_m"], s["sweep_arrival_delay_s"], s["sweep_max_lateral_load_N"]
        dev_text = "-" if not dev["n"] else f"{1000 * dev['mean']:.1f} / {1000 * dev['max']:.1f}"
        say(f"{s['label']:20s} {'DERAIL' if s['normal_derailed'] else 'ok':>7s} "
            f"{'DERAIL' if s['held_derailed'] else 'ok':>7s} {s['sweep_derailed']:>15s} {dev_text:>16s} "
            f"{number(load['max']):>11s} {number(delay['mean']):>14s}")
    if experiment.sweep:
        say(f"sweep: {len(experiment.sweep)} runs in {experiment.sweep_seconds:.1f} s (holds beginning in the "
            f"first curve, s = {FIRST_CURVE[0]:.3f} ... {FIRST_CURVE[1]:.3f} m)")
    if scan:
        say(f"onset scan (holds of {args.hold_duration:.1f} s beginning at s = 0 ... {track().length - 0.1:.2f} m; "
            "X derailed):")
        for key in experiment.summary:
            marks = "".join("X" if r.metrics["track"]["derailed"] else "." for r in scan if r.job.weighting == key)
            say(f"  {key:8s} {marks}")
    print_outputs(experiment.outputs)
    return 0


def check(args) -> None:
    from ..scenes.railway_task import RailwayTask

    check_robot_arguments(args, RailwayTask)
    check_int("--scan", args.scan, low=0)


COMMAND = Command("railway", "the model railway task on the WAM (Fig. 3 bottom): the path after a hold",
                  add_arguments, run, description=__doc__, check=check)
