"""Learning time of ``Skill.fit(demos, dt)`` at its defaults, one process, one fit after another.

    python tests/benchmarks/bench_learning.py [--seeds 0-2] [--lasa Angle,CShape,...] [--letters 0]
                                              [--json PATH] [--option order=1 --option n_states=6 ...]

The issue's case: 10 demonstrations of 200 samples in 2-D, dt = 0.01 s: the four test shapes of
:mod:`hsmm_drake.shapes`, each drawn with every seed of ``--seeds``; and, for data drawn by
people, LASA shapes (7 demonstrations resampled to 200 samples); and the 24 letters of
``_letters.py`` (10 x 200 in 2-D too, drawn with each seed of ``--letters``; '' for none), whose
search over K runs longer than the test shapes'. One warm-up fit first (numba
compiles its kernels once per process). Prints one row per fit (seconds, the number of states and
the formulation chosen, the search's candidates) and the medians; ``--json`` writes them.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
import warnings
from pathlib import Path

from _letters import NAMES as LETTER_NAMES
from _letters import make_letter
from _seeds import parse_seeds

from hsmm_drake.data import load_lasa
from hsmm_drake.shapes import SHAPES, make_shape
from hsmm_drake.skill import Skill

DEFAULT_LASA = "Angle,CShape,GShape,NShape,Sshape,Snake,WShape,heee"


def parse_option(text: str):
    key, _, value = text.partition("=")
    if not key or not value:
        raise argparse.ArgumentTypeError(f"--option takes key=value, got {text!r}")
    try:
        return key, int(value)
    except ValueError:
        try:
            return key, float(value)
        except ValueError:
            return key, value


def timed_fit(demos, dt, options) -> dict:
    t0 = time.perf_counter()
    skill = Skill.fit(demos, dt, **options)
    seconds = time.perf_counter() - t0
    report = skill.fit_report
    table = report.get("n_states_table", [])
    # the full fits beyond the searched K: for arrival, and to confirm a K the search overrated
    extra = len(report.get("n_states_for_arrival", [])) + max(0, len(report.get("n_states_confirmed", [])) - 1)
    return {"seconds": seconds, "n_states": skill.n_states, "stability": skill.stability,
            "candidates": [row["n_states"] for row in table], "extra_fits": extra}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-2", help="seeds of the test shapes: 0,3 or 0-2 (default 0-2)")
    parser.add_argument("--lasa", default=DEFAULT_LASA,
                        help=f"LASA shapes, comma-separated or '' (default {DEFAULT_LASA})")
    parser.add_argument("--letters", default="0",
                        help="seeds of the letters of _letters.py: 0,3 or 0-2, or '' for none (default 0)")
    parser.add_argument("--option", type=parse_option, action="append", default=[],
                        help="a Skill.fit keyword, key=value (repeatable), e.g. order=1")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore")
    options = dict(args.option)
    cases = [(f"own:{name}:{seed}", *make_shape(name, n_demos=10, n_samples=200, dt=0.01, seed=seed))
             for name in SHAPES for seed in parse_seeds(args.seeds)]
    cases += [(name, *load_lasa(name, n_samples=200)) for name in args.lasa.split(",") if name]
    cases += [(f"letter:{name}:{seed}", *make_letter(name, seed=seed))
              for seed in (parse_seeds(args.letters) if args.letters else ()) for name in LETTER_NAMES]
    Skill.fit(cases[0][1][:2], cases[0][2], 3)                       # warm-up: numba compiles here
    rows = []
    print(f"Skill.fit(demos, dt{''.join(f', {k}={v!r}' for k, v in options.items())}), one process")
    print(f"{'case':22s} {'demos':>5s} {'s':>6s} {'K':>3s} {'extra':>5s}  {'stability':10s} candidates")
    for name, demos, dt in cases:
        row = dict(case=name, demos=len(demos), **timed_fit(demos, dt, options))
        rows.append(row)
        print(f"{name:22s} {row['demos']:5d} {row['seconds']:6.2f} {row['n_states']:3d} {row['extra_fits']:5d}  "
              f"{row['stability']:10s} "
              f"{row['candidates']}", flush=True)
    own = [r["seconds"] for r in rows if r["case"].startswith("own:")]
    letters = [r["seconds"] for r in rows if r["case"].startswith("letter:")]
    lasa = [r["seconds"] for r in rows if not r["case"].startswith(("own:", "letter:"))]
    summary = {"median_own_s": statistics.median(own) if own else None,
               "median_lasa_s": statistics.median(lasa) if lasa else None,
               "median_letters_s": statistics.median(letters) if letters else None,
               "max_s": max(r["seconds"] for r in rows)}
    print(f"\nmedian: test shapes (10 x 200, 2-D) {summary['median_own_s'] or float('nan'):.2f} s, "
          f"LASA (7 x 200) {summary['median_lasa_s'] or float('nan'):.2f} s, "
          f"letters (10 x 200, 2-D) {summary['median_letters_s'] or float('nan'):.2f} s; max {summary['max_s']:.2f} s")
    if args.json:
        args.json.write_text(json.dumps({"options": options, "rows": rows, "summary": summary}, indent=1))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
