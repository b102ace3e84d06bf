"""The model railway task (Sec. IV, Fig. 3 bottom): the WAM guides a train over a bridge.

Space matters here: the hand holds the train's coupling through a compliant grasp
(a :class:`~hsmm_drake.scenes.station.GraspConfig` of the scenario), so wherever the arm goes the train is
pulled. After a person holds the arm, the GMM weighting (w1 = 1, w2 = 0) resumes from where the
arm was stopped and keeps the path: the train stays on its track and arrives late by the hold.
The tHSMM weighting (w1 = 0, w2 = 1) has moved on during the hold: the arm executes the later
linear systems from where it was stopped, cuts across the curve ahead and pulls the train
sideways across its rails; :class:`~hsmm_drake.systems.track_monitor.TrackMonitor` judges by
Nadal's flange-climb limit whether a real train would have left the rails.

Setup (numbers in :class:`RailwayConfig` and in :mod:`hsmm_drake.railway.geometry`):

- the track of :data:`hsmm_drake.railway.DEFAULT_TRACK` on the table in front of the WAM
  (0.951 m, two 90 deg curves of radius 0.15 m, a 35 mm bridge on the straight between them);
- the grasp acts at the controlled point ``pusher::tip`` (the ball centre), so the arm is
  controlled, demonstrated, perturbed and measured at the point that holds the train; its
  spring (150 N/m, 3 N s/m, the GraspConfig defaults) lets the level train derail under a
  lateral stretch of 22 mm (3.30 N), less when the hand also lifts it, more when it presses down;
- the arm starts with the tip on the coupling at s = 0 (joint positions by a small IK,
  :func:`start_positions`), so the grasp starts unstretched;
- demonstrations: the teacher's hand guides the gravity-compensated arm along the coupling path
  (0.14 m/s on the plain track, 0.08 m/s over the bridge, 9.1 s) with the grasp acting, so the
  train moves with the hand as it would in a real demonstration.

:class:`RailwayTask` supplies the scenario (with the grasp), the teacher's path, the track
monitor and the :class:`RailwayResult`; :mod:`hsmm_drake.scenes.robot_task` does the rest. This
module also places the track in the WAM scene (:func:`railway_directives`, :func:`track`).

Measured (``hsmm-drake railway``; see the railway issue's report): GMM keeps the train on its
track in every run; tHSMM deviates 2-9 times as far from the path after a hold in the first
curve, and derails the train when the hold begins as the arm enters that curve.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import ClassVar

import numpy as np
from pydrake.geometry import Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import LoadModelDirectives
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.primitives import LogVectorOutput

from ..models import WAM_ON_TABLE_URL, resolve_url
from ..railway import (COUPLING_FRAME, DEFAULT_TRACK, MODEL_NAME, RAILWAY_SCENE_URL, RailwayTrack)
from ..systems.teacher import TeacherHold, TeacherPath
from ..systems.track_monitor import TrackMonitor
from .robot_task import HoldJob, RobotTask, RunResult, TaskConfig
from .station import GraspConfig, WamScenario, grasps_of, plant_of, scene_directives, visualizer_of

GRASP_FRAME = "pusher::tip"
"""The hand's grip point: the controlled end-effector point of the WAM scenes."""


@dataclasses.dataclass
class RailwayConfig(TaskConfig):
    """The task, its grasp and its learning; lengths in m, times in s, forces in N."""
    n_states: int = 8                # as in the paper
    eps: float = 1e-3                # contraction margin of the linear systems (1/s); see RailwayTask
    attractors: str = "free"         # b_i free, as in the paper's fit; see RailwayTask
    grasp_stiffness: float = 150.0   # N/m: a soft grip (22 mm of lateral stretch derails)
    grasp_damping: float = 3.0       # N s/m
    speed: float = 0.14              # the teacher's speed along the plain track (m/s)
    bridge_speed: float = 0.08       # the teacher's speed over the bridge, its ramps and deck (m/s)
    ramp_in: float = 0.04            # arc length (m) over which the teacher speeds up / slows down
    via_spacing: float = 0.03        # arc length (m) between the teacher's via points
    position_noise: float = 0.002    # per via point, between demonstrations
    timing_noise: float = 0.04       # relative, per segment, between demonstrations
    rest: float = 0.5                # the teacher rests at the end before the recording stops
    hold_s: float = 0.10             # the default hold begins when the normal run's car is here
                                     # (m of arc length: 4 cm into the first curve)
    extra_time: float = 3.0          # a reproduction runs this long after the demonstrations' end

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
# The track in the WAM scene: directives, placement, start pose.
# ---------------------------------------------------------------------------------------------

def railway_directives():
    """The directives of ``railway.dmd.yaml`` (for ``WamScenario.directives``)."""
    return list(LoadModelDirectives(resolve_url(RAILWAY_SCENE_URL)).directives)


def table_directives():
    """The table's directives from ``wam_on_table.dmd.yaml`` (add_model + its world weld)."""
    keep = []
    for d in LoadModelDirectives(resolve_url(WAM_ON_TABLE_URL)).directives:
        if d.add_model is not None and d.add_model.name == "table":
            keep.append(d)
        elif d.add_weld is not None and d.add_weld.child.startswith("table::"):
            keep.append(d)
    return keep


@functools.lru_cache(maxsize=1)
def track() -> RailwayTrack:
    """:data:`~hsmm_drake.railway.DEFAULT_TRACK` placed as in ``railway.dmd.yaml`` on the table
    of ``wam_on_table.dmd.yaml`` (read from the directives, via a small plant)."""
    from pydrake.multibody.parsing import ModelDirectives, ProcessModelDirectives
    from pydrake.multibody.plant import MultibodyPlant

    from ..models import make_parser

    plant = MultibodyPlant(0.0)
    ProcessModelDirectives(ModelDirectives(directives=table_directives() + railway_directives()),
                           plant, make_parser(plant))
    plant.Finalize()
    return RailwayTrack.from_plant(plant)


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


def arm_placement(robot: str) -> dict:
    """For an arm other than the WAM: where it stands (it reaches the coupling path at 20 points
    along the track, :func:`~hsmm_drake.station.place_arm`) and its start posture
    (the tip on the coupling at s = 0, pointing down). WamScenario fields."""
    from ..station import place_arm, start_posture

    railway = track()
    points = np.array([railway.coupling_point(s) for s in np.linspace(0.0, railway.length, 20)])
    mount = place_arm(robot, points)
    return dict(robot=robot, arm_mount=mount, initial_positions=start_posture(robot, mount, points[0]))


def railway_scenario(config: RailwayConfig | None = None, perturbations=(),
                     control_period: float = 0.002) -> WamScenario:
    """The WAM on its table, the railway in front of it, the tip on the coupling at s = 0 and
    holding it (the grasp); the camera looks down on the track from the front.
    ``control_period`` (s) is also the plant's step; the paper's control loop is 2 ms."""
    config = config or RailwayConfig()
    arm = dict(initial_positions=list(start_positions()))
    if config.robot != "wam":
        arm = arm_placement(config.robot)
    return WamScenario(directives=railway_directives(), **arm,
                       end_effector_frame=GRASP_FRAME, perturbations=list(perturbations),
                       control_period=control_period,
                       plant_config=MultibodyPlantConfig(time_step=control_period),
                       grasps=[GraspConfig(hand=GRASP_FRAME, object=f"{MODEL_NAME}::{COUPLING_FRAME}",
                                           stiffness=config.grasp_stiffness, damping=config.grasp_damping)],
                       camera_position=[0.8, -0.38, 1.3], camera_target=[0.05, 0.0, 0.78])


# ---------------------------------------------------------------------------------------------
# The task.
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass
class RailwayResult(RunResult):
    """A railway reproduction: the train's progress and the track's verdict."""

    train_times: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    train_s: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    """The car's arc length s (m) along the track."""
    track: dict = dataclasses.field(default_factory=dict)
    """:func:`track_result`: deviations, loads, derailment, arrival."""

    def metrics(self) -> dict:
        return super().metrics() | {"track": self.track}

    def summary(self) -> str:
        t = self.track
        verdict = (f"DERAILED at t {t['derailment_time']:.2f} s, s {t['derailment_s']:.3f} m" if t["derailed"]
                   else "on track")
        return (f"{super().summary()}: {verdict}; max lateral deviation "
                f"{1000 * t['max_lateral_deviation']:.0f} mm, load {t['max_lateral_load']:.2f} N")

    def time_at_arc_length(self, s: float) -> float | None:
        """When the car first reached arc length s (None if it never did)."""
        i = np.flatnonzero(self.train_s >= s)
        return None if len(i) == 0 else float(self.train_times[i[0]])


def time_at_arc_length(result: RailwayResult, s: float) -> float | None:
    return result.time_at_arc_length(s)


class RailwayTask(RobotTask):
    """The railway: HSMM (K = 8) and stable linear systems fitted as in the paper: b_i free, eps = 1e-3.

    Chosen by measurement on the normal (unperturbed) reproductions from the same two
    demonstrations, before looking at the perturbed ones: the railway is a path task, so the
    model should reproduce the demonstrated path and pace. Max lateral deviation of the hand
    from the coupling path (GMM / tHSMM) and when the car passes s = 0.6 m (demonstrations:
    6.0-6.1 s):

    ==================  =============  =============
    eps, attractors     deviation      t(s = 0.6 m)
    ==================  =============  =============
    1e-3, free          4.5 / 5.5 mm   6.2 / 6.1 s
    0.3, free           5 / 6 mm       6.2 / 6.0 s
    1, free             6 / 8 mm       6.5 / 5.8 s
    1, segment ends     4 / 7 mm       8.9 / 6.0 s
    3, segment ends     12 / 9 mm      3.5 / 5.3 s
    ==================  =============  =============

    The melody's choice (eps = 3 towards the segment ends, a margin that lets a time-driven
    weighting catch up) makes the GMM rush the train through the curves at 1.7x the taught
    pace with twice the deviation; b_i free with the smallest margin follows the demonstrations
    best and is the paper's own fit.
    """
    name: ClassVar[str] = "railway"
    config_type: ClassVar[type] = RailwayConfig
    weightings: ClassVar[tuple[str, ...]] = ("gmm", "thsmm")
    recording_note: ClassVar[str] = "a red sphere appears where and when the train derails"

    def scenario(self, perturbations=()) -> WamScenario:
        return railway_scenario(self.config, perturbations)

    def teacher_path(self) -> TeacherPath:
        """The coupling path q(s) sampled every ``via_spacing`` of arc length (the first point,
        the start, is where the hand already is), timed by :meth:`RailwayConfig.arc_times`."""
        c = self.config
        railway = track()
        s, t = c.arc_times(railway.length)
        points = [railway.coupling_point(x).tolist() for x in s[1:]]
        return TeacherPath(via_points=points, times=t[1:].tolist(), position_noise=c.position_noise,
                           timing_noise=c.timing_noise, rest=c.rest)

    @property
    def run_duration(self) -> float:
        return self.config.run_duration

    def teacher_hold(self) -> TeacherHold:
        """The teacher's hand held as the car enters the first curve (the default hold's place);
        the railway's teacher then resumes along the track, late by the hold."""
        c = self.config
        s, t = c.arc_times(track().length)
        return TeacherHold(start=float(np.interp(c.hold_s, s, t)), duration=c.hold_duration, recover="resume")

    def add_monitors(self, builder, station, log_period: float = 0.01) -> dict:
        """The :class:`TrackMonitor` (it reads the plant's state and the grasp) and a log of the
        train's joint state [s, lift, s_dot, lift_dot]."""
        plant = plant_of(station)
        (grasp,) = grasps_of(plant)
        period = plant.time_step() or 0.002
        monitor = builder.AddNamedSystem("track_monitor", TrackMonitor(
            plant, RailwayTrack.from_plant(plant), period=period, grasp=grasp))
        builder.Connect(station.GetOutputPort("plant_state"), monitor.GetInputPort("plant_state"))
        train_log = LogVectorOutput(station.GetOutputPort(f"{MODEL_NAME}.state"), builder, log_period)
        train_log.set_name("train_log")
        return {"track": monitor, "train_log": train_log}

    def make_result(self, common, run, context) -> RailwayResult:
        monitor = run.monitors["track"]
        train = run.monitors["train_log"].FindLog(context)
        s_log = train.data()[0].copy()
        arrived = np.flatnonzero(s_log >= monitor.track.length - 0.01)
        return RailwayResult(**common, train_times=train.sample_times().copy(), train_s=s_log,
                             track=track_result(monitor, context, float(s_log[-1]),
                                                float(train.sample_times()[arrived[0]]) if len(arrived) else None))

    def after_run(self, run, result, context) -> None:
        derailment = run.monitors["track"].derailment(context)
        if derailment is not None:
            add_derailment_marker(run.meshcat)
            show_derailment(run, derailment)

    def default_hold(self, normal: RailwayResult) -> tuple[float, float]:
        start = normal.time_at_arc_length(self.config.hold_s)
        if start is None:
            raise ValueError(f"the normal {normal.label} run never reached s = {self.config.hold_s} m")
        return start, self.config.hold_duration

    def hold_jobs(self, normal: dict, n_runs: int, seed: int, s_range=None,
                  duration_range=(1.0, 1.2)) -> list[HoldJob]:
        """Holds that begin when the normal run's car passes an arc length drawn from ``s_range``
        (default the first curve) and last ``duration_range`` seconds, the same for each weighting."""
        s_range = FIRST_CURVE if s_range is None else s_range
        rng = np.random.default_rng(seed)
        jobs = []
        for i in range(n_runs):
            s, duration = float(rng.uniform(*s_range)), float(rng.uniform(*duration_range))
            for w, result in normal.items():
                start = result.time_at_arc_length(s)
                if start is None:
                    raise ValueError(f"the normal {w} run never reached s = {s:.3f} m")
                jobs.append(HoldJob(w, start, duration, i, {"hold_s": s}))
        return jobs

    def scan_jobs(self, normal: dict, n_onsets: int) -> list[HoldJob]:
        """Holds of the default duration at ``n_onsets`` onsets spread along the whole track."""
        jobs = []
        for i, s in enumerate(np.linspace(0.0, track().length - 0.1, n_onsets)):
            for w, result in normal.items():
                jobs.append(HoldJob(w, result.time_at_arc_length(float(s)), self.config.hold_duration, i,
                                    {"hold_s": float(s)}))
        return jobs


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


FIRST_CURVE = (float(DEFAULT_TRACK.piece_starts[1]), float(DEFAULT_TRACK.piece_starts[2]))
"""Arc lengths (m) of the first curve, the approach to the bridge: 0.06 ... 0.296."""


# ---- Meshcat ---------------------------------------------------------------------------------

MARKER = "/drake/derailment"


def add_derailment_marker(meshcat) -> None:
    """A red sphere, hidden; :func:`show_derailment` moves it and reveals it in the recording."""
    meshcat.SetObject(MARKER, Sphere(0.02), Rgba(1.0, 0.0, 0.0, 0.8))
    meshcat.SetProperty(MARKER, "visible", False)


def show_derailment(run, derailment) -> None:
    """Puts the marker 3 cm above the derailment point and makes it appear in the published
    recording at the derailment time (the recording is re-published)."""
    t, _, point = derailment
    run.meshcat.SetTransform(MARKER, RigidTransform(np.asarray(point) + [0.0, 0.0, 0.03]))
    visualizer = visualizer_of(run.station)
    animation = visualizer.get_mutable_recording()
    animation.SetProperty(0, MARKER, "visible", False)
    animation.SetProperty(animation.frame(t), MARKER, "visible", True)
    visualizer.PublishRecording()
