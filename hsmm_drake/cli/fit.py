"""``hsmm-drake fit``: learn a skill from demonstrations in files and write its model file.

    hsmm-drake fit demo1.csv demo2.csv --dt 0.01 --states 6 -o skill.npz
    hsmm-drake fit demos.npy --time-column ... (a first column of times gives dt)

Each .npy holds one (N, D) demonstration or a stack (M, N, D); each .npz one array per
demonstration; each .csv/.txt one demonstration, a sample per row (a header line is skipped).
The model file (validated, no pickle) is read back by ``Skill.load`` and ``hsmm-drake reproduce``.
"""

from __future__ import annotations

from pathlib import Path

from ..progress import progress_bar, say
from ._common import Command, add_common, check_common, check_int, check_output_file, check_real, number, setup_logging


def _states(text: str):
    """--states: a positive integer, or auto / bic / aic."""
    import argparse

    if text in ("auto", "bic", "aic"):
        return text
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, auto, bic or aic, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, auto, bic or aic, got {text!r}")
    return value


def add_arguments(parser) -> None:
    parser.add_argument("files", nargs="+", type=Path, help="demonstration files (.npy, .npz, .csv, .txt)")
    parser.add_argument("-o", "--output", type=Path, default=Path("skill.npz"),
                        help="model file to write (default: skill.npz)")
    parser.add_argument("--dt", type=float, default=None, help="sample period of the demonstrations (s)")
    parser.add_argument("--time-column", action="store_true",
                        help="the first column of each file is time (s): dt is read from it")
    parser.add_argument("--delimiter", default=None, help="column separator of text files "
                                                          "(default: ',' for .csv, whitespace for .txt)")
    parser.add_argument("--states", type=_states, default="auto",
                        help="number of states K, or auto (where reproduction stops improving), bic or aic "
                             "(default: auto)")
    parser.add_argument("--order", type=int, choices=(1, 2), default=None,
                        help="1: the state is the position (the paper's experiments); 2: position and velocity, "
                             "more accurate (default: 2, or 1 with a warning where no second-order skill can be "
                             "learned)")
    parser.add_argument("--stability", choices=("auto", "certified", "via_points"), default="auto",
                        help="how the linear systems are made to arrive (default: auto; see the stability guide of the docs)")
    parser.add_argument("--eps", type=float, default=None, help="contraction margin (1/s) of every system "
                                                                "(default: 0.4 / mean demonstration duration)")
    parser.add_argument("--attractors", choices=("free", "segment_ends"), default="free",
                        help="the via-point systems' own points (default: free)")
    parser.add_argument("--banks", choices=("auto", "per_weighting", "shared"), default=None,
                        help="linear systems of each weighting's own, fitted to the weights it executes: auto keeps "
                             "them where they reproduce better (default at order 2); shared: one set for every "
                             "weighting (the paper's; default at order 1)")
    parser.add_argument("--form", choices=("occupancy", "paper"), default="occupancy",
                        help="the HSMM form of the weightings named later (default: occupancy)")
    add_common(parser)


def check(args) -> None:
    check_common(args)
    for path in args.files:
        if not path.is_file():
            raise ValueError(f"{path}: no such file")
    check_output_file("--output", args.output)
    check_real("--dt", args.dt, low=0.0, low_open=True)
    if args.delimiter is not None and (args.delimiter == "" or args.delimiter in "0123456789.-+eE"):
        raise ValueError(f"--delimiter {args.delimiter!r} cannot separate numbers (give e.g. ',' or ';')")
    if args.states not in ("auto", "bic", "aic"):
        check_int("--states", args.states, low=1, high=1000)
    check_real("--eps", args.eps, low=0.0, low_open=True)


def run(args) -> int:
    from ..data import load_demonstrations
    from ..skill import Skill

    setup_logging(args.verbose)
    demos, dt = load_demonstrations(args.files, time_column=args.time_column, delimiter=args.delimiter)
    if args.dt is not None:
        if dt is not None and abs(dt - args.dt) > 0.01 * args.dt:
            raise ValueError(f"--dt {args.dt} disagrees with the time column ({dt:.6g} s)")
        dt = args.dt
    if dt is None:
        raise ValueError("give the sample period with --dt (or --time-column)")
    say(f"{len(demos)} demonstrations of D = {demos[0].shape[1]}, {min(map(len, demos))}-"
        f"{max(map(len, demos))} samples, dt = {dt:.6g} s")
    with progress_bar(1, "fit", "skill") as bar:
        skill = Skill.fit(demos, dt, args.states, stability=args.stability, eps=args.eps,
                          attractors=args.attractors, form=args.form, order=args.order, banks=args.banks)
        bar.update(1)
    report = skill.fit_report
    errors = report.get("training_rmse")
    say(f"K = {skill.n_states} states, {skill.stability} systems "
        f"({'chosen by auto' if args.stability == 'auto' else 'as asked'}) in {number(report['seconds'])} s")
    if errors:
        say("  training RMSE: " + ", ".join(f"{k} {v:.4g}" for k, v in errors.items()))
    if skill.banks:
        rows = report.get("banks", {})
        say("  own systems for: " + ", ".join(_bank_text(name, rows.get(name, {})) for name in sorted(skill.banks)))
    arming = _arming_text(skill)
    if arming:
        say("  " + arming)
    say(f"  durations (steps): " + ", ".join(f"{d:.1f}" for d in skill.hsmm.duration_means_))
    path = skill.save(args.output, {"source": [str(f) for f in args.files]})
    say(f"model: {path}")
    return 0


def _arming_text(skill) -> str | None:
    """A line when the capture of the goal arms (a movement that starts near its goal), else None."""
    names = (["shared"] if skill.systems.capture_arming else []) + \
        [name for name in sorted(skill.banks) if skill.banks[name].capture_arming]
    if not names:
        return None
    return (f"the capture of the goal arms once the movement has left its start, which is near the goal "
            f"({', '.join(names)})")


def _bank_text(name: str, row: dict) -> str:
    """``gmm (metric 4.5/s, pinned 3,4, capture x2)``: what "auto" chose for one weighting's systems."""
    details = []
    if row.get("certified"):
        details.append("certified")
    elif "shared_capture_factor" in row:
        details.append("the shared ones")
    if "omega" in row:
        details.append(f"metric {row['omega']:.3g}/s")
    if row.get("pinned"):
        details.append("pinned " + ",".join(str(i) for i in row["pinned"]))
    factor = row.get("capture_factor", row.get("shared_capture_factor"))
    if factor:
        details.append(f"capture x{factor:g}")
    return name + (f" ({', '.join(details)})" if details else "")


COMMAND = Command("fit", "learn a skill from demonstration files (.npy/.npz/.csv) into a model file",
                  add_arguments, run, description=__doc__, check=check)
