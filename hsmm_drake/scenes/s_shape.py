"""The paper's S-shape simulation experiment (Sec. III, Fig. 2) as data plus Drake diagrams."""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from ..data import load_lasa
from ..mechanism import WeightingChoice
from ..metrics import densify, distance_to_path, rmse, skipped_fraction
from ..skill import Skill
from ..systems.point_plant import KinematicPointPlant

PAPER_MECHANISMS = ("time", "gmm", "hmm", "thmm", "hsmm", "thsmm")


@dataclasses.dataclass
class SShapeConfig:
    """Settings of the experiment; the defaults are the paper's (K = 6, T = 200, hold 95-160 of 260)."""
    shape: str = "Sshape"              # the LASA shape learned
    n_samples: int = 200               # T of a normal reproduction
    n_states: int = 6                  # K, the paper's
    hold: tuple[int, int] = (95, 160)  # iterations during which the point is held
    n_steps_perturbed: int = 260       # length of a held reproduction (iterations)
    form: str = "occupancy"            # the HSMM forward variable's form
    stability: str = "via_points"      # Skill.fit's formulation: via points, the paper's (each system
                                       # contracts towards its own point); "auto" lets Skill.fit choose
    formulation: str = "blended"       # stable-systems fit
    order: int = 1                     # the paper's first-order skill (2: position and velocity)
                                       # TIME's kernels are the paper's (equally spaced)
    eps: float | None = None           # contraction margin (1/s); None: Skill.fit's default
    skip_tolerance: float = 0.1        # of the demonstrations' bounding-box diagonal
    seed: int = 0                      # recorded with the results (the experiment draws nothing at random)


def learn(config: SShapeConfig) -> Skill:
    """Fit the shared HSMM and the shared stable linear systems from the demonstrations."""
    demos, dt = load_lasa(config.shape, config.n_samples)
    return Skill.fit(demos, dt, config.n_states, stability=config.stability, eps=config.eps,
                     formulation=config.formulation, form=config.form, order=config.order,
                     time_kernels="equal", terminal_rate=None)


def mean_demo(skill: Skill) -> np.ndarray:
    """The demonstrations' mean path (they all have T samples)."""
    return np.mean(skill.demos, axis=0)


def build_diagram(skill: Skill, weighting, x0, n_steps_hold=()):
    """The skill's policy (weighter -> bank) closing the loop on a kinematic point, with loggers of
    the position and the weights."""
    builder = DiagramBuilder()
    policy = builder.AddNamedSystem("policy", skill.policy(weighting))
    plant = builder.AddNamedSystem("point", KinematicPointPlant(x0, skill.dt, n_steps_hold, order=skill.order))
    builder.Connect(plant.GetOutputPort("position"), policy.GetInputPort("position"))
    if skill.order == 1:
        builder.Connect(policy.GetOutputPort("velocity_command"), plant.GetInputPort("velocity_command"))
    else:
        builder.Connect(plant.GetOutputPort("velocity"), policy.GetInputPort("velocity"))
        builder.Connect(policy.GetOutputPort("acceleration_command"), plant.GetInputPort("acceleration_command"))
    x_log = LogVectorOutput(plant.GetOutputPort("position"), builder, skill.dt)
    h_log = LogVectorOutput(policy.GetOutputPort("weights"), builder, skill.dt)
    return builder.Build(), x_log, h_log


def reproduce(skill: Skill, weighting, n_steps: int, hold=()):
    """Run one reproduction in Drake from the demonstrations' mean start; returns X (T, D), H (T, K)."""
    diagram, x_log, h_log = build_diagram(skill, weighting, skill.start, hold)
    simulator = Simulator(diagram)
    simulator.Initialize()
    simulator.AdvanceTo((n_steps - 0.5) * skill.dt)
    context = simulator.get_context()
    X = x_log.FindLog(context).data().T[:n_steps]
    H = h_log.FindLog(context).data().T[:n_steps]
    return X, H


def evaluate(skill: Skill, config: SShapeConfig, name, w1=None, w2=None) -> dict:
    """Normal and perturbed reproductions of one mechanism and their metrics. ``name``: a
    mechanism name (with ``w1``, ``w2`` for "generalized": eq. (6) evaluated literally, also at
    its corners) or a :class:`~hsmm_drake.mechanism.WeightingChoice`; the HSMM form is the
    config's unless the choice says one."""
    if isinstance(name, WeightingChoice):
        choice = name
    else:
        choice = WeightingChoice(name, (("w1", w1), ("w2", w2)) if name == "generalized" else ())
    normal = reproduce(skill, choice.make(skill, form=config.form), config.n_samples)
    perturbed = reproduce(skill, choice.make(skill, form=config.form), config.n_steps_perturbed, [config.hold])
    return {"name": choice.name if choice.name != "generalized" else choice.key, "label": choice.label,
            "normal": normal, "perturbed": perturbed,
            "metrics": reproduction_metrics(skill, config, normal, perturbed)}


def reproduction_metrics(skill: Skill, config: SShapeConfig, normal, perturbed) -> dict:
    X, _ = normal
    Xp, Hp = perturbed
    path = mean_demo(skill)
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


SWEEP_MEASURES = ("skipped_fraction_perturbed", "path_error_perturbed", "rmse_normal", "end_distance_perturbed")


def run_knob_sweep(skill: Skill, config: SShapeConfig, n_values: int = 11, progress: bool = False) -> dict:
    """The time-space knob at ``n_values`` values of lam in [0, 1], measured as :func:`run_sweep`
    measures the (w1, w2) grid: {"time": [...], measure: [...]} for the :data:`SWEEP_MEASURES`."""
    from ..progress import progress_bar

    lams = np.linspace(0.0, 1.0, n_values)
    out = {"time": lams.tolist(), **{k: [] for k in SWEEP_MEASURES}}
    with progress_bar(n_values, "S-shape: time-space knob", "run", enabled=progress) as bar:
        for lam in lams:
            metrics = evaluate(skill, config, WeightingChoice("timespace", (("time", float(lam)),)))["metrics"]
            for k in SWEEP_MEASURES:
                out[k].append(metrics[k])
            bar.update(1)
    return out


def run_sweep(skill: Skill, config: SShapeConfig, n_grid: int, progress: bool = False) -> dict:
    """The generalized weighting (eq. 6) over an n_grid x n_grid grid of (w1, w2) in [0, 1]^2:
    {"w1": [...], "w2": [...], measure: [[value at (w1_i, w2_j)]]} for the :data:`SWEEP_MEASURES`."""
    from ..progress import progress_bar

    grid = np.linspace(0.0, 1.0, n_grid)
    out = {"w1": grid.tolist(), "w2": grid.tolist(), **{k: [] for k in SWEEP_MEASURES}}
    with progress_bar(n_grid * n_grid, "S-shape: (w1, w2) sweep", "run", enabled=progress) as bar:
        for w1 in grid:
            rows = []
            for w2 in grid:
                rows.append(evaluate(skill, config, "generalized", w1=float(w1), w2=float(w2))["metrics"])
                bar.update(1)
            for k in SWEEP_MEASURES:
                out[k].append([r[k] for r in rows])
    return out
