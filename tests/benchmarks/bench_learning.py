"""Learning time of ``Skill.fit(demos, dt)`` at its defaults, one process, one fit after another.

    python tests/benchmarks/bench_learning.py [--seeds 0-2] [--lasa Angle,CShape,...] [--letters 0]
                                              [--json PATH] [--option order=1 --option n_states=6 ...]
                                              [--against DIR]

The issue's case: 10 demonstrations of 200 samples in 2-D, dt = 0.01 s: the four test shapes of
:mod:`hsmm_drake.shapes`, each drawn with every seed of ``--seeds``; and, for data drawn by
people, LASA shapes (7 demonstrations resampled to 200 samples); and the 24 letters of
``_letters.py`` (10 x 200 in 2-D too, drawn with each seed of ``--letters``; '' for none), whose
search over K runs longer than the test shapes'. One warm-up fit first (numba
compiles its kernels once per process). Prints one row per fit (seconds, the number of states and
the formulation chosen, the search's candidates) and the medians; ``--json`` writes them.

``--against DIR`` measures side by side: DIR is another checkout of the package (``git worktree
add DIR REV``), and two worker processes, one importing each tree, fit every case in turn (which
goes first alternates), on the same demonstrations. This machine's speed drifts by a quarter
within minutes, so only such figures compare two commits: each row has both times and their
ratio, the summary the medians of both and the median ratio per group, and whether the two
learned the same K, formulation and search.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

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
    parser.add_argument("--against", type=Path, help="another checkout: measure both side by side")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore")
    if args.worker:
        return worker()
    options = dict(args.option)
    cases = [(f"own:{name}:{seed}", *make_shape(name, n_demos=10, n_samples=200, dt=0.01, seed=seed))
             for name in SHAPES for seed in parse_seeds(args.seeds)]
    cases += [(name, *load_lasa(name, n_samples=200)) for name in args.lasa.split(",") if name]
    cases += [(f"letter:{name}:{seed}", *make_letter(name, seed=seed))
              for seed in (parse_seeds(args.letters) if args.letters else ()) for name in LETTER_NAMES]
    if args.against is not None:
        return side_by_side(cases, options, args.against, args.json)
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


def worker() -> int:
    """Fit the cases named on stdin (JSON lines: an .npz of demonstrations, dt, options), one JSON
    row of :func:`timed_fit` on stdout per case; the package is whichever PYTHONPATH gives."""
    import hsmm_drake
    print(json.dumps({"package": str(Path(hsmm_drake.__file__).parent)}), flush=True)
    warmed = False
    for line in sys.stdin:
        request = json.loads(line)
        with np.load(request["demos"]) as data:
            demos = [data[f"d{i}"] for i in range(len(data.files))]
        if not warmed:                    # numba compiles here, outside the timing
            Skill.fit(demos[:2], request["dt"], 3)
            warmed = True
        print(json.dumps(timed_fit(demos, request["dt"], request["options"])), flush=True)
    return 0


def side_by_side(cases, options, other: Path, json_path) -> int:
    """Every case fitted by a worker on this tree and one on ``other``, in turn (see the module)."""
    other = other.resolve()
    if not (other / "hsmm_drake" / "__init__.py").is_file():
        raise SystemExit(f"--against {other}: no hsmm_drake package there")
    here = Path(__file__).resolve().parents[2]
    workers = {}
    for label, tree in (("this", here), ("other", other)):
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tree), str(Path(__file__).parent)]))
        workers[label] = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker"], env=env,
                                          stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1)
        print(f"{label}: {json.loads(workers[label].stdout.readline())['package']}")
    rows = []
    print(f"{'case':22s} {'this s':>7s} {'other s':>7s} {'ratio':>6s}  same K, formulation, search")
    with tempfile.TemporaryDirectory() as tmp:
        for n, (name, demos, dt) in enumerate(cases):
            path = Path(tmp) / "demos.npz"
            np.savez(path, **{f"d{i}": np.asarray(x) for i, x in enumerate(demos)})
            request = json.dumps({"demos": str(path), "dt": dt, "options": options}) + "\n"
            result = {}
            for label in (("this", "other") if n % 2 == 0 else ("other", "this")):
                workers[label].stdin.write(request)
                result[label] = json.loads(workers[label].stdout.readline())
            same = all(result["this"][k] == result["other"][k] for k in ("n_states", "stability", "candidates"))
            row = {"case": name, "this": result["this"], "other": result["other"], "same": same,
                   "ratio": result["this"]["seconds"] / result["other"]["seconds"]}
            rows.append(row)
            print(f"{name:22s} {result['this']['seconds']:7.2f} {result['other']['seconds']:7.2f} "
                  f"{row['ratio']:6.2f}  {same}", flush=True)
    for w in workers.values():
        w.stdin.close()
        w.wait()
    summary = {}
    for group, test in (("own", lambda c: c.startswith("own:")), ("letters", lambda c: c.startswith("letter:")),
                        ("lasa", lambda c: not c.startswith(("own:", "letter:")))):
        chosen = [r for r in rows if test(r["case"])]
        if chosen:
            summary[group] = {"median_this_s": statistics.median(r["this"]["seconds"] for r in chosen),
                              "median_other_s": statistics.median(r["other"]["seconds"] for r in chosen),
                              "median_ratio": statistics.median(r["ratio"] for r in chosen)}
            print(f"{group:8s} median this {summary[group]['median_this_s']:.2f} s, other "
                  f"{summary[group]['median_other_s']:.2f} s, median ratio {summary[group]['median_ratio']:.3f}")
    summary["same_choices"] = sum(r["same"] for r in rows)
    print(f"the same K, formulation and search in {summary['same_choices']} of {len(rows)} cases")
    if json_path:
        json_path.write_text(json.dumps({"options": options, "against": str(other), "rows": rows,
                                         "summary": summary}, indent=1))
        print(f"wrote {json_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
