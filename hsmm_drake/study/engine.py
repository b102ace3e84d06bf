"""Run a study: serial (in-process), on a Dask LocalCluster, or on an existing Dask cluster.

The same three kinds of task (:mod:`hsmm_drake.study.tasks`) run on every engine:

1. ``learn_task`` for each skill whose model file is not yet in ``DIR/models``;
2. ``normal_task`` for each group (skill x weighting x seed) of the robot tasks;
3. ``run_batch`` for each batch of runs, which depends on its skill's model (and normals).

The driver writes each finished batch to the Parquet dataset (``DIR/results``, atomically) as
it arrives, so an interrupted study keeps every finished batch and a rerun does only what is
missing. A lock file (``DIR/.lock``) keeps two drivers from writing to one folder.

On a cluster the tasks go to the workers as plain dataclasses (pickled by Dask: specs and
model-file bytes, never a Drake object or a pickled model); the workers import ``hsmm_drake``,
which must be installed (or on ``PYTHONPATH``) where they run. Start a cluster with::

    dask scheduler                                  # on one machine: prints tcp://HOST:8786
    dask worker tcp://HOST:8786 --nworkers 64 --nthreads 1     # on each worker machine
    hsmm-drake study studies/perturbations.yaml --out DIR --scheduler tcp://HOST:8786
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from .results import ResultStore, failed_row
from .spec import Study, digest
from .tasks import learn_task, normal_task, run_batch

ENGINES = ("dask", "serial")
DEFAULT_POINT_BATCH = 120
DEFAULT_ROBOT_BATCH = 4
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "NUMBA_NUM_THREADS": "1"}


@dataclass
class StudyRun:
    """What a call of :func:`run_study` did."""

    total: int = 0
    """Runs in the study."""
    skipped: int = 0
    """Already in the dataset (not run again)."""
    written: int = 0
    failed: int = 0
    """Of the runs written now."""
    learned: int = 0
    """Skills learned now (the others were loaded from DIR/models)."""
    batches: int = 0
    wall_seconds: float = 0.0
    run_phase_seconds: float = 0.0
    """Wall time from submitting the batches to writing the last one (it includes waiting for
    skills still being learned)."""
    task_seconds: list = field(default_factory=list)
    """Compute time of each batch, measured inside the task."""
    learn_seconds: float = 0.0
    """Wall time until every skill was learned (batches of learned skills already run meanwhile)."""
    driver_seconds: float = 0.0
    """Time the driver spent on finished batches (fetching the rows, writing their file)."""
    workers: int = 1
    engine: str = "serial"

    def line(self) -> str:
        return (f"{self.written} runs written ({self.failed} failed), {self.skipped} already done, "
                f"{self.learned} skills learned, {self.batches} batches on {self.workers} "
                f"{'worker' if self.workers == 1 else 'workers'} ({self.engine}), {self.wall_seconds:.1f} s")


RUN_COST = {"generalized": 16.0, "timespace": 1.5}
"""Point runs' cost relative to the others' (measured: the literal eq. (6) costs 0.21 s a run,
the knob 16 ms, the other mechanisms 10-12 ms; tests/benchmarks/bench_study.py)."""


def make_batches(runs: list, runs_per_batch: int = 0) -> list[list]:
    """Runs of one skill, in (weighting, seed) order so that a group's runs stay together, in
    batches of about ``runs_per_batch`` runs of a typical mechanism (0: the default of the
    skill's kind, about 1 s of work for the point, 10 s on the robot); a point run of the
    generalized weighting counts as :data:`RUN_COST` of them."""
    by_skill = {}
    for run in runs:
        by_skill.setdefault(run.skill.skill_id, []).append(run)
    batches = []
    for skill_runs in by_skill.values():
        skill_runs.sort(key=lambda r: (r.weighting.label, r.seed))      # stable: groups stay together
        robot = skill_runs[0].skill.is_robot
        size = runs_per_batch or (DEFAULT_ROBOT_BATCH if robot else DEFAULT_POINT_BATCH)
        batch, cost = [], 0.0
        for run in skill_runs:
            batch.append(run)
            cost += 1.0 if robot else RUN_COST.get(run.weighting.mechanism, 1.0)
            if cost >= size:
                batches.append(batch)
                batch, cost = [], 0.0
        if batch:
            batches.append(batch)
    return batches


# -- executors: one interface over in-process calls and Dask futures ----------------------------------
class SerialExecutor:
    """Runs each task when its result is first needed, in submission order."""

    workers = 1
    name = "serial"

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def submit(self, fn, *args, key=None):
        return _Thunk(fn, args)

    def scatter(self, value):
        return _Thunk(lambda v: v, (value,))

    def results(self, handles):
        """(handle, value, error) for each handle as it completes."""
        for h in list(handles):
            h.run()
            yield h, h.value, h.error


class _Thunk:
    def __init__(self, fn, args):
        self.fn, self.args, self.done, self.value, self.error = fn, args, False, None, None

    def run(self):
        if not self.done:
            try:
                self.value = self.fn(*[_resolve(a) for a in self.args])
            except Exception as err:
                self.error = err
            self.done = True

    def result(self):
        self.run()
        if self.error is not None:
            raise self.error
        return self.value

    def exception(self):
        self.run()
        return self.error


def _resolve(a):
    if isinstance(a, _Thunk):
        return a.result()
    if isinstance(a, dict):
        return {k: _resolve(v) for k, v in a.items()}
    if isinstance(a, list):
        return [_resolve(v) for v in a]
    return a


class DaskExecutor:
    """A Dask client on a new LocalCluster (``workers`` processes of one thread) or on the
    scheduler at ``address``."""

    name = "dask"

    def __init__(self, address: str | None = None, workers: int | None = None):
        self.address, self.requested = address, workers
        self.cluster = self.client = None

    def __enter__(self):
        import logging

        import dask
        from distributed import Client, LocalCluster

        if self.address:
            self.client = Client(self.address, timeout="30s")
        else:
            n = self.requested or os.cpu_count() or 1
            # The workers' statistical profiler samples every thread every 10 ms: 3-5 % of a
            # task's time here (measured), for a dashboard nobody looks at.
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                            dashboard_address=None, scheduler_port=0,
                                            silence_logs=logging.ERROR, env=dict(WORKER_ENV))
            self.client = Client(self.cluster)
        self.client.wait_for_workers(1, timeout=120)
        self._check_workers()
        return self

    def _check_workers(self) -> None:
        """The workers must run this hsmm_drake: on a LocalCluster, the same checkout (they
        inherit PYTHONPATH); on a remote cluster only a warning (paths differ between machines)."""
        import warnings

        from .tasks import where_imported

        here = where_imported()
        there = set(self.client.run(where_imported).values())
        if there != {here}:
            message = (f"the Dask workers import hsmm_drake from {sorted(there)}, this process from {here}")
            if self.cluster is not None:
                self.__exit__(None, None, None)
                raise RuntimeError(message + "; run with the same PYTHONPATH or installation")
            warnings.warn(message, stacklevel=3)

    @property
    def workers(self) -> int:
        return max(1, sum(self.client.nthreads().values()))

    def __exit__(self, *exc):
        with contextlib.suppress(Exception):
            self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()
        return False

    def submit(self, fn, *args, key=None):
        return self.client.submit(fn, *args, key=key, pure=False)

    def scatter(self, value):
        return self.client.scatter(value)

    def results(self, handles):
        """(future, value, error) for each future as it completes; the results are gathered in
        the background (a fetch per finished task cost the driver about 10 ms)."""
        from distributed import as_completed

        for future, value in as_completed(handles, with_results=True, raise_errors=False):
            failed = future.status == "error"
            yield future, None if failed else value, value if failed else None


# -- the driver -----------------------------------------------------------------------------------------
@contextlib.contextmanager
def _locked(out: Path):
    out.mkdir(parents=True, exist_ok=True)
    f = open(out / ".lock", "w")
    try:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise RuntimeError(f"{out}: another study is writing to this folder (lock {out / '.lock'})") from None
        f.write(str(os.getpid()))
        f.flush()
        yield
    finally:
        f.close()


def run_study(study: Study, out, *, engine: str = "dask", scheduler: str | None = None, workers: int | None = None,
              progress: bool = True, retry_failed: bool = False, limit: int | None = None,
              on_batch=None) -> StudyRun:
    """Run every run of ``study`` not yet in ``out``'s dataset.

    Args:
        engine: "dask" (a LocalCluster of ``workers`` processes, default one per core, or the
            cluster at ``scheduler``) or "serial" (in-process).
        retry_failed: run again the runs recorded as failed (their rows are replaced).
        limit: run at most this many of the missing runs (a first look, a benchmark subset).
        on_batch: called with (rows, StudyRun) after each batch is written (tests use it to
            interrupt a study).
    """
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; valid: {', '.join(ENGINES)}")
    if scheduler and engine != "dask":
        raise ValueError("--scheduler needs the dask engine")
    if workers is not None and (workers < 1 or scheduler):
        raise ValueError("workers must be >= 1, and is set by the cluster when a scheduler is given")
    out = Path(out)
    t_start = time.perf_counter()
    summary = StudyRun(engine=engine)
    with _locked(out):
        store = ResultStore(out)
        if retry_failed:
            store.drop_failed()
        runs = study.runs()
        summary.total = len(runs)
        done = store.done_ids()
        todo = [r for r in runs if r.run_id not in done]
        summary.skipped = summary.total - len(todo)
        if limit is not None:
            todo = todo[:limit]
        _write_manifest(out, study)
        if not todo:
            summary.wall_seconds = time.perf_counter() - t_start
            return summary
        batches = make_batches(todo, study.settings.runs_per_batch)
        executor = SerialExecutor() if engine == "serial" else DaskExecutor(scheduler, workers)
        with executor, _progress(len(todo), progress, study.name) as bar:
            summary.workers = executor.workers
            _drive(executor, out, store, batches, summary, bar, on_batch, f"study {study.name}")
    summary.wall_seconds = time.perf_counter() - t_start
    return summary


def _drive(executor, out: Path, store: ResultStore, batches, summary: StudyRun, bar, on_batch, desc: str):
    models_dir = out / "models"
    models_dir.mkdir(exist_ok=True)
    skills = {b[0].skill.skill_id: b[0].skill for b in batches}
    model_of, learning = {}, {}
    t_learn = time.perf_counter()
    to_learn = sum(not (models_dir / f"{skill_id}.npz").exists() for skill_id in skills)
    if to_learn:
        bar.set_description_str(f"{desc} (learning {to_learn} skills)")
    for skill_id, spec in skills.items():
        path = models_dir / f"{skill_id}.npz"
        if path.exists():
            model_of[skill_id] = executor.scatter(path.read_bytes())
        else:
            model_of[skill_id] = executor.submit(learn_task, spec, key=f"learn-{skill_id}")
            learning[model_of[skill_id]] = (skill_id, path)
    normals = {}
    for batch in batches:
        for run in batch:
            if run.skill.is_robot and run.group not in normals:
                normals[run.group] = executor.submit(normal_task, run, model_of[run.skill.skill_id],
                                                     key=f"normal-{digest([list(run.group), run.settings.run_part()])}")
    pending = {}
    t_run = time.perf_counter()
    for batch in batches:
        groups = {r.group: normals[r.group] for r in batch if r.group in normals}
        future = executor.submit(run_batch, batch, model_of[batch[0].skill.skill_id], groups,
                                 key=f"batch-{digest(sorted(r.run_id for r in batch))}")
        pending[future] = batch
    # One loop over every task, learning first: a model file is written as soon as its skill is
    # learned, a batch's rows as soon as it is done (while other skills are still learning).
    for future, value, error in executor.results(list(learning) + list(pending)):
        if future in learning:
            _, path = learning.pop(future)
            if error is None:
                _write_bytes(path, value)
                summary.learned += 1
            if not learning:
                summary.learn_seconds = time.perf_counter() - t_learn
                bar.set_description_str(desc)
            continue
        t_driver = time.perf_counter()
        batch = pending.pop(future)
        if error is None:
            rows = value["rows"]
            summary.task_seconds.append(value["seconds"])
        else:
            rows = [failed_row(r, _message(error)) for r in batch]
        store.write(rows)
        summary.batches += 1
        summary.written += len(rows)
        summary.failed += sum(r["status"] == "failed" for r in rows)
        bar.update(len(rows))
        bar.set_postfix(failed=summary.failed, refresh=False)
        summary.driver_seconds += time.perf_counter() - t_driver
        if on_batch is not None:
            on_batch(rows, summary)
    summary.run_phase_seconds = time.perf_counter() - t_run


def _message(error) -> str:
    return f"{type(error).__name__}: {error}"


def _write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _write_manifest(out: Path, study: Study) -> None:
    import shutil

    if study.source and Path(study.source).is_file():
        target = out / "study.yaml"
        if not target.exists() or target.read_text() != Path(study.source).read_text():
            shutil.copyfile(study.source, target)


@contextlib.contextmanager
def _progress(total: int, enabled: bool, name: str):
    from tqdm import tqdm

    bar = tqdm(total=total, unit="run", desc=f"study {name}", disable=not enabled, smoothing=0.05,
               dynamic_ncols=True)
    try:
        yield bar
    finally:
        bar.close()
