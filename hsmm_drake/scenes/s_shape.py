"""The paper's S-shape simulation experiment (Sec. III, Fig. 2) as data plus Drake diagrams."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from ..data import load_lasa
from ..learning import GaussianHSMM
from ..learning.stable_ds import LinearSystems, fit_stable_linear_systems
from ..metrics import densify, distance_to_path, rmse, skipped_fraction
from ..systems.bank import LinearSystemBank
from ..systems.point_plant import KinematicPointPlant
from ..systems.weighter import HsmmWeighter
from ..weighting import make_weighting

PAPER_MECHANISMS = ("time", "gmm", "hmm", "thmm", "hsmm", "thsmm")


@dataclasses.dataclass
class SShapeConfig:
    """Settings of the experiment; the defaults are the paper's."""
    shape: str = "Sshape"
    n_samples: int = 200               # T of a normal reproduction
    n_states: int = 6
    hold: tuple[int, int] = (95, 160)  # iterations during which the point is held
    n_steps_perturbed: int = 260
    form: str = "occupancy"            # the HSMM forward variable's form
    formulation: str = "per_state"     # stable-systems fit
    eps: float = 1e-3
    skip_tolerance: float = 0.1        # of the demonstrations' bounding-box diagonal
    seed: int = 0


@dataclasses.dataclass
class LearnedSkill:
    demos: list
    dt: float
    hsmm: GaussianHSMM
    systems: LinearSystems
    mean_demo: np.ndarray
    learn_seconds: float


def learn(config: SShapeConfig) -> LearnedSkill:
    """Fit the shared HSMM and the shared stable linear systems from the demonstrations."""
    t0 = time.perf_counter()
    demos, dt = load_lasa(config.shape, config.n_samples)
    hsmm = GaussianHSMM(config.n_states).fit(demos)
    velocities = [np.gradient(x, dt, axis=0) for x in demos]
    weights = [hsmm.predict_proba(x) for x in demos]
    systems = fit_stable_linear_systems(demos, velocities, weights, eps=config.eps, formulation=config.formulation)
    return LearnedSkill(demos, dt, hsmm, systems, np.mean(demos, axis=0), time.perf_counter() - t0)


def mechanism_options(name: str, config: SShapeConfig, w1=None, w2=None) -> dict:
    if name in ("hsmm", "thsmm"):
        return {"form": config.form}
    if name == "generalized":
        return {"form": config.form, "w1": w1, "w2": w2}
    return {}


def build_diagram(skill: LearnedSkill, weighting, x0, n_steps_hold=()):
    """Weighter -> bank -> kinematic point, with loggers of the position and the weights."""
    builder = DiagramBuilder()
    weighter = builder.AddNamedSystem("weighter", HsmmWeighter(weighting, skill.dt))
    bank = builder.AddNamedSystem("bank", LinearSystemBank.from_systems(skill.systems))
    plant = builder.AddNamedSystem("point", KinematicPointPlant(x0, skill.dt, n_steps_hold))
    builder.Connect(plant.GetOutputPort("position"), weighter.GetInputPort("position"))
    builder.Connect(plant.GetOutputPort("position"), bank.GetInputPort("position"))
    builder.Connect(weighter.GetOutputPort("weights"), bank.GetInputPort("weights"))
    builder.Connect(bank.GetOutputPort("velocity_command"), plant.GetInputPort("velocity_command"))
    x_log = LogVectorOutput(plant.GetOutputPort("position"), builder, skill.dt)
    h_log = LogVectorOutput(weighter.GetOutputPort("weights"), builder, skill.dt)
    return builder.Build(), x_log, h_log


def reproduce(skill: LearnedSkill, weighting, n_steps: int, hold=()):
    """Run one reproduction from the demonstrations' mean start; returns X (T, D), H (T, K)."""
    diagram, x_log, h_log = build_diagram(skill, weighting, skill.mean_demo[0], hold)
    simulator = Simulator(diagram)
    simulator.Initialize()
    simulator.AdvanceTo((n_steps - 0.5) * skill.dt)
    context = simulator.get_context()
    X = x_log.FindLog(context).data().T[:n_steps]
    H = h_log.FindLog(context).data().T[:n_steps]
    return X, H


def evaluate(skill: LearnedSkill, config: SShapeConfig, name: str, w1=None, w2=None) -> dict:
    """Normal and perturbed reproductions of one mechanism and their metrics."""
    opts = mechanism_options(name, config, w1, w2)
    normal = reproduce(skill, make_weighting(name, skill.hsmm, **opts), config.n_samples)
    perturbed = reproduce(skill, make_weighting(name, skill.hsmm, **opts), config.n_steps_perturbed, [config.hold])
    return {"name": name, "normal": normal, "perturbed": perturbed,
            "metrics": reproduction_metrics(skill, config, normal, perturbed)}


def reproduction_metrics(skill: LearnedSkill, config: SShapeConfig, normal, perturbed) -> dict:
    X, _ = normal
    Xp, Hp = perturbed
    path = skill.mean_demo
    span = np.linalg.norm(np.ptp(np.vstack(skill.demos), axis=0))
    tol = config.skip_tolerance * span
    first, last = config.hold
    hold_point = Xp[first - 1]
    dense = densify(path, tol / 10.0)
    return {
        "rmse_normal": rmse(X, path),
        "end_distance_normal": float(np.linalg.norm(X[-1] - path[-1])),
        "end_distance_perturbed": float(np.linalg.norm(Xp[-1] - path[-1])),
        "skipped_fraction_perturbed": skipped_fraction(Xp[last:], path, hold_point, tol),
        "skipped_fraction_normal": skipped_fraction(X[first - 1:], path, X[first - 1], tol),
        "path_error_perturbed": float(np.mean(distance_to_path(Xp, dense))),
        "weights_change_during_hold": float(np.abs(np.diff(Hp[first:last], axis=0)).max()),
        "hold_point": hold_point.tolist(),
        "skip_tolerance": float(tol),
    }
