"""What the subcommands share: the Command record, common options, logging, output helpers."""

from __future__ import annotations

import argparse
import json
import logging
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..mechanism import WeightingChoice
from ..progress import say


@dataclass(frozen=True)
class Command:
    """A subcommand: its name, one line of help, how to declare its options, how to run it."""

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int | None]
    description: str = ""


def add_common(parser: argparse.ArgumentParser, out: str | None = None) -> None:
    """--out (when the command writes a folder), --seed, --verbose."""
    if out is not None:
        parser.add_argument("--out", type=Path, default=Path(out), metavar="DIR",
                            help=f"output folder (default: {out})")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="log the learning (EM iterations), every sweep run and full tracebacks")


WEIGHTING_HELP = ("a mechanism (time, gmm, hmm, thmm, hsmm, thsmm), the time-space knob 'timespace:time=L' "
                  "(L in [0, 1]: 0 is gmm, 1 is thsmm), the generalized weighting of eq. (6) 'w1=A,w2=B', "
                  "or 'name:option=value,...'")
"""What --weighting accepts (the text WeightingChoice.parse reads)."""


def robot_argument(text: str) -> str:
    """argparse type of --robot: a registered arm or an arm YAML file (the registry's message
    reaches the user)."""
    from ..station import get_arm

    try:
        get_arm(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


def add_robot(parser: argparse.ArgumentParser) -> None:
    """--robot: the arm of the robot tasks."""
    parser.add_argument("--robot", type=robot_argument, default="wam", metavar="ARM",
                        help="the arm: wam (default), panda, ur5, xarm7 (these three need the 'robots' extra: "
                             "pip install 'hsmm_drake[robots]') or an arm YAML file (see the README)")


def check_model_robot(path, robot: str) -> None:
    """ValueError when the model file at ``path`` says it was learned on another arm."""
    from ..io import load_model

    written_for = load_model(path)[2].get("robot", "wam")
    if written_for != robot:
        raise ValueError(f"{path} holds a skill learned on the {written_for} arm, not on {robot} "
                         f"(give --robot {written_for}, or learn it anew)")


def weighting_argument(text: str) -> WeightingChoice:
    """argparse type of --weighting: the parse error's own message reaches the user."""
    try:
        return WeightingChoice.parse(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def add_weighting(parser: argparse.ArgumentParser, default_help: str) -> None:
    """--weighting (repeatable) and --w1/--w2 (the generalized weighting of eq. 6)."""
    parser.add_argument("--weighting", "-w", action="append", type=weighting_argument, metavar="W",
                        help=f"{WEIGHTING_HELP}; repeat for several (default: {default_help})")
    parser.add_argument("--w1", type=float, default=None, help="with --w2: add the generalized weighting "
                                                               "(eq. 6) at (w1, w2), each in [0, 1]")
    parser.add_argument("--w2", type=float, default=None, help="see --w1")


def weightings(args, default) -> list[WeightingChoice]:
    """The choices of --weighting and --w1/--w2, or ``default`` (names); duplicates dropped."""
    chosen = list(args.weighting or [])
    if (args.w1 is None) != (args.w2 is None):
        raise ValueError("give --w1 and --w2 together")
    if args.w1 is not None:
        chosen.append(WeightingChoice.generalized(args.w1, args.w2))
    if not chosen:
        chosen = [WeightingChoice.parse(name) for name in default]
    unique = {}
    for choice in chosen:
        unique.setdefault(choice.key, choice)
    return list(unique.values())


def setup_logging(verbose: bool) -> None:
    """INFO logs of hsmm_drake (EM progress) with --verbose; otherwise the learning's
    non-convergence warnings are silenced (the fit reports are kept in the outputs)."""
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING, format="%(name)s: %(message)s")
    logging.getLogger("hsmm_drake").setLevel(logging.INFO if verbose else logging.WARNING)
    logging.getLogger("drake").setLevel(logging.WARNING)
    if not verbose:
        warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"hsmm_drake\.learning.*")


def number(x, digits: int = 2, unit: str = "") -> str:
    """x to ``digits`` decimals (or '-' for None/NaN), with a unit."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}f}" + (f" {unit}" if unit else "")


def _plain(value):
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


def write_json(path: Path, data: dict) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_plain(data), indent=1))
    return path


def print_outputs(outputs: dict) -> None:
    """The files written, one per line."""
    say("outputs:")
    for name, path in outputs.items():
        for p in (path if isinstance(path, (list, tuple)) else [path]):
            say(f"  {name:12s} {p}")
