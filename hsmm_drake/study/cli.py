"""The ``study`` and ``report`` subcommands (argparse), for the ``hsmm-drake`` command line.

Register them in a shared parser with::

    subparsers = parser.add_subparsers(dest="command", required=True)
    add_study_parser(subparsers)
    add_report_parser(subparsers)
    args = parser.parse_args(argv)
    return args.func(args)             # an exit code

or run them alone: ``main_study(argv)``, ``main_report(argv)`` (``diagrams/study.py``,
``diagrams/report.py``).
"""

from __future__ import annotations

import argparse
import sys

STUDY_HELP = "run a perturbation study (skills x weightings x perturbations x seeds) from a YAML file"
STUDY_EPILOG = """\
The results go to DIR/results (a Parquet dataset, one row per run); learned skills are kept in
DIR/models. A rerun skips the runs already written, so an interrupted study resumes. A run that
fails is recorded with its error and the study goes on (exit status 3 if any run failed).

engines:
  dask (default)   a Dask LocalCluster with --workers processes (default: one per core), or the
                   existing cluster at --scheduler tcp://HOST:8786, started with
                       dask scheduler
                       dask worker tcp://HOST:8786 --nworkers N --nthreads 1   (on each machine)
                   (the workers need hsmm_drake installed)
  serial           in this process, one run after the other (for debugging)

examples:
  hsmm-drake study studies/smoke.yaml --out outputs/smoke --engine serial
  hsmm-drake study studies/perturbations.yaml --out outputs/perturbations --workers 2
  hsmm-drake report outputs/perturbations
"""
REPORT_HELP = "figures and a Markdown summary of a study's results"


def _study_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("study", help="the study file (YAML; see studies/smoke.yaml)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (results, models, report)")
    p.add_argument("--engine", choices=("dask", "serial"), default="dask", help="where the runs execute (default: dask)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://HOST:8786")
    p.add_argument("--workers", type=int, metavar="N", help="LocalCluster worker processes (default: one per core)")
    p.add_argument("--limit", type=int, metavar="N", help="run at most N of the missing runs (a first look)")
    p.add_argument("--retry-failed", action="store_true", help="run again the runs recorded as failed")
    p.add_argument("--dry-run", action="store_true", help="say what would run, and stop")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--report", action="store_true", help="write the report when the study is done")
    p.set_defaults(func=run_study_command)


def _report_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dir", metavar="DIR", help="a study's output folder (hsmm-drake study --out DIR)")
    p.add_argument("--out", metavar="REPORT_DIR", help="where to write the report (default: DIR/report)")
    p.set_defaults(func=run_report_command)


def add_study_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``study`` subcommand to an argparse subparsers object."""
    p = subparsers.add_parser("study", help=STUDY_HELP, description=STUDY_HELP, epilog=STUDY_EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    _study_arguments(p)
    return p


def add_report_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``report`` subcommand to an argparse subparsers object."""
    p = subparsers.add_parser("report", help=REPORT_HELP, description=REPORT_HELP)
    _report_arguments(p)
    return p


def _error(command: str, message) -> None:
    """One line, prefixed as every ``hsmm-drake`` subcommand's errors are."""
    text = " ".join(str(message).split())
    print(f"hsmm-drake {command}: error: {text}", file=sys.stderr)


def check_study_arguments(args) -> str | None:
    """What is wrong with the options of ``study`` (None: nothing), before the study file is read."""
    from pathlib import Path

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return f"--out {out} is a file, not a folder"
    if args.workers is not None and args.workers < 1:
        return f"--workers must be >= 1, got {args.workers}"
    if args.limit is not None and args.limit < 1:
        return f"--limit must be >= 1, got {args.limit}"
    if args.scheduler is not None:
        if args.engine != "dask":
            return f"--scheduler needs --engine dask, got --engine {args.engine}"
        if args.workers is not None:
            return "--workers is set by the cluster when --scheduler is given; drop one of them"
        address = args.scheduler.partition("://")[2] if "://" in args.scheduler else args.scheduler
        host, _, port = address.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            return f"--scheduler {args.scheduler!r} is not an address such as tcp://HOST:8786"
    return None


def run_study_command(args) -> int:
    from .engine import make_batches, run_study
    from .results import ResultStore
    from .spec import StudyError, load_study

    problem = check_study_arguments(args)
    if problem:
        _error("study", problem)
        return 2
    try:
        study = load_study(args.study)
    except StudyError as err:
        _error("study", err)
        return 2
    print(study.describe())
    if args.dry_run:
        done = ResultStore(args.out).done_ids()
        runs = study.runs()
        todo = [r for r in runs if r.run_id not in done]
        todo = todo[:args.limit] if args.limit else todo
        batches = make_batches(todo, study.settings.runs_per_batch)
        skills = {b[0].skill.skill_id for b in batches}
        print(f"{len(runs) - len([r for r in runs if r.run_id not in done])} of its runs already in {args.out}; "
              f"{len(todo)} to run in {len(batches)} batches of {len(skills)} skills")
        return 0
    try:
        summary = run_study(study, args.out, engine=args.engine, scheduler=args.scheduler, workers=args.workers,
                            progress=not args.no_progress, retry_failed=args.retry_failed, limit=args.limit)
    except (ValueError, RuntimeError, OSError) as err:
        _error("study", err)
        return 1
    except KeyboardInterrupt:
        print(f"interrupted: the finished batches are in {args.out}/results; run the same command to resume",
              file=sys.stderr)
        return 130
    print(summary.line())
    if summary.failed:
        print(f"{summary.failed} runs failed: their errors are in the 'error' column "
              f"(hsmm-drake report {args.out} lists them)", file=sys.stderr)
    if args.report:
        from .report import make_report
        for name, path in make_report(args.out).items():
            print(f"wrote {path}")
    return 0 if summary.failed == 0 else 3


def run_report_command(args) -> int:
    from pathlib import Path

    from .report import make_report

    folder = Path(args.dir)
    if not folder.is_dir():
        _error("report", f"DIR {folder}: no such folder (give a study's --out folder)")
        return 2
    if args.out is not None and Path(args.out).exists() and not Path(args.out).is_dir():
        _error("report", f"--out {args.out} is a file, not a folder")
        return 2
    try:
        written = make_report(args.dir, args.out)
    except (FileNotFoundError, ValueError) as err:
        _error("report", err)
        return 2
    for path in written.values():
        print(f"wrote {path}")
    return 0


def main_study(argv=None) -> int:
    from ..cli._common import OneLineParser

    parser = OneLineParser(prog="hsmm-drake study", description=STUDY_HELP, epilog=STUDY_EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    _study_arguments(parser)
    args = parser.parse_args(argv)
    return args.func(args)


def main_report(argv=None) -> int:
    from ..cli._common import OneLineParser

    parser = OneLineParser(prog="hsmm-drake report", description=REPORT_HELP)
    _report_arguments(parser)
    args = parser.parse_args(argv)
    return args.func(args)
