"""One protocol for the robot experiments, and the generic learn / run / sweep that serve them.

A :class:`RobotTask` supplies only what differs between the melody and the railway: its
configuration (a :class:`TaskConfig` dataclass), its :meth:`~RobotTask.scenario`, the teacher's
path, the monitors it wires on the station (:meth:`~RobotTask.add_monitors`), the typed result
of a run (:meth:`~RobotTask.make_result`, a :class:`RunResult` subclass) and where the holds of
a sweep go. Everything else is here and written once:

- :func:`record_demonstrations` and :func:`learn`: kinesthetic demonstrations on the station and
  the skill learned from them (:class:`~hsmm_drake.skill.Skill`, via points);
- :func:`build_run`: the diagram of a reproduction, composed as a user would: the station
  (:func:`~hsmm_drake.scenes.station.make_wam_station`), the skill's policy on
  ``wam.tip_position`` -> ``velocity_command``, the perturbations, the task's monitors, loggers;
- :func:`run`: one reproduction and its result;
- :func:`sweep`: perturbed reproductions in parallel processes (each loads the model file), with a
  progress bar.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import multiprocessing
from dataclasses import dataclass, field
from typing import Callable, ClassVar, Sequence

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, System
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink

from ..data import Demonstrations
from ..mechanism import WeightingChoice
from ..progress import progress_bar
from ..skill import Skill
from ..systems.perturbation import PerturbationConfig
from ..systems.teacher import TeacherPath
from ..systems.velocity_reference import VelocityReference
from .station import (WamScenario, add_force_sources, make_perturbation_source, make_wam_station,
                      plant_of, visualizer_of)
from .teacher import KinestheticTeacher


@dataclass
class TaskConfig:
    """What every robot task has: its demonstrations, its learning and its default hold."""

    n_demos: int = 2                 # as in the paper
    n_states: int = 8
    downsample: int = 10             # learn at 20 ms from the 2 ms control-rate recording
    reg: float = 1e-4                # m^2 added to the output covariances (1 cm spread at least)
    eps: float = 1e-3                # contraction margin of the linear systems (1/s)
    attractors: str = "segment_ends"  # the via-point systems' own points ("free" or "segment_ends")
    hold_duration: float = 1.1       # (s) of the default hold, as in the paper
    seed: int = 0                    # of the teacher's noise between demonstrations
    robot: str = "wam"               # the arm (hsmm_drake.station.arms): wam, panda, ur5, xarm7, ...

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class RunResult:
    """One reproduction on the WAM: what every task logs (times in s, positions in m)."""

    weighting: str
    """The :attr:`WeightingChoice.key` of the run."""
    label: str
    """How the paper writes the weighting (``tHSMM (w1=0, w2=1)``)."""
    hold: tuple[float, float] | None
    """(start, duration) of the hold, in s, or None."""
    times: np.ndarray
    positions: np.ndarray
    """(N, 3) end-effector positions at the control rate."""
    weight_times: np.ndarray
    weights: np.ndarray
    """(N, K) the weighter's output."""

    def metrics(self) -> dict:
        """The run's task measures as plain JSON data."""
        return {"weighting": self.weighting, "hold": None if self.hold is None else list(self.hold)}

    def summary(self) -> str:
        """One line for the console."""
        hold = "no hold" if self.hold is None else f"hold {self.hold[0]:.2f} s + {self.hold[1]:.2f} s"
        return f"{self.label}, {hold}"


@dataclass
class HoldJob:
    """One perturbed reproduction of a sweep (plain data: it crosses process boundaries)."""

    weighting: str
    hold_start: float
    hold_duration: float
    run: int = 0
    extra: dict = field(default_factory=dict)
    """Task-specific notes (where the hold begins along the task, ...)."""


@dataclass
class SweepRun:
    """What a sweep worker returns: the job, the run's metrics and its summary line."""

    job: HoldJob
    metrics: dict
    summary: str


class RobotTask:
    """A robot experiment; subclasses supply what differs (see the module docstring)."""

    name: ClassVar[str] = "task"
    config_type: ClassVar[type] = TaskConfig
    weightings: ClassVar[tuple[str, ...]] = ("thsmm", "gmm")
    """The weightings the experiment compares (the paper's right one first)."""
    recording_note: ClassVar[str] = ""
    """What a viewer of the task's recordings should know (shown over the HTML page)."""

    def __init__(self, config: TaskConfig | None = None, **changes):
        config = config or self.config_type()
        if not isinstance(config, self.config_type):
            raise TypeError(f"{type(self).__name__} needs a {self.config_type.__name__}, "
                            f"got {type(config).__name__}")
        self.config = dataclasses.replace(config, **changes) if changes else config

    # -- what a task supplies -------------------------------------------------------------------
    def scenario(self, perturbations: Sequence[PerturbationConfig] = ()) -> WamScenario:
        raise NotImplementedError

    def teacher_path(self) -> TeacherPath:
        raise NotImplementedError

    @property
    def run_duration(self) -> float:
        """How long (s) a reproduction runs."""
        raise NotImplementedError

    def add_monitors(self, builder: DiagramBuilder, station: Diagram) -> dict[str, System]:
        """Adds the task's monitors and loggers, wired on the station's outputs."""
        return {}

    def make_result(self, common: dict, run: "WamRun", context) -> RunResult:
        """The typed result of a finished run; ``common``: the :class:`RunResult` fields."""
        return RunResult(**common)

    def default_hold(self, normal: RunResult) -> tuple[float, float]:
        """(start, duration) of the hold of the task's showcase run, from its normal run."""
        raise NotImplementedError

    def hold_jobs(self, normal: dict[str, RunResult], n_runs: int, seed: int) -> list[HoldJob]:
        """The sweep's perturbed runs, placed from the normal runs (keys: weighting keys)."""
        raise NotImplementedError

    def after_run(self, run: "WamRun", result: RunResult, context) -> None:
        """Called after a recorded run (e.g. to mark an event in the recording)."""

    # -- helpers --------------------------------------------------------------------------------
    def teacher(self) -> KinestheticTeacher:
        return KinestheticTeacher(self.teacher_path(), seed=self.config.seed)

    def teacher_hold(self):
        """A :class:`~hsmm_drake.systems.teacher.TeacherHold`: where a held demonstration is held
        and how its teacher recovers (what the task wants after a perturbation)."""
        raise NotImplementedError

    @classmethod
    def spec(cls) -> str:
        """``module:Class``, how a sweep worker finds the task again."""
        return f"{cls.__module__}:{cls.__qualname__}"


def task_from_spec(spec: str, config: dict) -> RobotTask:
    module, _, name = spec.partition(":")
    cls = getattr(importlib.import_module(module), name)
    return cls(cls.config_type(**config))


# ---- learning ------------------------------------------------------------------------------------

def record_demonstrations(task: RobotTask, progress=None) -> Demonstrations:
    """The task's kinesthetic demonstrations on the station: (list of (N_m, 3), period)."""
    return task.teacher().record(task.scenario(), task.config.n_demos, progress=progress)


def held_demonstrations(task: RobotTask, n_demos: int = 1, hold=None, seed_offset: int = 1) -> Demonstrations:
    """Kinesthetic demonstrations in which the teacher's hand is held and the teacher then shows
    how the task recovers (:meth:`RobotTask.teacher_hold`: the melody catches up, the railway
    resumes); the teacher's variation is seeded apart from the learning demonstrations'."""
    teacher = task.teacher()
    teacher.seed = None if teacher.seed is None else teacher.seed + seed_offset
    return teacher.record(task.scenario(), n_demos, hold=hold or task.teacher_hold())


def estimate_task_time_weight(task: RobotTask, skill: Skill, demos: Demonstrations | None = None,
                              hold=None, per_state: bool = False):
    """The time-space knob the held demonstrations ask for
    (:func:`hsmm_drake.learning.time_weight.estimate_time_weight` on the skill's kinematic reproduction,
    at the skill's sample period), with the teacher's hold as recorded (a pause detector would
    also find the button presses of the melody, which are part of the task). Returns
    (estimate, the held demonstrations as learned)."""
    from ..learning.time_weight import estimate_time_weight

    hold = hold or task.teacher_hold()
    demos = demos or held_demonstrations(task, hold=hold)
    positions = [np.asarray(x, dtype=float)[::task.config.downsample] for x in demos.positions]
    first = int(round(hold.start / skill.dt)) + 1
    steps = [[(first, first + int(round(hold.duration / skill.dt)) - 1)] for _ in positions]
    return estimate_time_weight(skill, positions, holds=steps, per_state=per_state), positions


def learn_skill(demos: Demonstrations, n_states: int, downsample: int, reg: float = 1e-4,
                eps: float = 1e-3, formulation: str = "per_state", n_iter: int = 300,
                attractors: str = "segment_ends") -> Skill:
    """A :class:`~hsmm_drake.skill.Skill` learned from demonstrations taken every ``downsample`` samples.

    The robot skills use the via-point formulation: each linear system contracts towards its own
    point and the last one towards the goal (the demonstrations' mean end), so every weighting
    whose weights end on the last state arrives there (see :mod:`hsmm_drake.skill`).
    ``reg`` (m^2) is added to every output covariance: 1e-4 gives each Gaussian at least 1 cm of
    spread, the order of the compliant arm's tracking error, so that a position-driven weighting
    does not switch to a wrong state because the arm is a centimetre off the demonstrations.
    They stay first order with the common margin for every system (the measured melody and
    railway figures are of these skills).
    ``attractors="segment_ends"`` makes each linear system contract towards the point where its
    state's segment ends, so that a time-driven weighting that has moved on pulls the arm
    straight towards the current via point; ``"free"`` leaves the b_i free.
    """
    positions, period = demos
    sampled = [np.asarray(x, dtype=float)[::downsample] for x in positions]
    return Skill.fit(sampled, period * downsample, n_states, stability="via_points", eps=eps,
                     formulation=formulation, attractors=attractors, order=1, terminal_rate=None,
                     hsmm_options={"reg": reg, "reg_scale": 1.0, "n_iter": n_iter})   # reg in m^2, absolute


def learn(task: RobotTask, demos: Demonstrations | None = None, progress: bool = False) -> Skill:
    """The task's skill, from ``demos`` or from demonstrations recorded now (with a progress
    bar when ``progress``)."""
    c = task.config
    with progress_bar(total=(0 if demos is not None else c.n_demos) + 1, desc=f"{task.name}: learning",
                      unit="step", enabled=progress) as bar:
        if demos is None:
            bar.set_postfix_str("demonstrations")
            demos = record_demonstrations(task, progress=lambda: bar.update(1))
        bar.set_postfix_str("HSMM and linear systems")
        skill = learn_skill(demos, c.n_states, c.downsample, reg=c.reg, eps=c.eps, attractors=c.attractors)
        bar.update(1)
    return skill


# ---- one reproduction ---------------------------------------------------------------------------

@dataclass
class WamRun:
    """A reproduction's diagram and handles to its parts."""

    diagram: Diagram
    station: Diagram
    scenario: WamScenario
    weighting: WeightingChoice
    position_log: VectorLogSink
    """End-effector positions (3 x N) at the control rate."""
    weights_log: VectorLogSink
    monitors: dict
    meshcat: object = None

    @property
    def plant(self):
        return plant_of(self.station)

    def simulate(self, duration: float, simulator: Simulator | None = None) -> Simulator:
        """Runs from t = 0 (or continues ``simulator``) for ``duration`` s; records the Meshcat
        animation when the station has a visualizer."""
        if simulator is None:
            simulator = Simulator(self.diagram)
            simulator.Initialize()
        visualizer = visualizer_of(self.station)
        if visualizer is not None:
            visualizer.StartRecording()
        simulator.AdvanceTo(simulator.get_context().get_time() + duration)
        if visualizer is not None:
            visualizer.StopRecording()
            visualizer.PublishRecording()
        return simulator


def build_run(task: RobotTask, skill: Skill, weighting, perturbations: Sequence[PerturbationConfig] = (),
              meshcat=None, control_period: float | None = None) -> WamRun:
    """The diagram of one reproduction (see the module docstring). The policy runs the HSMM
    filter once per sample of the skill and holds its weights in between (``sampled=True``), as
    on the robot, where the controller runs 10 times faster than the HSMM."""
    choice = WeightingChoice.parse(weighting)
    scenario = task.scenario(perturbations)
    if control_period is not None:             # the plant steps at the control period too
        plant_config = copy.copy(scenario.plant_config)
        plant_config.time_step = control_period
        scenario = dataclasses.replace(scenario, control_period=control_period, plant_config=plant_config)
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_wam_station(scenario, meshcat))
    policy = builder.AddNamedSystem("policy", skill.policy(choice.make(skill), sampled=True))
    builder.Connect(station.GetOutputPort("wam.tip_position"), policy.GetInputPort("position"))
    if skill.order == 1:
        builder.Connect(policy.GetOutputPort("velocity_command"), station.GetInputPort("velocity_command"))
    else:       # the acceleration, integrated into the controller's velocity command
        reference = builder.AddNamedSystem("velocity_reference", VelocityReference(
            skill.n_positions, scenario.control_period))
        builder.Connect(policy.GetOutputPort("acceleration_command"), reference.get_input_port())
        builder.Connect(reference.get_output_port(), policy.GetInputPort("velocity"))
        builder.Connect(reference.get_output_port(), station.GetInputPort("velocity_command"))
    add_force_sources(builder, station, [make_perturbation_source(station, scenario)])
    monitors = task.add_monitors(builder, station)
    h = scenario.control_period
    position_log = LogVectorOutput(station.GetOutputPort("wam.tip_position"), builder, h)
    position_log.set_name("end_effector_log")
    weights_log = LogVectorOutput(policy.GetOutputPort("weights"), builder, h)
    weights_log.set_name("weights_log")
    diagram = builder.Build()
    diagram.set_name(f"{task.name}_{choice.key}")
    return WamRun(diagram, station, scenario, choice, position_log, weights_log, monitors, meshcat)


def hold(start: float, duration: float) -> PerturbationConfig:
    """A person holding the end effector where it is from ``start`` for ``duration`` s."""
    return PerturbationConfig(kind="hold", start=start, duration=duration)


def run(task: RobotTask, skill: Skill, weighting, hold_start: float | None = None,
        hold_duration: float | None = None, meshcat=None, duration: float | None = None) -> RunResult:
    """One reproduction with ``weighting`` (a name or :class:`WeightingChoice`), held from
    ``hold_start`` for ``hold_duration`` (default the task's) when ``hold_start`` is given."""
    if hold_start is not None and hold_duration is None:
        hold_duration = task.config.hold_duration
    perturbations = [] if hold_start is None else [hold(hold_start, hold_duration)]
    built = build_run(task, skill, weighting, perturbations, meshcat)
    simulator = built.simulate(task.run_duration if duration is None else duration)
    context = simulator.get_context()
    log, weights = built.position_log.FindLog(context), built.weights_log.FindLog(context)
    common = dict(weighting=built.weighting.key, label=built.weighting.label,
                  hold=None if hold_start is None else (float(hold_start), float(hold_duration)),
                  times=log.sample_times().copy(), positions=log.data().T.copy(),
                  weight_times=weights.sample_times().copy(), weights=weights.data().T.copy())
    result = task.make_result(common, built, context)
    if meshcat is not None:
        task.after_run(built, result, context)
    return result


# ---- sweeps --------------------------------------------------------------------------------------

def _sweep_worker(args) -> tuple[int, SweepRun]:
    index, spec, config, model, job = args
    task = task_from_spec(spec, config)
    result = run(task, Skill.load(model), job.weighting, job.hold_start, job.hold_duration)
    return index, SweepRun(job, result.metrics(), result.summary())


def sweep(task: RobotTask, model_path, jobs: Sequence[HoldJob], processes: int | None = None,
          progress: bool = True, log: Callable[[str], None] | None = None) -> list[SweepRun]:
    """Runs the jobs in parallel processes (each loads the model file at ``model_path``), with a
    progress bar; ``log`` gets each run's summary line. Results come back in job order."""
    jobs = list(jobs)
    processes = max(1, min(processes or multiprocessing.cpu_count(), max(len(jobs), 1)))
    results: list[SweepRun | None] = [None] * len(jobs)
    args = [(i, task.spec(), task.config.to_dict(), str(model_path), job) for i, job in enumerate(jobs)]
    ctx = multiprocessing.get_context("spawn")      # Drake objects are not fork-safe
    with progress_bar(total=len(jobs), desc=f"{task.name}: sweep", unit="run", enabled=progress) as bar:
        with ctx.Pool(processes) as pool:
            for index, result in pool.imap_unordered(_sweep_worker, args):
                results[index] = result
                bar.update(1)
                if log is not None:
                    log(result.summary)
    return results
