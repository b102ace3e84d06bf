"""``hsmm-drake reproduce``: reproduce a saved skill with one or more weightings, optionally
held still over step intervals, and write a figure, metrics and an HTML recording.

    hsmm-drake reproduce skill.npz -w thsmm -w gmm --hold 95 160 --steps 260 --out outputs/repro

The reproduction is the skill's rollout (equal, step for step, to its Drake policy closing the
loop on a kinematic point): x_{n+1} = x_n + dt f(x_n, h_n), frozen during the holds, which
the weighting never learns of.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..progress import say
from ._common import (Command, add_common, add_weighting, check_common, check_int, check_model_file, check_weightings,
                      number, print_outputs, setup_logging, weightings, write_json)


def add_arguments(parser) -> None:
    parser.add_argument("model", type=Path, help="a model file written by Skill.save or hsmm-drake fit")
    add_weighting(parser, "thsmm")
    parser.add_argument("--hold", type=int, nargs=2, action="append", default=None, metavar=("FIRST", "LAST"),
                        help="hold the point still during these steps (1-based, inclusive); repeatable")
    parser.add_argument("--steps", type=int, default=None,
                        help="steps of the reproduction (default: the demonstrations' length plus the holds)")
    parser.add_argument("--x0", type=float, nargs="+", default=None, help="start point (default: the skill's)")
    parser.add_argument("--units", default="", help="the data's unit, for the axes (e.g. mm)")
    parser.add_argument("--no-html", action="store_true", help="skip the Meshcat recording")
    add_common(parser, out="outputs/reproduce")


def reproduction_caption(model: str, labels, holds, demos: bool = False) -> str:
    """The recording's caption, in words: the model, the panels from left to right, the holds."""
    text = f"{model}, left to right: " + ", ".join(labels)
    if holds:
        steps = ", ".join(f"{a}-{b}" for a, b in holds)
        text += f"; held at steps {steps} (black: where the first hold began)"
    return text + ("; grey: the demonstrations" if demos else "; grey: the learned states' centres, in order")


def _steps(args, skill, holds) -> int:
    return args.steps if args.steps is not None else skill.n_steps + sum(last - first + 1 for first, last in holds)


def check(args) -> None:
    check_common(args)
    check_weightings(args, ("thsmm",))
    check_int("--steps", args.steps, low=1)
    if not args.units.isprintable():
        raise ValueError(f"--units must be printable text on one line, got {args.units!r}")
    skill = check_model_file("model", args.model)
    holds = [tuple(h) for h in (args.hold or [])]
    n_steps = _steps(args, skill, holds)
    for first, last in holds:
        if not 1 <= first <= last <= n_steps:
            raise ValueError(f"--hold {first} {last} must satisfy 1 <= FIRST <= LAST <= the {n_steps} steps")
    if args.x0 is not None:
        D = skill.n_positions
        if len(args.x0) != D:
            raise ValueError(f"--x0 has {len(args.x0)} values; the skill's points have D = {D}")
        if not np.all(np.isfinite(args.x0)):
            raise ValueError(f"--x0 must be finite, got {args.x0}")


def run(args) -> int:
    from ..plots import reproduction_figure
    from ..recording import record_point_reproductions
    from ..skill import Skill

    setup_logging(args.verbose)
    skill = Skill.load(args.model)
    holds = [tuple(h) for h in (args.hold or [])]
    n_steps = _steps(args, skill, holds)
    x0 = None if args.x0 is None else np.asarray(args.x0, float)
    choices = weightings(args, ("thsmm",))
    args.out.mkdir(parents=True, exist_ok=True)
    centres = skill.hsmm.means_[:, :skill.n_positions]         # a second-order state's position part
    span = float(np.linalg.norm(np.ptp(np.vstack([centres, skill.start]), axis=0))) or 1.0
    runs, metrics = {}, {}
    for choice in choices:
        X, H = skill.rollout(choice.make(skill), x0, n_steps, hold=holds)
        runs[choice.label] = (X, H)
        end = None if skill.goal is None else float(np.linalg.norm(X[-1] - skill.goal))
        metrics[choice.key] = {"label": choice.label, "end_distance_to_goal": end,
                               "arrived": None if end is None else bool(end <= 0.01 * span),
                               "final_speed": float(np.linalg.norm(X[-1] - X[-2]) / skill.dt) if len(X) > 1 else 0.0,
                               "path_length": float(np.sum(np.linalg.norm(np.diff(X, axis=0), axis=1))),
                               "final_weights": H[-1].tolist()}
    outputs = {"figure": reproduction_figure(args.out / "reproduction.png", skill, runs, holds, args.units,
                                             title=f"{args.model.name}: {n_steps} steps of dt = {skill.dt:.4g} s"
                                                   + (", held at steps " + ", ".join(f"{a}-{b}" for a, b in holds)
                                                      if holds else ""))}
    outputs["metrics"] = write_json(args.out / "metrics.json", {
        "model": str(args.model), "n_steps": n_steps, "dt": skill.dt, "holds": holds, "units": args.units,
        "goal": None if skill.goal is None else skill.goal.tolist(), "weightings": metrics})
    if not args.no_html:
        D = skill.n_positions
        scale = 0.5 / span                       # the movement about half a metre wide in the viewer
        # A model file keeps no demonstrations: each panel draws the learned states' centres, in
        # their order along the movement, as the grey reference.
        reference = skill.demos or [centres]
        outputs["html"] = record_point_reproductions(
            args.out / "reproduction.html", reference, {c.key: runs[c.label][0] for c in choices}, skill.dt,
            markers={c.key: runs[c.label][0][holds[0][0] - 1] for c in choices} if holds and D in (2, 3) else None,
            scale=scale, labels={c.key: c.label.split(" (")[0] for c in choices},
            caption=reproduction_caption(args.model.name, [c.label for c in choices], holds,
                                         demos=bool(skill.demos)))
    unit = f" {args.units}" if args.units else ""
    say(f"{'weighting':28s} {'end to goal':>12s} {'path length':>12s}")
    for m in metrics.values():
        say(f"{m['label']:28s} {number(m['end_distance_to_goal'], 3):>12s} {number(m['path_length'], 2):>12s}"
            f"   ({unit.strip() or 'data units'})")
    print_outputs(outputs)
    return 0


COMMAND = Command("reproduce", "reproduce a model file with weightings and holds: figure, metrics, HTML",
                  add_arguments, run, description=__doc__, check=check)
