"""Teaching by hand in the live browser session (``hsmm-drake live --teach``).

The paper's workflow: a person guides the compliant arm through the task a few times, the robot
learns, the person perturbs the reproduction. Here the arm is gravity compensated only (the
controller "off", as in :class:`~hsmm_drake.scenes.teacher.KinestheticTeacher`) and a hand
(a spring-damper on the tool, :class:`TeachHand`) pulls it towards a target the person moves
from the page (:class:`TeachPanel`):

======================  ==========================================================================
control                 effect
======================  ==========================================================================
``hand +x`` ...         one step (1 cm) of the hand per click or key press: arrow keys (x, y),
                        PageUp / PageDown (z)
``hand x (m)`` ...      sliders: where the hand goes (world); a plugged-in gamepad's sticks
                        (which Meshcat reads) move it too
``Record`` (key C)      start recording the tool's path at the control period
``Stop record`` (X)     stop; the recording is checked (long enough, the arm moved) and saved as a
                        demonstration file ``teach_<task>_<n>.csv`` (columns t, x, y, z) that
                        :func:`~hsmm_drake.data.load_demonstrations` (``time_column=True``) and
                        ``hsmm-drake fit --time-column`` read
``Learn`` (key L)       fit a :class:`~hsmm_drake.skill.Skill` from the recordings in another
                        process (the simulation keeps running at real time; the page says that
                        learning is under way and when it is done), then reproduce it: the live
                        session's Hold, Push, weighting buttons and knob act on it as always
``Save`` (key S)        write the learned model file (after Learn)
``Stop``                end the session
======================  ==========================================================================

The page's messages appear as the last line of the controls (a label, not a button to press).
A bad recording (too short, the arm never moved) or a Learn with too few recordings gets a
message and loses nothing already recorded.
"""

from __future__ import annotations

import math
import multiprocessing
import time
from dataclasses import replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem, ValueProducer
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Multiplexer

from .. import _validate
from ..models import find_frame
from ..systems._forces import forces_at_point
from .session import LiveSession, LiveStats, robot_task

RECORD, STOP_RECORD, LEARN, SAVE, QUIT = "Record", "Stop record", "Learn", "Save", "Stop"
MOVES = {"hand +x": ("ArrowUp", (1, 0, 0)), "hand -x": ("ArrowDown", (-1, 0, 0)),
         "hand +y": ("ArrowLeft", (0, 1, 0)), "hand -y": ("ArrowRight", (0, -1, 0)),
         "hand up": ("PageUp", (0, 0, 1)), "hand down": ("PageDown", (0, 0, -1))}
SLIDERS = ("hand x (m)", "hand y (m)", "hand z (m)")
KEYS = {RECORD: "KeyC", STOP_RECORD: "KeyX", LEARN: "KeyL", SAVE: "KeyS"}
MESSAGE_PREFIX = "» "
HAND_PATH = "/teach/hand"

MIN_DURATION = 1.0
"""s: a shorter recording is refused."""
MIN_TRAVEL = 0.02
"""m: a recording whose tool never got this far from where it began is refused."""
MIN_RECORDINGS = 2
"""Learn needs at least this many recordings (the paper's robot learned from two)."""


# ---- the recordings ----------------------------------------------------------------------------

def check_recording(times, positions, number: int = 1) -> None:
    """ValueError with a message for the page when recording ``number`` is unusable."""
    times, positions = np.asarray(times, float), np.asarray(positions, float)
    if positions.ndim != 2 or positions.shape[1] != 3 or len(times) != len(positions):
        raise ValueError(f"recording {number}: expected (N, 3) positions with N times, got {positions.shape}")
    duration = float(times[-1] - times[0]) if len(times) else 0.0
    if len(times) < 2 or duration < MIN_DURATION:
        raise ValueError(f"recording {number} is too short ({duration:.1f} s): record at least "
                         f"{MIN_DURATION:.0f} s")
    if not np.all(np.isfinite(positions)):
        raise ValueError(f"recording {number} holds NaN or inf positions")
    travel = float(np.linalg.norm(positions - positions[0], axis=1).max())
    if travel < MIN_TRAVEL:
        raise ValueError(f"recording {number}: the arm never moved ({1000 * travel:.0f} mm); guide it at least "
                         f"{100 * MIN_TRAVEL:.0f} cm")


def check_recordings(paths: Sequence) -> None:
    """ValueError when there are too few recordings to learn from."""
    if len(paths) < MIN_RECORDINGS:
        raise ValueError(f"too few recordings ({len(paths)}): record at least {MIN_RECORDINGS} demonstrations, "
                         "then Learn")


def save_recording(path, times, positions) -> Path:
    """Writes a recording as CSV (header t,x,y,z; time from 0)."""
    path = Path(path)
    times = np.asarray(times, float)
    table = np.column_stack([times - times[0], np.asarray(positions, float)])
    np.savetxt(path, table, delimiter=",", header="t,x,y,z", comments="", fmt="%.6f")
    return path


def learn_from_recordings(paths, task: str, robot: str = "wam", n_states: int | None = None):
    """The :class:`~hsmm_drake.skill.Skill` of the task's learning (its K, sample period,
    regularization, linear systems) fitted to the recording files."""
    from ..data import Demonstrations, load_demonstrations
    from ..scenes.robot_task import learn_skill

    check_recordings(list(paths))
    config = robot_task(task, robot=robot).config
    demos, dt = load_demonstrations(list(paths), time_column=True)
    return learn_skill(Demonstrations(demos, dt), n_states or config.n_states, config.downsample, reg=config.reg,
                       eps=config.eps, attractors=config.attractors)


def _learn_process(paths, task, robot, n_states, model_path, error_path) -> None:
    """The learning process: writes the model file, or the error's message."""
    import warnings

    warnings.filterwarnings("ignore", category=RuntimeWarning)
    try:
        skill = learn_from_recordings(paths, task, robot, n_states)
        skill.save(model_path, {"task": task, "robot": robot, "taught": [str(p) for p in paths]})
    except Exception as err:                      # the page shows it; nothing recorded is lost
        Path(error_path).write_text(f"{type(err).__name__}: {err}")
        raise SystemExit(1)


# ---- the systems -------------------------------------------------------------------------------

class TeachPanel(LeafSystem):
    """Reads the teach controls (module docstring) every ``period`` into discrete state.

    The hand's target moves towards the goal the controls set at ``max_speed`` at most (a slider
    dragged far does not yank the arm), within ``reach`` of ``start`` on every axis.

    Output ports (state outputs): ``target`` (3, world), ``recording`` (1).
    """

    def __init__(self, meshcat: Meshcat, start, period: float = 0.02, step: float = 0.01,
                 max_speed: float = 0.25, reach: float = 0.4, deadzone: float = 0.15):
        super().__init__()
        if not isinstance(meshcat, Meshcat):
            raise TypeError(f"meshcat must be a pydrake.geometry.Meshcat, got {type(meshcat).__name__}")
        self._m = meshcat
        self._start = _validate.array("start", start, shape=(3,))
        self._period = _validate.real("period", period, low=0.0, low_open=True)
        self._step = _validate.real("step", step, low=0.0, low_open=True)
        self._speed = _validate.real("max_speed", max_speed, low=0.0, low_open=True)
        self._reach = _validate.real("reach", reach, low=0.0, low_open=True)
        self._deadzone = float(deadzone)
        self._buttons = [RECORD, STOP_RECORD] + list(MOVES) + [LEARN, SAVE, QUIT]
        self.remove_controls()
        for name in self._buttons:
            meshcat.AddButton(name, KEYS.get(name) or MOVES.get(name, ("",))[0])
        for i, name in enumerate(SLIDERS):
            meshcat.AddSlider(name, self._start[i] - reach, self._start[i] + reach, 0.005, self._start[i])
        meshcat.SetObject(HAND_PATH, Sphere(0.025), Rgba(0.95, 0.75, 0.2, 0.5))
        meshcat.SetTransform(HAND_PATH, RigidTransform(self._start))
        self._clicks = self.DeclareDiscreteState(np.zeros(len(self._buttons)))
        self._goal = self.DeclareDiscreteState(self._start.copy())
        self._target = self.DeclareDiscreteState(self._start.copy())
        self._sliders_seen = self.DeclareDiscreteState(self._start.copy())
        self._recording = self.DeclareDiscreteState(np.zeros(1))
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._read)
        self.DeclareStateOutputPort("target", self._target)
        self.DeclareStateOutputPort("recording", self._recording)

    def remove_controls(self) -> None:
        buttons, sliders = set(self._m.GetButtonNames()), set(self._m.GetSliderNames())
        for name in [RECORD, STOP_RECORD] + list(MOVES) + [LEARN, SAVE, QUIT]:
            if name in buttons:
                self._m.DeleteButton(name)
        for name in SLIDERS:
            if name in sliders:
                self._m.DeleteSlider(name)

    def clicks(self, name: str) -> int:
        """How many clicks of button ``name`` the page has sent (Meshcat's own count)."""
        return self._m.GetButtonClicks(name)

    def _read(self, context, discrete_state):
        m = self._m
        clicks = np.array([m.GetButtonClicks(name) for name in self._buttons], dtype=float)
        new = np.maximum(clicks - context.get_discrete_state(self._clicks).get_value(), 0).astype(int)
        goal = context.get_discrete_state(self._goal).get_value().copy()
        seen = context.get_discrete_state(self._sliders_seen).get_value().copy()
        recording = context.get_discrete_state(self._recording).get_value()[0]
        by_hand = False
        for k, name in enumerate(self._buttons):
            if name in MOVES and new[k]:
                goal += self._step * new[k] * np.asarray(MOVES[name][1], float)
                by_hand = True
        sliders = np.array([m.GetSliderValue(name) for name in SLIDERS])
        moved = np.isfinite(sliders) & (np.abs(sliders - seen) > 1e-9)
        goal[moved] = sliders[moved]
        pad = m.GetGamepad()
        if pad.index is not None and len(pad.axes) >= 2:
            axes = [a if abs(a) > self._deadzone else 0.0 for a in pad.axes]
            stick = np.array([-axes[1], -axes[0], -axes[3] if len(axes) > 3 else 0.0])
            if np.any(stick):
                goal += self._speed * self._period * stick
                by_hand = True
        goal = np.clip(goal, self._start - self._reach, self._start + self._reach)
        target = context.get_discrete_state(self._target).get_value()
        move = goal - target
        limit = self._speed * self._period
        norm = float(np.linalg.norm(move))
        target = goal if norm <= limit else target + move * (limit / norm)
        if by_hand:                                   # show where the hand is going on the sliders
            for i, name in enumerate(SLIDERS):
                seen[i] = m.SetSliderValue(name, goal[i])
        seen[moved] = sliders[moved]
        if new[self._buttons.index(RECORD)]:
            recording = 1.0
        if new[self._buttons.index(STOP_RECORD)]:
            recording = 0.0
        m.SetTransform(HAND_PATH, RigidTransform(target))
        discrete_state.set_value(self._clicks, clicks)
        discrete_state.set_value(self._goal, goal)
        discrete_state.set_value(self._target, target)
        discrete_state.set_value(self._sliders_seen, seen)
        discrete_state.set_value(self._recording, [recording])
        if new[self._buttons.index(QUIT)] or new[self._buttons.index(LEARN)] or new[self._buttons.index(STOP_RECORD)]:
            return EventStatus.ReachedTermination(self, "a teach request")      # the session reacts at once
        return EventStatus.Succeeded()

    def recording(self, context) -> bool:
        return bool(self.GetMyContextFromRoot(context).get_discrete_state(self._recording).get_value()[0] > 0.5)

    def target(self, context) -> np.ndarray:
        return self.GetMyContextFromRoot(context).get_discrete_state(self._target).get_value().copy()


class TeachHand(LeafSystem):
    """The person's hand on the tool: F = k (target - p) - c v at the end-effector point, and a
    soft hold of the orientation the tool had at the start (as the kinesthetic teacher's hand).

    Input ports: ``body_poses``, ``body_spatial_velocities`` (the plant's), ``target`` (3).
    Output port: ``spatial_forces``.
    """

    def __init__(self, plant: MultibodyPlant, end_effector_frame: str | Frame, stiffness: float = 600.0,
                 damping: float = 40.0, rotational_stiffness: float = 3.0, rotational_damping: float = 0.1,
                 max_force: float = 40.0):
        super().__init__()
        frame = end_effector_frame if isinstance(end_effector_frame, Frame) else find_frame(plant, end_effector_frame)
        self._body = frame.body().index()
        self._i = int(self._body)
        X_BE = frame.GetFixedPoseInBodyFrame()
        self._p_BE, self._R_BE = X_BE.translation().copy(), X_BE.rotation().matrix().copy()
        self._k = _validate.real("stiffness", stiffness, low=0.0, low_open=True)
        self._c = _validate.real("damping", damping, low=0.0)
        self._kr = _validate.real("rotational_stiffness", rotational_stiffness, low=0.0)
        self._dr = _validate.real("rotational_damping", rotational_damping, low=0.0)
        self._max_force = _validate.real("max_force", max_force, low=0.0, low_open=True)
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make(plant.get_body_poses_output_port().Allocate().get_value()))
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities",
            AbstractValue.Make(plant.get_body_spatial_velocities_output_port().Allocate().get_value()))
        self._target = self.DeclareVectorInputPort("target", 3)
        self._grip = self.DeclareDiscreteState(np.eye(3).ravel())
        self.DeclareInitializationDiscreteUpdateEvent(self._latch_grip)
        self._wrench = self.DeclareCacheEntry(
            "wrench", ValueProducer(allocate=AbstractValue.Make(np.zeros(6)).Clone, calc=self._calc_wrench),
            prerequisites_of_calc={self.xd_ticket()} | {self.input_port_ticket(p.get_index()) for p in
                                                         (self._poses, self._velocities, self._target)})
        self.DeclareAbstractOutputPort("spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
                                       self._calc_spatial_forces, prerequisites_of_calc={self._wrench.ticket()})

    def _pose(self, context):
        X_WB = self._poses.Eval(context)[self._i]
        R_WB = X_WB.rotation().matrix()
        return X_WB.translation() + R_WB @ self._p_BE, R_WB @ self._R_BE, R_WB

    def _latch_grip(self, context, discrete_state):
        discrete_state.set_value(self._grip, self._pose(context)[1].ravel())

    def _calc_wrench(self, context, value):
        p, R, R_WB = self._pose(context)
        V_WB = self._velocities.Eval(context)[self._i]
        w = V_WB.rotational()
        v = V_WB.translational() + np.cross(w, R_WB @ self._p_BE)
        force = self._k * (self._target.Eval(context) - p) - self._c * v
        norm = float(np.linalg.norm(force))
        if norm > self._max_force:
            force *= self._max_force / norm
        S = context.get_discrete_state(self._grip).get_value().reshape(3, 3) @ R.T
        e_R = 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])
        value.set_value(np.concatenate([self._kr * e_R - self._dr * w, force]))

    def _calc_spatial_forces(self, context, output):
        wrench = self._wrench.Eval(context)
        output.set_value(forces_at_point(self._body, self._p_BE, wrench[3:], wrench[:3]))


class TeachSetup:
    """The teach diagram and handles to its parts."""

    def __init__(self, diagram, station, panel, hand, log, scenario, task):
        self.diagram, self.station, self.panel, self.hand = diagram, station, panel, hand
        self.log, self.scenario, self.task = log, scenario, task


def build_teach(task: str, meshcat: Meshcat, robot: str = "wam") -> TeachSetup:
    """The teach diagram of a robot task on ``robot``: the station with the controller off
    (gravity compensation only), the :class:`TeachHand` on its tool, the :class:`TeachPanel`,
    and a log of [recording, tool position] at the control period."""
    from ..scenes.station import add_force_sources, end_effector_frame, make_wam_station, plant_of
    from ..systems.controller import CompliantControllerConfig

    if task not in ("melody", "railway"):
        raise ValueError(f"teach mode is for the robot tasks (melody, railway), not {task!r}")
    robot_task_ = robot_task(task, robot=robot)
    scenario = replace(robot_task_.scenario(), perturbations=[],
                       controller=CompliantControllerConfig.gravity_compensation_only())
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_wam_station(scenario, meshcat))
    plant = plant_of(station)
    frame = end_effector_frame(plant, scenario)
    start = frame.CalcPoseInWorld(plant.GetMyContextFromRoot(station.CreateDefaultContext())).translation()
    panel = builder.AddNamedSystem("teach_panel", TeachPanel(meshcat, start))
    hand = builder.AddNamedSystem("teach_hand", TeachHand(plant, frame))
    builder.Connect(panel.GetOutputPort("target"), hand.GetInputPort("target"))
    add_force_sources(builder, station, [hand])
    zero = builder.AddNamedSystem("no_command", ConstantVectorSource(np.zeros(3)))
    builder.Connect(zero.get_output_port(), station.GetInputPort("velocity_command"))
    mux = builder.AddNamedSystem("recorded", Multiplexer([1, 3]))
    builder.Connect(panel.GetOutputPort("recording"), mux.get_input_port(0))
    builder.Connect(station.GetOutputPort("wam.tip_position"), mux.get_input_port(1))
    log = LogVectorOutput(mux.get_output_port(), builder, scenario.control_period)
    log.set_name("teach_log")
    diagram = builder.Build()
    diagram.set_name(f"teach_{task}")
    return TeachSetup(diagram, station, panel, hand, log, scenario, robot_task_)


# ---- the session -------------------------------------------------------------------------------

class TeachSession(LiveSession):
    """A live session that starts with teaching (module docstring): record, learn, then the live
    reproduction of :class:`~hsmm_drake.live.session.LiveSession` on the learned skill.

    Args (besides LiveSession's, without ``skill``):
        out: the folder of the recordings and the model file.
        n_states: K of the learned skill (default: the task's).

    Attributes (read from any thread): ``phase`` ("teach", "learning", "reproduce", "done"),
    ``recordings`` (the saved files), ``messages`` (what the page said, in order),
    ``model_path`` (after Learn).
    """

    def __init__(self, task: str, robot: str = "wam", out: Path | str = "outputs/live", n_states: int | None = None,
                 **options):
        super().__init__(task, None, robot=robot, out=Path(out), **options)
        if task not in ("melody", "railway"):
            raise ValueError(f"teach mode is for the robot tasks (melody, railway), not {task!r}")
        if n_states is not None:
            _validate.integer("n_states", n_states, low=1)
        self.n_states = n_states
        self.phase = "teach"
        self.recordings: list[Path] = []
        self.messages: list[str] = []
        self.model_path: Path | None = None
        self.teach: TeachSetup | None = None
        self._message_button: str | None = None
        self._saves_seen = 0

    def say(self, text: str) -> None:
        """A message on the page (the controls' last line) and in the log."""
        self.messages.append(text)
        self.log(text)
        if self.meshcat is None:
            return
        if self._message_button is not None and self._message_button in self.meshcat.GetButtonNames():
            self.meshcat.DeleteButton(self._message_button)
        self._message_button = MESSAGE_PREFIX + text
        self.meshcat.AddButton(self._message_button)

    def run(self, wall_time: float | None = None, on_tick: Callable | None = None,
            episodes: int | None = None) -> LiveStats:
        self._open_meshcat()
        started = time.perf_counter()
        try:
            Path(self.out).mkdir(parents=True, exist_ok=True)
            self.teach = build_teach(self.task, self.meshcat, self.robot)
            self.simulator = Simulator(self.teach.diagram)
            self.simulator.set_target_realtime_rate(self.realtime_rate)
            self.simulator.Initialize()
            self.url = self.meshcat.web_url()
            self.say(f"teach: guide the arm (arrow keys, PageUp/PageDown, sliders), {RECORD} / {STOP_RECORD}, "
                     f"then {LEARN}")
            self.ready.set()
            if not self._teach_loop(wall_time, on_tick, started):
                self.phase = "done"
                return self.stats
            self.teach.panel.remove_controls()
            self.meshcat.Delete("/teach")
            self.meshcat.Delete("/drake/visualizer")
            self.phase = "reproduce"
            self._taught_duration = self.skill.n_steps * self.skill.dt + 4.0
            remaining = None if wall_time is None else max(0.0, wall_time - (time.perf_counter() - started))
            stats = self._reproduce(remaining, self._with_save(on_tick), episodes)
            self.phase = "done"
            return stats
        finally:
            self.ready.set()

    def _episode_duration(self, setup) -> float:
        """An episode of the taught skill lasts the task's length or the skill's and 4 s, whichever
        is longer (a demonstration may be longer than the scripted teacher's)."""
        return max(setup.duration, getattr(self, "_taught_duration", 0.0))

    def _teach_loop(self, wall_time, on_tick, started) -> bool:
        """Simulates the teach diagram until learning has succeeded (True) or the session ends."""
        setup, sim = self.teach, self.simulator
        context = sim.get_mutable_context()
        was_recording, learner, learn_seen, quit_seen = False, None, 0, 0
        while True:
            t = context.get_time()
            w0 = time.perf_counter()
            self._limit_catch_up(w0, t)
            sim.AdvanceTo(t + self.chunk)
            self.stats.wall += time.perf_counter() - w0
            self.stats.simulated += context.get_time() - t
            recording = setup.panel.recording(context)
            if recording and not was_recording:
                self.say(f"recording {len(self.recordings) + 1} ...")
            if was_recording and not recording:
                self._finish_recording(context)
            was_recording = recording
            if not recording and not was_recording:
                setup.log.FindMutableLog(context).Clear()        # keep only what a recording needs
            learn = setup.panel.clicks(LEARN)
            if learn > learn_seen and learner is None:
                learner = self._start_learning()
            learn_seen = learn
            if learner is not None and not learner[0].is_alive():
                learner = self._finish_learning(*learner)
                if self.skill is not None:
                    return True
            saves = setup.panel.clicks(SAVE)
            if saves > self._saves_seen:
                self._saves_seen = saves
                self.say("nothing to save yet: Learn first")
            quit_ = setup.panel.clicks(QUIT)
            if quit_ > quit_seen or self._stop.is_set():
                if learner is not None:
                    learner[0].terminate()
                return False
            if on_tick is not None:
                on_tick(self)
            if wall_time is not None and time.perf_counter() - started >= wall_time:
                if learner is not None:
                    learner[0].terminate()
                return False

    def _finish_recording(self, context) -> None:
        data = self.teach.log.FindLog(context)
        flags, samples, times = data.data()[0], data.data()[1:].T, data.sample_times()
        on = np.flatnonzero(flags > 0.5)
        number = len(self.recordings) + 1
        try:
            if not len(on):
                raise ValueError(f"recording {number} is too short (0.0 s): record at least {MIN_DURATION:.0f} s")
            first = on[0]
            while first > 0 and flags[first - 1] > 0.5:
                first -= 1
            last = on[-1] + 1
            check_recording(times[first:last], samples[first:last], number)
        except ValueError as err:
            self.say(f"{err}; kept {len(self.recordings)} recording(s)")
            return
        path = save_recording(Path(self.out) / f"teach_{self.task}_{number}.csv", times[first:last],
                              samples[first:last])
        self.recordings.append(path)
        self.say(f"recording {number} saved ({times[last - 1] - times[first]:.1f} s): {path.name}")

    def _start_learning(self):
        try:
            check_recordings(self.recordings)
        except ValueError as err:
            self.say(str(err))
            return None
        model = Path(self.out) / f"teach_{self.task}_model.npz"
        error = Path(self.out) / f"teach_{self.task}_error.txt"
        error.unlink(missing_ok=True)
        process = multiprocessing.get_context("spawn").Process(
            target=_learn_process, args=([str(p) for p in self.recordings], self.task, self.robot, self.n_states,
                                         str(model), str(error)), daemon=True)
        process.start()
        self.phase = "learning"
        self.say(f"learning from {len(self.recordings)} recordings ... (the arm stays yours meanwhile)")
        return process, model, error

    def _finish_learning(self, process, model, error):
        from ..skill import Skill

        process.join()
        self.phase = "teach"
        if process.exitcode == 0 and model.is_file():
            self.skill, self.model_path = Skill.load(model), model
            self.skill.demos = [np.loadtxt(p, delimiter=",", skiprows=1)[:, 1:][::self._downsample()]
                                for p in self.recordings]
            self.say(f"learned K = {self.skill.n_states} states from {len(self.recordings)} recordings "
                     f"({model.name}); reproducing")
            return None
        reason = error.read_text() if error.is_file() else f"the learning process ended with code {process.exitcode}"
        self.say(f"learning failed: {reason}; the recordings are kept")
        return None

    def _downsample(self) -> int:
        return robot_task(self.task, robot=self.robot).config.downsample

    def _with_save(self, on_tick):
        """The reproduction's tick: a Save button writes the model file again, under a new name."""
        self.meshcat.AddButton(SAVE, KEYS[SAVE])
        self._saves_seen = self.meshcat.GetButtonClicks(SAVE)

        def tick(session):
            clicks = session.meshcat.GetButtonClicks(SAVE)
            if clicks > session._saves_seen:
                session._saves_seen = clicks
                path = Path(session.out) / f"teach_{session.task}_model_{clicks}.npz"
                session.skill.save(path, {"task": session.task, "robot": session.robot,
                                          "taught": [str(p) for p in session.recordings]})
                session.model_path = path
                session.say(f"saved {path}")
            if on_tick is not None:
                on_tick(session)
        return tick
