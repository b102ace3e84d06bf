"""Robot soak test: a minute of random pushes and holds on the WAM, under every weighting.

    python tests/benchmarks/bench_soak.py [--seconds 60] [--weightings thsmm,gmm,hsmm] [--seed 0]
                                          [--model PATH] [--json PATH]

The melody skill reproduces on the WAM station while a person pushes the hand (10-60 N, random
directions, 0.1-0.4 s) and holds it (0.5-1.5 s), one perturbation every 1-3 s, for ``--seconds``
(the skill ends its melody and then holds its goal; the pushes keep coming). Measured per run:

- nothing goes NaN (state, torques);
- joint speeds against the URDF velocity limits (target: at most 1.05 x), and how long some
  joint is beyond its limit (``over s``: in all; ``run ms``: the longest stretch);
- torques within the effort limits;
- the largest hand force during holds, after the grab's first 0.1 s (the controller is
  specified to yield to 30 N) and including it;
- whether the arm returns to the task: its distance from the skill's goal 4 s after the last
  perturbation (the soak ends with a 4 s rest).

``--no-buttons`` runs the same skill over the bare table: pushes then act on the arm alone, without
the contact impulses a button press or the table gives the pusher's ball.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from hsmm_drake.mechanism import WeightingChoice
from hsmm_drake.scenes import robot_task
from hsmm_drake.scenes.melody import MelodyTask
from hsmm_drake.scenes.station import (WamScenario, add_force_sources, make_perturbation_source, make_wam_station,
                                       plant_of)
from hsmm_drake.skill import Skill
from hsmm_drake.systems.perturbation import PerturbationConfig

TASK = MelodyTask()


def random_perturbations(seconds: float, seed: int) -> list[PerturbationConfig]:
    rng = np.random.default_rng(seed)
    out, t = [], 1.0
    while t < seconds - 4.0:
        if rng.random() < 0.6:
            duration = float(rng.uniform(0.1, 0.4))
            direction = rng.normal(size=3)
            out.append(PerturbationConfig(kind="push", start=t, duration=duration,
                                          direction=(direction / np.linalg.norm(direction)).tolist(),
                                          magnitude=float(rng.uniform(10.0, 60.0))))
        else:
            duration = float(rng.uniform(0.5, 1.5))
            out.append(PerturbationConfig(kind="hold", start=t, duration=duration))
        t += duration + float(rng.uniform(1.0, 3.0))
    return [p for p in out if p.end < seconds - 4.0]


def soak(skill: Skill, weighting: str, seconds: float, seed: int, buttons: bool = True) -> dict:
    perturbations = random_perturbations(seconds, seed)
    scenario = TASK.scenario(perturbations) if buttons else WamScenario(perturbations=perturbations)
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_wam_station(scenario))
    policy = builder.AddNamedSystem("policy", skill.policy(WeightingChoice.parse(weighting).make(skill), sampled=True))
    builder.Connect(station.GetOutputPort("wam.tip_position"), policy.GetInputPort("position"))
    builder.Connect(policy.GetOutputPort("velocity_command"), station.GetInputPort("velocity_command"))
    source = make_perturbation_source(station, scenario)
    add_force_sources(builder, station, [source])
    if buttons:
        TASK.add_monitors(builder, station)
    h = scenario.control_period
    state_log = LogVectorOutput(station.GetOutputPort("wam.state"), builder, h)
    torque_log = LogVectorOutput(station.GetOutputPort("wam.torque_commanded"), builder, h)
    tip_log = LogVectorOutput(station.GetOutputPort("wam.tip_position"), builder, h)
    force_log = LogVectorOutput(source.get_force_output_port(), builder, h)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.Initialize()
    t0 = time.perf_counter()
    simulator.AdvanceTo(seconds)
    wall = time.perf_counter() - t0
    context = simulator.get_context()
    t = state_log.FindLog(context).sample_times()
    x = state_log.FindLog(context).data().T
    tau = torque_log.FindLog(context).data().T
    tip = tip_log.FindLog(context).data().T
    force = np.linalg.norm(force_log.FindLog(context).data().T, axis=1)
    plant = plant_of(station)
    arm = plant.GetModelInstanceByName(scenario.arm_model)
    joints = [plant.get_joint(j) for j in plant.GetJointIndices(arm) if plant.get_joint(j).num_velocities() == 1]
    v_limits = np.array([j.velocity_upper_limits()[0] for j in joints])
    effort = np.array([plant.get_joint_actuator(a).effort_limit() for a in plant.GetJointActuatorIndices(arm)])
    n = len(joints)
    v = x[:, n:2 * n]
    in_hold = np.zeros(len(t), bool)
    after_grab = np.zeros(len(t), bool)
    for p in perturbations:
        if p.kind == "hold":
            in_hold |= (t >= p.start) & (t < p.end)
            after_grab |= (t >= p.start + 0.1) & (t < p.end)
    last_end = max((p.end for p in perturbations), default=0.0)
    over = np.any(np.abs(v) > v_limits, axis=1)             # some joint beyond its velocity limit
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate(([0], over.astype(int), [0])))))[::2]
    return {
        "weighting": weighting, "seconds": seconds, "perturbations": len(perturbations),
        "pushes": sum(p.kind == "push" for p in perturbations), "holds": sum(p.kind == "hold" for p in perturbations),
        "finite": bool(np.all(np.isfinite(x)) and np.all(np.isfinite(tau))),
        "speed_ratio_per_joint": (np.abs(v).max(axis=0) / v_limits).round(3).tolist(),
        "max_speed_ratio": float((np.abs(v) / v_limits).max()),
        "over_limit_s": float(over.sum() * h),
        "longest_over_limit_s": float(runs.max() * h) if runs.size else 0.0,
        "max_torque_ratio": float((np.abs(tau) / effort).max()),
        "hold_force_max": float(force[in_hold].max()) if in_hold.any() else 0.0,
        "hold_force_after_grab_max": float(force[after_grab].max()) if after_grab.any() else 0.0,
        "goal_distance_end": float(np.linalg.norm(tip[-1] - skill.goal)),
        "rest_after_last_perturbation": float(seconds - last_end),
        "real_time_factor": seconds / wall,
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per weighting (default 60)")
    parser.add_argument("--weightings", default="thsmm,gmm,hsmm", help="comma-separated (default thsmm,gmm,hsmm)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--model", type=Path, help="a melody model file (default: learn it first)")
    parser.add_argument("--no-buttons", action="store_true",
                        help="the WAM on its table without the buttons (no contact impulses on the pusher)")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore")
    if args.model:
        skill = Skill.load(args.model)
    else:
        skill = robot_task.learn(TASK)
    results = [soak(skill, w, args.seconds, args.seed, not args.no_buttons) for w in args.weightings.split(",")]
    print(f"soak: {args.seconds:g} s of random pushes (10-60 N) and holds per weighting, melody skill, "
          f"{'without' if args.no_buttons else 'with'} the buttons")
    print(f"{'weighting':9s} {'pert':>5s} {'finite':>6s} {'v/vmax':>7s} {'tau/max':>7s} {'hold F':>7s} "
          f"{'F>0.1s':>7s} {'over s':>7s} {'run ms':>6s} {'goal d':>8s} {'RTF':>5s}  per-joint v/vmax")
    for r in results:
        print(f"{r['weighting']:9s} {r['perturbations']:5d} {str(r['finite']):>6s} {r['max_speed_ratio']:7.2f} "
              f"{r['max_torque_ratio']:7.2f} {r['hold_force_max']:7.1f} {r['hold_force_after_grab_max']:7.1f} "
              f"{r['over_limit_s']:7.3f} {r['longest_over_limit_s'] * 1e3:6.0f} "
              f"{r['goal_distance_end'] * 1e3:6.1f}mm {r['real_time_factor']:5.1f}  {r['speed_ratio_per_joint']}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
