"""The model railway task (Sec. IV, Fig. 3 bottom): the WAM guides a train over a bridge.

Space matters here: the hand holds the train's coupling through a compliant grasp
(:func:`~hsmm_drake.systems.track_monitor.add_grasp`), so wherever the arm goes the train is
pulled. After a person holds the arm, the GMM weighting (w1 = 1, w2 = 0) resumes from where the
arm was stopped and keeps the path: the train stays on its track and arrives late by the hold.
The tHSMM weighting (w1 = 0, w2 = 1) has moved on during the hold: the arm executes the later
linear systems from where it was stopped, cuts across the curve ahead and pulls the train
sideways across its rails; :class:`~hsmm_drake.systems.track_monitor.TrackMonitor` judges by
Nadal's flange-climb limit whether a real train would have left the rails.

Setup (numbers in :class:`RailwayConfig` and in :mod:`hsmm_drake.railway`):

- the track of :data:`hsmm_drake.railway.DEFAULT_TRACK` on the table in front of the WAM
  (0.951 m, two 90 deg curves of radius 0.15 m, a 35 mm bridge on the straight between them);
- the grasp acts at the controlled point ``pusher::tip`` (the ball centre), so the arm is
  controlled, demonstrated, perturbed and measured at the point that holds the train; its
  spring (150 N/m, 3 N s/m, the add_grasp defaults) lets the level train derail under a
  lateral stretch of 22 mm (3.30 N), less when the hand also lifts it, more when it presses down;
- the arm starts with the tip on the coupling at s = 0 (joint positions by a small IK,
  :func:`start_positions`), so the grasp starts unstretched;
- demonstrations: the teacher's hand guides the gravity-compensated arm along the coupling path
  (0.14 m/s on the plain track, 0.08 m/s over the bridge, 9.1 s) with the grasp acting, so the
  train moves with the hand as it would in a real demonstration.

Measured (diagrams/railway.py; see the railway issue's report): GMM keeps the train on its
track in every run; tHSMM deviates 2-9 times as far from the path after a hold in the first
curve, and derails the train when the hold begins as the arm enters that curve.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path

import numpy as np
from pydrake.geometry import Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.multibody.tree import LinearBushingRollPitchYaw
from pydrake.systems.primitives import LogVectorOutput

from ..railway import DEFAULT_TRACK, MODEL_NAME, RailwayTrack, default_railway, railway_directives
from ..systems.bank import LinearSystemBank
from ..systems.teacher import KinestheticTeacher, TeacherPath
from ..systems.track_monitor import TrackMonitor, add_grasp
from ..skill import Skill
from .robot_task import WEIGHTINGS, hold, learn_skill, weighter_for
from .wam import WamScenario, build_wam_diagram, scene_directives

GRASP_FRAME = "pusher::tip"
"""The hand's grip point: the controlled end-effector point of the WAM scenes."""


@dataclasses.dataclass
class RailwayConfig:
    """The task, its grasp and its learning; lengths in m, times in s, forces in N."""
    n_demos: int = 2                 # as in the paper
    n_states: int = 8                # as in the paper
    downsample: int = 10             # learn at 20 ms from the 2 ms control-rate recording
    reg: float = 1e-4                # m^2 added to the output covariances (1 cm spread at least)
    eps: float = 1e-3                # contraction margin of the linear systems (1/s); see learn()
    attractors: str = "free"         # b_i free, as in the paper's fit; see learn()
    grasp_stiffness: float = 150.0   # N/m: a soft grip (22 mm of lateral stretch derails)
    grasp_damping: float = 3.0       # N s/m
    speed: float = 0.14              # the teacher's speed along the plain track (m/s)
    bridge_speed: float = 0.08       # ... and over the bridge, ramps and deck (m/s)
    ramp_in: float = 0.04            # arc length (m) over which the teacher speeds up / slows down
    via_spacing: float = 0.03        # arc length (m) between the teacher's via points
    position_noise: float = 0.002    # per via point, between demonstrations
    timing_noise: float = 0.04       # relative, per segment, between demonstrations
    rest: float = 0.5                # the teacher rests at the end before the recording stops
    hold_s: float = 0.10             # the default hold begins when the normal run's car is here
                                     # (m of arc length: 4 cm into the first curve)
    hold_duration: float = 1.1       # (s), as in the melody task
    extra_time: float = 3.0          # a reproduction runs this long after the demonstrations' end
    seed: int = 0

    def arc_times(self, track_length: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(s_k, t_k): the teacher's via arc lengths and their nominal arrival times."""
        length = DEFAULT_TRACK.length if track_length is None else track_length
        n = max(2, int(round(length / self.via_spacing)))
        s = np.linspace(0.0, length, n + 1)
        fine = np.linspace(0.0, length, 4001)
        v = np.array([self._speed_at(x, length) for x in fine])
        t_fine = np.concatenate([[0.0], np.cumsum(np.diff(fine) * 0.5 * (1 / v[1:] + 1 / v[:-1]))])
        return s, np.interp(s, fine, t_fine)

    def _speed_at(self, s: float, length: float) -> float:
        b = DEFAULT_TRACK.bridge
        blend = self.ramp_in
        # Smooth step from speed to bridge_speed around the bridge ends.
        def step(x):
            return 0.5 * (1 + math.tanh(x / (0.5 * blend)))
        on_bridge = step(s - (b.start - 0.5 * blend)) * step((b.end + 0.5 * blend) - s)
        v = self.speed + (self.bridge_speed - self.speed) * on_bridge
        # Start and end: speed up from and slow down to 30 % of v.
        ends = min(1.0, s / self.ramp_in, (length - s) / self.ramp_in)
        return v * (0.3 + 0.7 * max(ends, 0.0))

    @property
    def task_duration(self) -> float:
        """Nominal duration of a demonstration (without the rest)."""
        return float(self.arc_times()[1][-1])

    @property
    def run_duration(self) -> float:
        return self.task_duration + self.rest + self.extra_time


# ---------------------------------------------------------------------------------------------
# The scene: start pose, scenario, grasp and monitor.
# ---------------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=4)
def start_positions(s: float = 0.0) -> tuple[float, ...]:
    """Arm joint positions with the tip on the train's coupling at arc length s, the pusher
    pointing straight down, as near the default WAM pose as possible (IK, once per process)."""
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.multibody.parsing import ModelDirectives, ProcessModelDirectives
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.solvers import Solve

    from ..models import find_frame, make_parser

    plant = MultibodyPlant(0.0)
    ProcessModelDirectives(ModelDirectives(directives=scene_directives(
        WamScenario(directives=railway_directives()))), plant, make_parser(plant))
    plant.Finalize()
    target = RailwayTrack.from_plant(plant).coupling_point(s)
    tip = find_frame(plant, GRASP_FRAME)
    ik = InverseKinematics(plant, plant.CreateDefaultContext(), with_joint_limits=True)
    ik.AddPositionConstraint(tip, np.zeros(3), plant.world_frame(), target, target)
    ik.AddAngleBetweenVectorsConstraint(tip, [0.0, 0.0, 1.0], plant.world_frame(), [0.0, 0.0, -1.0],
                                        0.0, 0.02)
    q0 = plant.GetPositions(plant.CreateDefaultContext())
    prog = ik.get_mutable_prog()
    train = plant.GetModelInstanceByName(MODEL_NAME)               # the train stays at s = 0
    for joint in plant.GetJointIndices(train):
        j = plant.get_joint(joint)
        for i in range(j.position_start(), j.position_start() + j.num_positions()):
            prog.AddBoundingBoxConstraint(q0[i], q0[i], ik.q()[i])
    prog.AddQuadraticErrorCost(np.eye(len(q0)), q0, ik.q())
    prog.SetInitialGuess(ik.q(), q0)
    result = Solve(prog)
    if not result.is_success():
        raise RuntimeError(f"no arm pose puts {GRASP_FRAME} on the coupling at s = {s}")
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, result.GetSolution(ik.q()))
    return tuple(float(x) for x in plant.GetPositions(context, plant.GetModelInstanceByName("wam")))


def railway_scenario(perturbations=(), control_period: float = 0.002) -> WamScenario:
    """The WAM on its table, the railway in front of it, the tip on the coupling at s = 0.
    ``control_period`` (s) is also the plant's step; the paper's control loop is 2 ms."""
    return WamScenario(directives=railway_directives(), initial_positions=list(start_positions()),
                       end_effector_frame=GRASP_FRAME, perturbations=list(perturbations),
                       control_period=control_period,
                       plant_config=MultibodyPlantConfig(time_step=control_period))


def track() -> RailwayTrack:
    """The track as placed in :func:`railway_scenario`."""
    return default_railway()


class RailwayRig:
    """The grasp and the monitor of one diagram, as two hooks of ``build_wam_diagram``.

    ``add_grasp`` (the ``add_to_plant`` hook) adds the grasp bushing between the tip and the
    car's coupling (:func:`~hsmm_drake.systems.track_monitor.add_grasp`); ``monitors`` (the
    ``add_monitors`` hook) adds the :class:`TrackMonitor`, which reads the plant's state and the
    grasp, and a log of the train's joint state [s, lift, s_dot, lift_dot]. Use one rig per
    diagram.
    """

    def __init__(self, config: RailwayConfig, control_period: float = 0.002, log_period: float = 0.01):
        self.config, self.control_period, self.log_period = config, control_period, log_period
        self.grasp: LinearBushingRollPitchYaw | None = None

    def add_grasp(self, plant) -> None:
        self.grasp = add_grasp(plant, hand=GRASP_FRAME, stiffness=self.config.grasp_stiffness,
                               damping=self.config.grasp_damping)

    def hooks(self) -> dict:
        """The keyword arguments of ``build_wam_diagram`` that install the rig."""
        return {"add_to_plant": self.add_grasp, "add_monitors": self.monitors}

    def monitors(self, builder, plant) -> dict:
        if self.grasp is None:
            raise RuntimeError("RailwayRig.monitors needs the grasp: pass add_grasp as "
                               "add_to_plant to the same build_wam_diagram call")
        monitor = builder.AddNamedSystem("track_monitor", TrackMonitor(
            plant, RailwayTrack.from_plant(plant), period=self.control_period, grasp=self.grasp))
        builder.Connect(plant.get_state_output_port(), monitor.GetInputPort("plant_state"))
        train = plant.GetModelInstanceByName(MODEL_NAME)
        train_log = LogVectorOutput(plant.get_state_output_port(train), builder, self.log_period)
        train_log.set_name("train_log")
        return {"track": monitor, "train_log": train_log}


# ---------------------------------------------------------------------------------------------
# Demonstrations and learning.
# ---------------------------------------------------------------------------------------------

def teacher_path(config: RailwayConfig, railway: RailwayTrack | None = None) -> TeacherPath:
    """The coupling path q(s) sampled every ``via_spacing`` of arc length (the first point, the
    start, is where the hand already is), timed by :meth:`RailwayConfig.arc_times`."""
    railway = railway or track()
    s, t = config.arc_times(railway.length)
    points = [railway.coupling_point(x).tolist() for x in s[1:]]
    return TeacherPath(via_points=points, times=t[1:].tolist(), position_noise=config.position_noise,
                       timing_noise=config.timing_noise, rest=config.rest)


def record_demonstrations(config: RailwayConfig):
    """Kinesthetic demonstrations with the train in the hand: (list of (N_m, 3), period)."""
    scenario = railway_scenario()
    rig = RailwayRig(config, scenario.control_period)
    teacher = KinestheticTeacher(teacher_path(config), seed=config.seed)
    return teacher.record(scenario, config.n_demos, add_to_plant=rig.add_grasp)


def learn(config: RailwayConfig, raw_demos=None, control_period=None) -> Skill:
    """HSMM (K = 8) and stable linear systems fitted as in the paper: b_i free, eps = 1e-3.

    Chosen by measurement on the normal (unperturbed) reproductions from the same two
    demonstrations, before looking at the perturbed ones: the railway is a path task, so the
    model should reproduce the demonstrated path and pace. Max lateral deviation of the hand
    from the coupling path (GMM / tHSMM) and when the car passes s = 0.6 m (demonstrations:
    6.0-6.1 s):

    ==================  ===========  =============
    eps, attractors     deviation    t(s = 0.6 m)
    ==================  ===========  =============
    1e-3, free          4.5 / 5.5 mm 6.2 / 6.1 s
    0.3, free           5 / 6 mm     6.2 / 6.0 s
    1, free             6 / 8 mm     6.5 / 5.8 s
    1, segment ends     4 / 7 mm     8.9 / 6.0 s
    3, segment ends     12 / 9 mm    3.5 / 5.3 s
    ==================  ===========  =============

    The melody's choice (eps = 3 towards the segment ends, a margin that lets a time-driven
    weighting catch up) makes the GMM rush the train through the curves at 1.7x the taught
    pace with twice the deviation; b_i free with the smallest margin follows the demonstrations
    best and is the paper's own fit.
    """
    if raw_demos is None:
        raw_demos, control_period = record_demonstrations(config)
    skill = learn_skill(raw_demos, control_period, config.n_states, config.downsample, reg=config.reg,
                        eps=config.eps, attractors=config.attractors)
    skill.raw_demos = raw_demos
    return skill


# ---------------------------------------------------------------------------------------------
# Reproduction.
# ---------------------------------------------------------------------------------------------

def build_railway_diagram(skill: Skill, config: RailwayConfig, weighting: str, perturbations=(),
                          meshcat=None, control_period: float = 0.002):
    w1, w2 = WEIGHTINGS[weighting]
    scenario = railway_scenario(perturbations, control_period)
    rig = RailwayRig(config, scenario.control_period)
    return build_wam_diagram(scenario, weighter=weighter_for(skill, w1, w2),
                             bank=LinearSystemBank.from_systems(skill.systems), meshcat=meshcat,
                             **rig.hooks())


def run_railway(skill: Skill, config: RailwayConfig, weighting: str, hold_start=None,
                hold_duration=None, meshcat=None, duration: float | None = None) -> dict:
    """One reproduction with the train in the hand; returns the logs and the track's verdict."""
    perturbations = [] if hold_start is None else [hold(hold_start, hold_duration)]
    built = build_railway_diagram(skill, config, weighting, perturbations, meshcat)
    if meshcat is not None:
        add_derailment_marker(meshcat)
    simulator = built.simulate(config.run_duration if duration is None else duration)
    context = simulator.get_context()
    monitor = built.monitors["track"]
    log = built.position_log.FindLog(context)
    weights = built.weights_log.FindLog(context)
    train = built.monitors["train_log"].FindLog(context)
    derailment = monitor.derailment(context)
    s_log = train.data()[0]
    arrived = np.flatnonzero(s_log >= monitor.track.length - 0.01)
    result = {"weighting": weighting, "hold": None if hold_start is None else [hold_start, hold_duration],
              "times": log.sample_times(), "positions": log.data().T, "weight_times": weights.sample_times(),
              "weights": weights.data().T, "train_times": train.sample_times(), "train_s": train.data()[0].copy(),
              "track": track_result(monitor, context, float(s_log[-1]),
                                    float(train.sample_times()[arrived[0]]) if len(arrived) else None),
              "meshcat": meshcat}
    if meshcat is not None and derailment is not None:
        show_derailment(built, derailment)
    return result


def track_result(monitor: TrackMonitor, context, final_s: float, arrival_time: float | None = None) -> dict:
    """Plain data: maxima of deviation and rail load, the derailment (time, s, point), and when
    the car came within 1 cm of the end of its track."""
    derailment = monitor.derailment(context)
    dev, load = monitor.max_deviation(context), monitor.max_rail_load(context)
    return {"derailed": derailment is not None,
            "derailment_time": None if derailment is None else derailment[0],
            "derailment_s": None if derailment is None else derailment[1],
            "derailment_point": None if derailment is None else derailment[2].tolist(),
            "max_lateral_deviation": float(dev[0]), "max_vertical_deviation": float(dev[1]),
            "max_lateral_load": float(load[0]), "max_lift": float(load[1]),
            "lateral_limit": monitor.lateral_limit(), "final_s": final_s,
            "completed": bool(final_s > monitor.track.length - 0.02), "arrival_time": arrival_time}


def time_at_arc_length(result: dict, s: float) -> float | None:
    """When the run's car first reached arc length s (None if it never did)."""
    i = np.flatnonzero(result["train_s"] >= s)
    return None if len(i) == 0 else float(result["train_times"][i[0]])


# ---- Meshcat ---------------------------------------------------------------------------------

MARKER = "/drake/derailment"


def add_derailment_marker(meshcat) -> None:
    """A red sphere, hidden; :func:`show_derailment` moves it and reveals it in the recording."""
    meshcat.SetObject(MARKER, Sphere(0.02), Rgba(1.0, 0.0, 0.0, 0.8))
    meshcat.SetProperty(MARKER, "visible", False)


def show_derailment(built, derailment) -> None:
    """Puts the marker 3 cm above the derailment point and makes it appear in the published
    recording at the derailment time (the recording is re-published)."""
    t, _, point = derailment
    built.meshcat.SetTransform(MARKER, RigidTransform(np.asarray(point) + [0.0, 0.0, 0.03]))
    animation = built.visualizer.get_mutable_recording()
    animation.SetProperty(0, MARKER, "visible", False)
    animation.SetProperty(animation.frame(t), MARKER, "visible", True)
    built.visualizer.PublishRecording()


# ---- sweep -----------------------------------------------------------------------------------

def summary_line(job: dict, track_res: dict) -> str:
    hold = f"hold {job['hold_start']:.2f}+{job['hold_duration']:.2f} s"
    if track_res["derailed"]:
        verdict = f"DERAILED at t {track_res['derailment_time']:.2f} s, s {track_res['derailment_s']:.3f} m"
    else:
        verdict = "on track"
    return (f"{job['weighting']:5s} {hold}: {verdict}; max lateral deviation "
            f"{1000 * track_res['max_lateral_deviation']:.0f} mm, load {track_res['max_lateral_load']:.2f} N")


def sweep_worker(job: dict) -> dict:
    """A sweep run in a worker process: loads the model file, runs, returns plain data."""
    skill = Skill.load(job["model"])
    config = RailwayConfig(**job.get("config", {}))
    result = run_railway(skill, config, job["weighting"], job["hold_start"], job["hold_duration"])
    return {**job, "track": result["track"], "summary": summary_line(job, result["track"])}


FIRST_CURVE = (float(DEFAULT_TRACK.piece_starts[1]), float(DEFAULT_TRACK.piece_starts[2]))
"""Arc lengths (m) of the first curve, the approach to the bridge: 0.06 ... 0.296."""


def sweep_jobs(model_path: Path, normal_runs: dict, n_runs: int, seed: int, s_range=FIRST_CURVE,
               duration_range=(1.0, 1.2), config_overrides=None) -> list:
    """Holds that begin when the normal run's car passes an arc length drawn from ``s_range``
    and last ``duration_range`` seconds, for each weighting (the same holds for both)."""
    rng = np.random.default_rng(seed)
    jobs = []
    for run in range(n_runs):
        s, duration = float(rng.uniform(*s_range)), float(rng.uniform(*duration_range))
        for weighting in ("thsmm", "gmm"):
            start = time_at_arc_length(normal_runs[weighting], s)
            if start is None:
                raise ValueError(f"the normal {weighting} run never reached s = {s:.3f} m")
            jobs.append({"model": str(model_path), "weighting": weighting, "run": run, "hold_s": s,
                         "hold_start": start, "hold_duration": duration, "config": config_overrides or {}})
    return jobs
