"""The study's tasks: pure functions of plain specs, run in-process or on Dask workers.

- :func:`learn_task` (one per skill): learns the skill and returns its model file's bytes
  (:meth:`hsmm_drake.skill.Skill.save`: a validated ``.npz``, never a pickle), with what the
  runs need besides (the demonstrated path, the span, the movement's duration) in its metadata.
  The driver keeps the file in ``DIR/models``; a rerun loads it instead of learning again.
  Workers get the bytes (so a cluster without a shared file system works too) and load each
  model once per process.
- :func:`normal_task` (robot tasks, one per skill x weighting x seed): the unperturbed
  reproduction that the perturbed runs of that group are measured against.
- :func:`run_batch`: a batch of runs of one skill; each builds its own diagram or rollout. A run
  that raises is returned as a failed row with its error; the others go on. Point batches
  compute their groups' unperturbed rollouts themselves (milliseconds).

Each seed draws, in a fixed order, from ``numpy.random.default_rng(seed)``: the start's offset
(point tasks: up to ``settings.start_noise`` x span, uniform in a disc), then the onset shift
and the duration factor of the perturbation (``onset_jitter``, ``duration_jitter``). The same
seed gives every skill, weighting and perturbation the same draws (paired comparisons).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..perturbations import (NoPerturbation, Sequence, demonstration_span, in_seconds, perturbed_rollout,
                             step_intervals, timed_items, wam_perturbations)
from .measure import run_metrics
from .results import MelodyOutcome, failed_row, make_row
from .spec import POINT_TASKS, RunSpec, SkillSpec

META_KEY = "study"


# -- learning -----------------------------------------------------------------------------------------
def learn_skill(spec: SkillSpec):
    """(skill, metadata) for a skill spec: the task's own learning recipe."""
    import logging
    import warnings

    from ..data import resample

    options = spec.options
    em_log = logging.getLogger("hsmm_drake.learning")
    level = em_log.level
    em_log.setLevel(logging.ERROR)              # EM's convergence notes, once per skill and worker
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if spec.task == "s_shape":
                from ..scenes.s_shape import SShapeConfig, learn
                config = SShapeConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in options.items()})
                skill = learn(config)
            elif spec.task == "lasa":
                from ..data import load_lasa
                from ..skill import Skill
                demos, dt = load_lasa(options["shape"], options["n_samples"])
                skill = Skill.fit(demos, dt, options["n_states"], stability=options["stability"], order=1)
            else:
                from .robot import movement_duration, task_config
                config = task_config(spec.task, options)
                if spec.task == "melody":
                    from ..scenes.melody import learn
                else:
                    from ..scenes.railway_task import learn
                skill = learn(config)
    finally:
        em_log.setLevel(level)
    n = max(len(d) for d in skill.demos)
    path = np.mean([resample(d, n) for d in skill.demos], axis=0)
    movement_s = skill.n_steps * skill.dt if spec.task in POINT_TASKS else movement_duration(spec.task, config)
    meta = {"task": spec.task, "options": options, "label": spec.label, "span": demonstration_span(skill.demos),
            "movement_s": float(movement_s), "reference_path": path.tolist(), "stability": skill.stability}
    return skill, meta


def learn_task(spec: SkillSpec) -> bytes:
    """Learn a skill; returns the bytes of its model file."""
    try:
        skill, meta = learn_skill(spec)
        with tempfile.TemporaryDirectory() as tmp:
            path = skill.save(Path(tmp) / "model.npz", {META_KEY: meta})
            return path.read_bytes()
    except Exception as err:
        raise RuntimeError(f"learning skill {spec.label!r} failed: {type(err).__name__}: {err}") from err


@dataclass
class Learned:
    """A loaded skill and what the runs need from its metadata."""

    skill: object
    task: str
    span: float
    movement_s: float
    path: np.ndarray
    options: dict

    @property
    def is_point(self) -> bool:
        return self.task in POINT_TASKS


_LOADED: dict[str, Learned] = {}


def load_learned(model: bytes) -> Learned:
    """The skill of a model file's bytes (loaded once per process, by content)."""
    key = hashlib.sha1(model).hexdigest()
    if key not in _LOADED:
        from ..io import load_model
        from ..skill import Skill

        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "model.npz"
            path.write_bytes(model)
            skill = Skill.load(path)
            meta = load_model(path)[2].get(META_KEY)
        if not isinstance(meta, dict):
            raise ValueError("the model file was not written by the study (no study metadata)")
        _LOADED.clear()                      # a worker serves one skill at a time, mostly
        _LOADED[key] = Learned(skill, meta["task"], float(meta["span"]), float(meta["movement_s"]),
                               np.asarray(meta["reference_path"], dtype=float), meta.get("options", {}))
    return _LOADED[key]


# -- seeds --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Draws:
    start_direction: np.ndarray
    start_radius: float
    onset: float
    duration: float


def draws(seed: int, dims: int) -> Draws:
    rng = np.random.default_rng(seed)
    direction = rng.normal(size=dims)
    direction /= max(np.linalg.norm(direction), 1e-300)
    return Draws(direction, float(rng.uniform() ** (1.0 / dims)), float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)))


def jittered(perturbation, shift: float, scale: float):
    """Every timed item's onset moved by ``shift`` (not before 0) and duration times ``scale``."""
    if shift == 0.0 and scale == 1.0:
        return perturbation

    def one(item):
        return dataclasses.replace(item, onset=max(0.0, item.onset + shift), duration=item.duration * scale)

    if isinstance(perturbation, Sequence):
        return Sequence(tuple(one(item) for item in perturbation.items))
    if isinstance(perturbation, NoPerturbation):
        return perturbation
    return one(perturbation)


def effective_perturbation(run: RunSpec, dims: int):
    d = draws(run.seed, dims)
    s = run.settings
    return jittered(run.perturbation.perturbation, s.onset_jitter * d.onset, 1.0 + s.duration_jitter * d.duration)


# -- runs ---------------------------------------------------------------------------------------------
def _weighting(skill, run: RunSpec):
    return skill.weighting(run.weighting.mechanism, **run.weighting.options)


def _point_start(learned: Learned, run: RunSpec) -> np.ndarray:
    skill = learned.skill
    d = draws(run.seed, skill.systems.n_dims)
    return skill.start + run.settings.start_noise * learned.span * d.start_radius * d.start_direction


def _point_steps(learned: Learned, run: RunSpec) -> int:
    return max(2, int(math.floor(run.settings.horizon * learned.skill.n_steps + 0.5)))


def compute_normal(learned: Learned, run: RunSpec) -> dict:
    """The unperturbed reproduction of ``run``'s group: {"X": (N, D)[, "outcome": ...]}."""
    skill = learned.skill
    if learned.is_point:
        X, _ = perturbed_rollout(skill, _weighting(skill, run), None, _point_start(learned, run),
                                 _point_steps(learned, run), span=learned.span)
        return {"X": X}
    from .robot import run_robot, task_config

    return run_robot(learned.task, task_config(learned.task, learned.options), skill, run.weighting.mechanism,
                     run.weighting.options, [])


def normal_task(run: RunSpec, model: bytes) -> dict:
    """The unperturbed reproduction as a task; an error is returned, not raised, so the runs of
    the group are recorded as failed with it."""
    t0 = time.perf_counter()
    try:
        normal = compute_normal(load_learned(model), run)
    except Exception as err:
        normal = {"error": f"{type(err).__name__}: {err}"}
    normal["seconds"] = time.perf_counter() - t0
    return normal


def run_one(learned: Learned, run: RunSpec, normal: dict) -> list:
    """The outcomes of one run (its metrics and, on the robot, the task's outcome)."""
    skill = learned.skill
    dims = skill.systems.n_dims
    p = effective_perturbation(run, dims)
    dt = skill.dt
    Xn = normal["X"]
    movement_steps = learned.movement_s / dt
    intervals = step_intervals(p, dt, skill.n_steps if learned.is_point else movement_steps)
    window = (intervals[0].first, intervals[-1].last) if intervals else None
    if isinstance(p, NoPerturbation):
        X, outcome = Xn, normal.get("outcome")
    elif learned.is_point:
        X, _ = perturbed_rollout(skill, _weighting(skill, run), p, _point_start(learned, run), len(Xn),
                                 span=learned.span)
        outcome = None
    else:
        from .robot import run_robot, task_config

        velocity = np.gradient(Xn, dt, axis=0)

        def motion_at(t):
            return velocity[min(len(velocity) - 1, max(0, int(math.floor(t / dt + 0.5))))]

        configs = wam_perturbations(p, movement_duration=learned.movement_s, span=learned.span, motion_at=motion_at)
        result = run_robot(learned.task, task_config(learned.task, learned.options), skill, run.weighting.mechanism,
                           run.weighting.options, configs)
        X, outcome = result["X"], result["outcome"]
        n = min(len(X), len(Xn))
        X, Xn = X[:n], Xn[:n]
    items = timed_items(p)
    onset_s = in_seconds(items[0], learned.movement_s)[0] if items else math.nan
    end_s = max(sum(in_seconds(i, learned.movement_s)) for i in items) if items else math.nan
    metrics = run_metrics(X, Xn, learned.path, span=learned.span, goal=skill.goal if skill.goal is not None
                          else learned.path[-1], dt=dt, window=window,
                          skip_tolerance=run.settings.skip_tolerance, arrive_tolerance=run.settings.arrive_tolerance,
                          lag_window=run.settings.lag_window,
                          onset_s=onset_s, duration_s=end_s - onset_s, movement_s=learned.movement_s)
    if isinstance(outcome, MelodyOutcome):
        base = normal["outcome"].leave_white_to_reach_red
        outcome = dataclasses.replace(outcome, interval_change=outcome.leave_white_to_reach_red - base)
    return [metrics] + ([outcome] if outcome is not None else [])


def run_batch(runs: list[RunSpec], model: bytes, normals: dict | None = None) -> dict:
    """Run a batch of one skill's runs; returns {"rows", "seconds", "pid"}. ``normals`` maps a
    group (:attr:`RunSpec.group`) to its unperturbed run (robot tasks); missing ones are computed."""
    t0 = time.perf_counter()
    rows = []
    try:
        learned = load_learned(model)
    except Exception as err:
        return {"rows": [failed_row(r, f"loading the skill failed: {type(err).__name__}: {err}") for r in runs],
                "seconds": time.perf_counter() - t0, "pid": os.getpid()}
    cache = dict(normals or {})
    for run in runs:
        t = time.perf_counter()
        try:
            normal = cache.get(run.group)
            if normal is None:
                try:
                    normal = compute_normal(learned, run)
                except Exception as err:
                    normal = {"error": f"{type(err).__name__}: {err}"}
                cache[run.group] = normal
            if "error" in normal:
                raise RuntimeError(f"the unperturbed run failed: {normal['error']}")
            rows.append(make_row(run, *run_one(learned, run, normal), seconds=time.perf_counter() - t,
                                 formulation=learned.skill.stability))
        except Exception as err:
            rows.append(failed_row(run, err, time.perf_counter() - t, learned.skill.stability))
    return {"rows": rows, "seconds": time.perf_counter() - t0, "pid": os.getpid()}


def where_imported() -> str:
    """The hsmm_drake package a worker imports (to check a cluster runs this checkout)."""
    import hsmm_drake

    return os.path.dirname(hsmm_drake.__file__)
