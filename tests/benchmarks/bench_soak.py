"""Robot soak test: a minute of random pushes and holds on the WAM, under every weighting.

    python tests/benchmarks/bench_soak.py [--seconds 60] [--weightings thsmm,gmm,hsmm] [--seeds 0-9]
                                          [--model PATH] [--no-buttons] [--json PATH]

The melody skill reproduces on the WAM station while a person pushes the hand (10-60 N, random
directions, 0.1-0.4 s) and holds it (0.5-1.5 s), one perturbation every 1-3 s, for ``--seconds``
(the skill ends its melody and then holds its goal; the pushes keep coming); one such minute per
seed in ``--seeds`` (``0,3,5`` or ``0-9``). Measured per run:

- nothing goes NaN (state, torques);
- joint speeds against the URDF velocity limits (target: at most 1.05 x), and how long some
  joint is beyond 1.05 x its limit (``over s``: in all; ``run ms``: the longest stretch). An
  excess (a stretch of samples of one joint) is *forced* when, during it or within the 50 ms
  before it, the torque of the push and of gravity on that joint, ``|J^T F + tau_g|``, exceeded
  the joint's effort limit: no controller within the effort limits could have stopped the joint
  then. ``unforc`` is the largest ratio outside forced stretches (the JSON lists those
  stretches: joint, start, duration, peak);
- torques within the effort limits;
- the largest hand force during holds, after the grab's first 0.1 s (the controller is
  specified to yield to 30 N) and including it;
- whether the arm returns to the task: after the minute (whose last 4 s are free of
  perturbations) the simulation goes on, up to ``--settle`` s more, until the tip is within 5 mm
  of the skill's goal (``returned``); ``back s``: how long after the last perturbation it got
  there for good (a GMM replays the rest of the path it was pushed onto, which takes a while);
  when it does not, its distance then and what it touches.

``--no-buttons`` runs the same skill over the bare table: pushes then act on the arm alone, without
the contact impulses a button press or the table gives the pusher's ball.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from _seeds import parse_seeds

from hsmm_drake.mechanism import WeightingChoice
from hsmm_drake.scenes import robot_task
from hsmm_drake.scenes.melody import MelodyTask
from pydrake.multibody.tree import JacobianWrtVariable

from hsmm_drake.scenes.station import (WamScenario, add_force_sources, controller_of, end_effector_frame,
                                       make_perturbation_source, make_wam_station, plant_of)
from hsmm_drake.skill import Skill
from hsmm_drake.systems.perturbation import PerturbationConfig

TASK = MelodyTask()
SPEED_TOLERANCE = 1.05          # the issue's target: no joint beyond 1.05 x its velocity limit
FORCED_WINDOW = 0.05            # s: an excess within this long after a push beyond a joint's effort
RETURNED = 0.005                # m: back at the goal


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


def push_joint_torques(station, scenario, q: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """(N, n) |J(q_k)^T F_k + tau_g(q_k)|: the joint torques of the hand's force F_k at the tip and
    of gravity, which the motors must overcome to stop the joint (0 where there is no force)."""
    plant = controller_of(station).plant
    context = plant.CreateDefaultContext()
    frame, world = end_effector_frame(plant, scenario), plant.world_frame()
    out = np.zeros_like(q)
    for k in np.flatnonzero(np.any(forces != 0.0, axis=1)):
        plant.SetPositions(context, q[k])
        J = plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, frame, np.zeros(3), world, world)
        out[k] = np.abs(J.T @ forces[k] + plant.CalcGravityGeneralizedForces(context))
    return out


def _forced(beyond: np.ndarray, window: int) -> np.ndarray:
    """True where ``beyond`` (N, n) held at some sample of the ``window`` samples up to this one."""
    counts = np.cumsum(np.vstack([np.zeros((1, beyond.shape[1]), int), beyond.astype(int)]), axis=0)
    start = np.maximum(np.arange(len(beyond)) + 1 - window - 1, 0)
    return counts[np.arange(len(beyond)) + 1] - counts[start] > 0


def touching(station, context) -> list[str]:
    """The geometry pairs in contact in ``context`` (the station's), as "a / b" names."""
    results = station.GetOutputPort("contact_results").Eval(context)
    inspector = station.GetOutputPort("query_object").Eval(context).inspector()
    pairs = [results.point_pair_contact_info(i).point_pair() for i in range(results.num_point_pair_contacts())]
    return sorted({f"{inspector.GetName(p.id_A)} / {inspector.GetName(p.id_B)}" for p in pairs})


def soak(skill: Skill, weighting: str, seconds: float, seed: int, buttons: bool = True, settle: float = 20.0,
         stall_time: float | None = None) -> dict:
    perturbations = random_perturbations(seconds, seed)
    scenario = TASK.scenario(perturbations) if buttons else WamScenario(perturbations=perturbations)
    if stall_time is not None:                 # the stall reaction's delay (0: off), to compare with and without
        import dataclasses

        scenario.controller = dataclasses.replace(scenario.controller, stall_time=stall_time)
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
    tip_port = station.GetOutputPort("wam.tip_position")
    station_context = diagram.GetSubsystemContext(station, context)
    end = seconds
    while np.linalg.norm(tip_port.Eval(station_context) - skill.goal) >= RETURNED and end < seconds + settle:
        end = min(end + 0.5, seconds + settle)          # no perturbation any more: let it come back
        simulator.AdvanceTo(end)
    t = state_log.FindLog(context).sample_times()
    x = state_log.FindLog(context).data().T
    tau = torque_log.FindLog(context).data().T
    tip = tip_log.FindLog(context).data().T
    force_vectors = force_log.FindLog(context).data().T
    force = np.linalg.norm(force_vectors, axis=1)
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
    ratio = np.abs(v) / v_limits
    excess = ratio > SPEED_TOLERANCE                          # (N, n) joint beyond its limit
    forced = _forced(push_joint_torques(station, scenario, x[:, :n], force_vectors) > effort, round(FORCED_WINDOW / h))
    over = excess.any(axis=1)
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate(([0], over.astype(int), [0])))))[::2]
    unforced = np.where(forced, 0.0, ratio)
    stretches = []                                            # [joint, start s, duration s, peak ratio]
    for j in range(n):
        edges = np.flatnonzero(np.diff(np.concatenate(([0], (excess[:, j] & ~forced[:, j]).astype(int), [0]))))
        stretches += [[j + 1, float(t[a]), float((b - a) * h), float(ratio[a:b, j].max())]
                      for a, b in zip(edges[::2], edges[1::2])]
    controller = station.GetSubsystemByName("controller")
    backoffs = int(controller.stall_state(station.GetMutableSubsystemContext(controller, station_context))[6])
    distance = float(np.linalg.norm(tip[-1] - skill.goal))
    at_goal = np.linalg.norm(tip - skill.goal, axis=1) < RETURNED
    away = np.flatnonzero(~at_goal)
    back_at = t[away[-1] + 1] if away.size and away[-1] + 1 < len(t) else (t[0] if not away.size else np.inf)
    return {
        "weighting": weighting, "seconds": seconds, "perturbations": len(perturbations),
        "pushes": sum(p.kind == "push" for p in perturbations), "holds": sum(p.kind == "hold" for p in perturbations),
        "finite": bool(np.all(np.isfinite(x)) and np.all(np.isfinite(tau))),
        "speed_ratio_per_joint": (np.abs(v).max(axis=0) / v_limits).round(3).tolist(),
        "max_speed_ratio": float((np.abs(v) / v_limits).max()),
        "max_speed_ratio_unforced": float(unforced.max()),
        "over_limit_s": float(over.sum() * h),
        "over_limit_forced_s": float((excess & forced).any(axis=1).sum() * h),
        "unforced_stretches": sorted(stretches, key=lambda r: r[1]),
        "longest_over_limit_s": float(runs.max() * h) if runs.size else 0.0,
        "max_torque_ratio": float((np.abs(tau) / effort).max()),
        "hold_force_max": float(force[in_hold].max()) if in_hold.any() else 0.0,
        "hold_force_after_grab_max": float(force[after_grab].max()) if after_grab.any() else 0.0,
        "hold_force_max_at_s": float(t[in_hold][np.argmax(force[in_hold])]) if in_hold.any() else None,
        "goal_distance_end": distance,
        "returned": distance < RETURNED,
        "return_time_s": float(max(back_at - last_end, 0.0)),
        "touching_at_end": [] if distance < RETURNED else touching(station, diagram.GetSubsystemContext(station, context)),
        "rest_after_last_perturbation": float(seconds - last_end),
        "backoffs": backoffs,                          # stalls against contact the controller backed off from
        "simulated_s": float(end),
        "real_time_factor": seconds / wall,            # of the first ``seconds``
    }


def print_runs(results: list[dict]) -> None:
    print(f"{'weighting':9s} {'seed':>4s} {'pert':>4s} {'finite':>6s} {'v/vmax':>6s} {'unforc':>6s} {'tau/max':>7s} "
          f"{'hold F':>6s} {'F>0.1s':>6s} {'over s':>6s} {'forced':>6s} {'run ms':>6s} {'goal d':>8s} {'back s':>6s} {'RTF':>4s} "
          f"{'stalls':>6s}  "
          f"touching at the end")
    for r in results:
        print(f"{r['weighting']:9s} {r['seed']:4d} {r['perturbations']:4d} {str(r['finite']):>6s} "
              f"{r['max_speed_ratio']:6.2f} {r['max_speed_ratio_unforced']:6.2f} {r['max_torque_ratio']:7.2f} "
              f"{r['hold_force_max']:6.1f} {r['hold_force_after_grab_max']:6.1f} {r['over_limit_s']:6.3f} "
              f"{r['over_limit_forced_s']:6.3f} {r['longest_over_limit_s'] * 1e3:6.0f} "
              f"{r['goal_distance_end'] * 1e3:6.1f}mm {r['return_time_s']:6.1f} {r['real_time_factor']:4.1f} "
              f"{r.get('backoffs', 0):6d}  "
              f"{', '.join(r['touching_at_end'])}")


def print_summary(results: list[dict]) -> None:
    print(f"\n{'weighting':9s} {'runs':>4s} {'finite':>6s} {'<=1.05':>6s} {'unforced <=1.05':>15s} "
          f"{'worst':>6s} {'worst unforced':>14s} {'hold F>0.1s max':>15s} {'returned':>8s} {'back s max':>10s}")
    for w in dict.fromkeys(r["weighting"] for r in results):
        rs = [r for r in results if r["weighting"] == w]
        print(f"{w:9s} {len(rs):4d} {sum(r['finite'] for r in rs):6d} "
              f"{sum(r['max_speed_ratio'] <= SPEED_TOLERANCE for r in rs):6d} "
              f"{sum(r['max_speed_ratio_unforced'] <= SPEED_TOLERANCE for r in rs):15d} "
              f"{max(r['max_speed_ratio'] for r in rs):6.2f} {max(r['max_speed_ratio_unforced'] for r in rs):14.2f} "
              f"{max(r['hold_force_after_grab_max'] for r in rs):15.1f} {sum(r['returned'] for r in rs):8d} "
              f"{max((r['return_time_s'] for r in rs if r['returned']), default=float('nan')):10.1f}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per weighting (default 60)")
    parser.add_argument("--weightings", default="thsmm,gmm,hsmm", help="comma-separated (default thsmm,gmm,hsmm)")
    parser.add_argument("--seeds", default="0", help="seeds of the random perturbations: 0,3,5 or 0-9 (default 0)")
    parser.add_argument("--model", type=Path, help="a melody model file (default: learn it first)")
    parser.add_argument("--no-buttons", action="store_true",
                        help="the WAM on its table without the buttons (no contact impulses on the pusher)")
    parser.add_argument("--settle", type=float, default=20.0,
                        help="simulate up to this long after the minute for the arm to come back (default 20 s)")
    parser.add_argument("--stall-time", type=float, default=None,
                        help="the controller's stall_time (s; 0 turns the stall reaction off; default: the config's)")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore")
    if args.model:
        skill = Skill.load(args.model)
    else:
        skill = robot_task.learn(TASK)
    results = [dict(soak(skill, w, args.seconds, seed, not args.no_buttons, args.settle, args.stall_time), seed=seed)
               for seed in parse_seeds(args.seeds) for w in args.weightings.split(",")]
    print(f"soak: {args.seconds:g} s of random pushes (10-60 N) and holds per weighting and seed, melody skill, "
          f"{'without' if args.no_buttons else 'with'} the buttons")
    print_runs(results)
    print_summary(results)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
