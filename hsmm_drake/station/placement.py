"""Where an arm stands and how it starts: the task placed within its reach, the initial posture
found from the task (inverse kinematics), both from the arm's model alone.

- :func:`place_arm`: the arm's base on the table, on the line y = 0 behind the task, at the
  middle of the band of distances from which every key point of the task (a teacher's via
  points) is reachable with the pusher pointing down (within :data:`TILT` of vertical) and
  every joint inside its limits by a margin (:func:`joint_margins`). The middle of the band
  leaves the most room both ways: towards the arm's full stretch and towards its base.
- :func:`start_posture`: joint positions that put the pusher's tip on a point (above the
  task's first target, or on the train's coupling), pointing straight down, inside the limits
  by the margin, as near the arm's ready posture as possible.

Results are cached per process and, as small JSON files, beside the prepared URDFs (the sweep's
worker processes reuse them).
"""

from __future__ import annotations

import functools
import hashlib
import json

import numpy as np

from .arms import ArmSpec, _cache_dir, arm_scene_directives, get_arm

TILT = np.deg2rad(10.0)
"""rad: how far from vertical the pusher may point at the task's key points (placement)."""
START_TILT = 0.02
"""rad: ... in the initial posture (the controller then holds that orientation)."""
LIMIT_MARGIN = 0.1
"""Fraction of each joint's range kept clear at both ends (at most :data:`MAX_LIMIT_MARGIN`)."""
MAX_LIMIT_MARGIN = 0.25
"""rad."""
TABLE_EDGE = -0.62
"""m: the base's x may not go behind this (the table's top ends at x = -0.7)."""
STEP = 0.025
"""m: the grid of base distances searched."""


class _ArmModel:
    """An arm (and its pusher) alone, base at the world origin, for the inverse kinematics."""

    def __init__(self, arm: ArmSpec):
        from pydrake.multibody.parsing import ModelDirectives, ProcessModelDirectives
        from pydrake.multibody.plant import MultibodyPlant

        from ..models import find_frame, make_parser

        self.arm = arm
        plant = self.plant = MultibodyPlant(0.0)
        directives = [d for d in arm_scene_directives(arm, [0.0, 0.0, 0.0])
                      if not _is_table(d)]
        directives = [_weld_to_world(d, arm) for d in directives]
        ProcessModelDirectives(ModelDirectives(directives=directives), plant, make_parser(plant))
        plant.Finalize()
        self.tip = find_frame(plant, "pusher::tip")
        n = plant.num_positions()
        low, high = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
        margin = joint_margins(low, high)
        self.low, self.high = low + margin, high - margin
        if arm.ready_posture:
            if len(arm.ready_posture) != n:
                raise ValueError(f"arm {arm.name}: ready_posture needs {n} values, got {len(arm.ready_posture)}")
            self.ready = np.clip(np.asarray(arm.ready_posture, float), self.low, self.high)
        else:
            self.ready = np.where(np.isfinite(low + high), 0.5 * (low + high), 0.0)

    def solve(self, target, seed, tilt: float):
        """Joint positions with the tip at ``target`` (base frame), pointing down within
        ``tilt``, inside the shrunk limits, near the ready posture; None if none is found."""
        from pydrake.multibody.inverse_kinematics import InverseKinematics
        from pydrake.solvers import Solve

        plant = self.plant
        ik = InverseKinematics(plant, plant.CreateDefaultContext(), with_joint_limits=False)
        q = ik.q()
        target = np.asarray(target, float)
        ik.AddPositionConstraint(self.tip, np.zeros(3), plant.world_frame(), target, target)
        ik.AddAngleBetweenVectorsConstraint(self.tip, [0.0, 0.0, 1.0], plant.world_frame(),
                                            [0.0, 0.0, -1.0], 0.0, tilt)
        prog = ik.get_mutable_prog()
        prog.AddBoundingBoxConstraint(self.low, self.high, q)
        prog.AddQuadraticErrorCost(np.eye(len(self.ready)), self.ready, q)
        prog.SetInitialGuess(q, np.clip(seed, self.low, self.high))
        result = Solve(prog)
        if not result.is_success():
            return None
        solution = result.GetSolution(q)
        context = plant.CreateDefaultContext()
        plant.SetPositions(context, solution)
        if np.linalg.norm(self.tip.CalcPoseInWorld(context).translation() - target) > 1e-3:
            return None
        return solution


def _is_table(d) -> bool:
    return ((d.add_model is not None and d.add_model.name == "table")
            or (d.add_weld is not None and d.add_weld.child.startswith("table::")))


def _weld_to_world(d, arm: ArmSpec):
    """The arm's base weld (to the table or its mount) made a weld to world at the origin."""
    from pydrake.multibody.parsing import AddWeld, ModelDirective

    if d.add_weld is not None and d.add_weld.child == f"{arm.name}::{arm.base_frame}":
        return ModelDirective(add_weld=AddWeld(parent="world", child=d.add_weld.child))
    return d


def joint_margins(low, high) -> np.ndarray:
    """Per joint: :data:`LIMIT_MARGIN` of its range, at most :data:`MAX_LIMIT_MARGIN` (0 when
    unlimited)."""
    span = np.asarray(high, float) - np.asarray(low, float)
    return np.where(np.isfinite(span), np.minimum(LIMIT_MARGIN * span, MAX_LIMIT_MARGIN), 0.0)


@functools.lru_cache(maxsize=None)
def _model(name: str, urdf: str) -> _ArmModel:
    return _ArmModel(get_arm(name))


def arm_model(arm: ArmSpec | str) -> _ArmModel:
    arm = get_arm(arm)
    return _model(arm.name, arm.urdf)


def _cached(kind: str, arm: ArmSpec, key, compute):
    name = hashlib.sha1(json.dumps([kind, arm.name, arm.urdf, arm.ready_posture, arm.locked_joints, key,
                                    TILT, START_TILT, LIMIT_MARGIN, STEP, TABLE_EDGE]).encode()).hexdigest()[:16]
    path = _cache_dir() / f"{arm.name}-{kind}-{name}.json"
    if path.is_file():
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError):
            pass
    value = compute()
    tmp = path.with_suffix(".tmp" + str(id(value)))
    tmp.write_text(json.dumps(value))
    tmp.replace(path)
    return value


def reachable(arm: ArmSpec | str, points, base, tilt: float = TILT) -> bool:
    """Whether the tip reaches every one of ``points`` (world) from a base at ``base`` (world),
    pointing down within ``tilt``, inside the shrunk joint limits."""
    model = arm_model(arm)
    seed = model.ready
    for p in np.asarray(points, float):
        q = model.solve(p - np.asarray(base, float), seed, tilt)
        if q is None:
            q = model.solve(p - np.asarray(base, float), model.ready, tilt)
            if q is None:
                return False
        seed = q
    return True


def place_arm(arm: ArmSpec | str, points, table_height: float = 0.75) -> list[float]:
    """The base position (world, m) of ``arm`` on the table for a task whose key points are
    ``points`` (world): on y = 0, at the middle of the band of distances behind the task from
    which all are reachable (module docstring). ValueError if there is none."""
    arm = get_arm(arm)
    points = np.asarray(points, float)
    if points.ndim != 2 or points.shape[1] != 3 or not np.all(np.isfinite(points)):
        raise ValueError("place_arm needs an (N, 3) array of finite points")
    key = np.round(points, 4).tolist() + [table_height]

    def compute():
        front = float(points[:, 0].min())
        xs = np.arange(front - 0.05, TABLE_EDGE - 1e-9, -STEP)
        feasible = [x for x in xs if reachable(arm, points, [x, 0.0, table_height])]
        if not feasible:
            raise ValueError(f"arm {arm.name} cannot reach the task's points from anywhere on the table")
        # The longest run of neighbouring feasible distances, and its middle.
        runs, run = [], [feasible[0]]
        for x in feasible[1:]:
            if abs(run[-1] - x - STEP) < 1e-6:
                run.append(x)
            else:
                runs.append(run)
                run = [x]
        runs.append(run)
        best = max(runs, key=len)
        return [float(0.5 * (best[0] + best[-1])), 0.0, float(table_height)]

    return _cached("mount", arm, key, compute)


def start_posture(arm: ArmSpec | str, mount, target) -> list[float]:
    """Joint positions with the tip on ``target`` (world), pointing straight down (within
    :data:`START_TILT`), inside the shrunk limits, near the ready posture; the base at ``mount``."""
    arm = get_arm(arm)
    target = np.asarray(target, float) - np.asarray(mount, float)

    def compute():
        model = arm_model(arm)
        q = model.solve(target, model.ready, START_TILT)
        if q is None:
            raise ValueError(f"arm {arm.name}: no posture puts the tip at {np.round(target, 3).tolist()} "
                             "(from its base) pointing down")
        return [float(x) for x in q]

    return _cached("start", arm, np.round(target, 5).tolist(), compute)
