"""``hsmm-drake melody``: the melody task (Sec. IV, Fig. 3 top): tHSMM keeps the rhythm after a
hold, GMM is late.

Records two kinesthetic demonstrations on the simulated WAM, learns an HSMM (K = 11) and stable
linear systems, reproduces the melody with each weighting (default tHSMM (w1 = 0, w2 = 1) and GMM
(w1 = 1, w2 = 0)) with and without a 1.1 s hold placed after the arm leaves the white button,
sweeps holds in parallel, and writes metrics.json, melody_<weighting>.wav,
fig3_melody.png/.pdf, melody_<weighting>.html and melody_model.npz.
"""

from __future__ import annotations

from ..progress import say
from ._common import Command, number, print_outputs
from ._robot import add_robot_arguments, check_robot_arguments, format_stats, run_robot, stats, sweep_runs

KEY = "leave_white_to_reach_red"


def add_arguments(parser) -> None:
    from ..scenes.melody import MelodyTask

    add_robot_arguments(parser, MelodyTask, "outputs/melody")


def summarize(experiment, key) -> dict:
    runs = [s.metrics["timing"] for s in sweep_runs(experiment, key)]
    normal = experiment.normal[key].timing.get(KEY)
    held = stats([t.get(KEY) for t in runs])
    return {"normal": normal, "held": held,
            "held_press_to_press": stats([t.get("white_to_red_press_interval") for t in runs]),
            "order_correct": f"{sum(t['order_correct'] for t in runs)}/{len(runs)}",
            "delay": None if held["mean"] is None or normal is None else held["mean"] - normal,
            "showcase_held": experiment.held[key].timing.get(KEY)}


def figure(experiment, path):
    from ..plots import melody_figure

    held = experiment.held
    some = next(iter(held.values()))
    return melody_figure(path, experiment.skill, {r.label: r for r in held.values()},
                         title=f"melody: {some.hold[1]:.1f} s hold after the arm leaves white "
                               "(dashed: presses)")


def run(args) -> int:
    from ..scenes.melody import MelodyTask

    args.out.mkdir(parents=True, exist_ok=True)
    experiment = run_robot(args, MelodyTask, summarize, figure,
                           extra=lambda e: _wavs(e, args.out))
    say(f"\n{'weighting':20s} {'normal':>7s} {'held (mean +- sd)':>18s} {'delay':>6s} {'order':>6s}"
        f"   leave white -> reach red, s; sweep of {args.runs}")
    for key, s in experiment.summary.items():
        say(f"{s['label']:20s} {number(s['normal']):>7s} {format_stats(s['held']):>18s} "
            f"{number(s['delay']):>6s} {s['order_correct']:>6s}")
    if experiment.sweep:
        say(f"sweep: {len(experiment.sweep)} runs in {experiment.sweep_seconds:.1f} s")
    print_outputs(experiment.outputs)
    return 0


def _wavs(experiment, out) -> None:
    from ..audio import write_melody_wav

    for key, result in experiment.held.items():
        experiment.outputs[f"wav {key}"] = write_melody_wav(out / f"melody_{key}.wav", result.presses)


def check(args) -> None:
    from ..scenes.melody import MelodyTask

    check_robot_arguments(args, MelodyTask)


COMMAND = Command("melody", "the melody task on the WAM (Fig. 3 top): timing after a hold",
                  add_arguments, run, description=__doc__, check=check)
