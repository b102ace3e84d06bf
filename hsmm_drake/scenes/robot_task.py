"""Shared machinery of the robot experiments: learn a skill from kinesthetic demonstrations,
reproduce it on the WAM with a weighting, and run sweeps of perturbed reproductions in parallel."""

from __future__ import annotations

import multiprocessing
import time
from typing import Callable

import numpy as np

from ..skill import Skill
from ..systems.bank import LinearSystemBank
from ..systems.perturbation import PerturbationConfig
from ..systems.weighter import HsmmWeighter
from ..weighting import make_weighting
from .wam import WamScenario, build_wam_diagram

WEIGHTINGS = {"thsmm": (0.0, 1.0), "gmm": (1.0, 0.0), "hsmm": (1.0, 1.0)}


def learn_skill(raw_demos, control_period: float, n_states: int, downsample: int, reg: float = 1e-4,
                eps: float = 1e-3, formulation: str = "per_state", n_iter: int = 300,
                attractors: str = "segment_ends") -> Skill:
    """A :class:`~hsmm_drake.skill.Skill` learned from demonstrations taken every ``downsample`` samples.

    The robot skills use the via-point formulation: each linear system contracts towards its own
    point and the last one towards the goal (the demonstrations' mean end), so every weighting
    whose weights end on the last state arrives there (see :mod:`hsmm_drake.skill`).
    ``reg`` (m^2) is added to every output covariance: 1e-4 gives each Gaussian at least 1 cm of
    spread, the order of the compliant arm's tracking error, so that a position-driven weighting
    does not switch to a wrong state because the arm is a centimetre off the demonstrations.
    ``attractors="segment_ends"`` makes each linear system contract towards the point where its
    state's segment ends, so that a time-driven weighting that has moved on pulls the arm
    straight towards the current via point; ``"free"`` leaves the b_i free.
    """
    demos = [np.asarray(x, dtype=float)[::downsample] for x in raw_demos]
    return Skill.fit(demos, control_period * downsample, n_states, stability="via_points", eps=eps,
                     formulation=formulation, attractors=attractors,
                     hsmm_options={"reg": reg, "reg_scale": 1.0, "n_iter": n_iter})   # reg in m^2, absolute


CORNERS = {(1.0, 0.0): "gmm", (1.0, 1.0): "hsmm", (0.0, 1.0): "thsmm"}


def weighter_for(skill: Skill, w1: float, w2: float, form: str = "occupancy") -> HsmmWeighter:
    """The generalized weighting (eq. 6), as the paper uses on the robot.

    At the corners (GMM, HSMM, tHSMM) the equal, faster dedicated filters are used (the tests
    check the equality); elsewhere the literal log-space evaluation of eq. (6). The filter runs
    at the skill's sample period and its weights are held in between (``sampled=True``), as on
    the robot, where the controller runs 10 times faster than the HSMM.
    """
    name = CORNERS.get((float(w1), float(w2)))
    if name is None:
        weighting = make_weighting("generalized", skill.hsmm, w1=w1, w2=w2, form=form)
    else:
        weighting = make_weighting(name, skill.hsmm, **({} if name == "gmm" else {"form": form}))
    return HsmmWeighter(weighting, skill.dt, sampled=True)


def hold(start: float, duration: float) -> PerturbationConfig:
    return PerturbationConfig(kind="hold", start=start, duration=duration)


def reproduce(skill: Skill, scenario: WamScenario, w1: float, w2: float, duration: float,
              add_monitors: Callable | None = None, meshcat=None):
    """Simulate one reproduction; returns (WamDiagram, Simulator) after ``duration`` seconds."""
    built = build_wam_diagram(scenario, weighter=weighter_for(skill, w1, w2),
                              bank=LinearSystemBank.from_systems(skill.systems),
                              add_monitors=add_monitors, meshcat=meshcat)
    simulator = built.simulate(duration)
    return built, simulator


def run_parallel(worker: Callable, jobs: list, processes: int | None = None, label: str = "run") -> list:
    """Run ``worker(job)`` for every job on the machine's cores, printing a line per finished run."""
    processes = processes or max(1, multiprocessing.cpu_count())
    results = [None] * len(jobs)
    t0 = time.perf_counter()
    ctx = multiprocessing.get_context("spawn")      # Drake objects are not fork-safe
    with ctx.Pool(processes) as pool:
        for done, (index, result) in enumerate(pool.imap_unordered(_indexed, [(worker, i, j) for i, j in
                                                                              enumerate(jobs)]), start=1):
            results[index] = result
            print(f"[{done}/{len(jobs)}] {label} {index}: {result.get('summary', '')} "
                  f"({time.perf_counter() - t0:.1f} s)", flush=True)
    return results


def _indexed(args):
    worker, index, job = args
    return index, worker(job)
