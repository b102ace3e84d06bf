"""A live session: one task's skill, simulated at real time in a Meshcat page the user acts on.

:func:`build_live` composes the task's diagram the way the experiments do, with the live parts
in place of the scripted ones::

    ControlPanel ──hold, push_force──▶ LiveHand (robot) / LivePoint (S-shape)
         │ selection                        │ grab_point, held
         ▼                                  ▼
    SwitchableWeighter ──weights──▶ LinearSystemBank ──velocity_command──▶ station / point
         ▲ position                                                          │ tip position
         └───────────────────────────────────────────────────────────────────┘
    TaskClock (elapsed, held, delay) and LiveView (the page) read all of it; the task's
    monitors (buttons, track) sit on the station as in the experiments.

:class:`LiveSession` runs it: it creates the Meshcat (Meshcat must be used from the thread that
made it, so everything Meshcat happens in the thread that calls :meth:`LiveSession.run`, or
the one :meth:`LiveSession.start` spawns), advances the simulator paced at ``realtime_rate``
in short chunks, and between chunks reacts to Reset and Stop (from the page or
:meth:`LiveSession.request_stop`) and to the end of the task, after which it starts again.

**A reset** restores every subsystem's default state except the control panel's, sets the time
to 0 and re-initializes the simulator: the weighting selected and the sliders stay as the user
left them, the hand lets go.

**The S-shape** is a kinematic point (no mass, no force): Hold freezes it where it is (the
experiment's own hold, exactly), and Push moves it through an admittance, 30 N giving twice
the demonstrations' mean speed, in the direction of the slider in the plane of the drawing.
On the robot Hold is the experiments' spring-damper on the hand, Push a force on it.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from ..mechanism import LABELS, WeightingChoice
from ..recording import LOOPBACK
from ..skill import Skill
from .controls import MAX_FORCE, ControlPanel
from .systems import KnobFilters, LiveHand, LivePoint, SwitchableWeighter, TaskClock
from .view import PREFIX, ButtonLights, Embedding, LiveFrame, LiveView, NotePlayer, draw_skill, layout_facing

TASKS = ("s-shape", "melody", "railway")
SELECTOR = ("time", "gmm", "hmm", "thmm", "hsmm", "thsmm")
"""The paper's mechanisms, in the selector's order; the knob comes last."""
KNOB_LABEL = "knob"
DEFAULT_WEIGHTING = {"s-shape": "hsmm", "melody": "thsmm", "railway": "gmm"}
"""What each task starts with: the paper's subject for the S-shape, the right one for each robot task."""
LIVE_ZOOM = 0.8
"""The live view's camera stands this fraction of the task camera's distance from its target."""
MAX_LAG = 0.25
"""s the simulation may fall behind the wall clock before its pacing starts afresh (no fast-forward)."""
DELAY_WINDOW = 3.0
"""s of the reference path ahead of the last progress searched by the TaskClock."""


# ---- the skill --------------------------------------------------------------------------------

def robot_task(name: str, seed: int = 0, robot: str = "wam"):
    """The :class:`~hsmm_drake.scenes.robot_task.RobotTask` of "melody" or "railway" on ``robot``."""
    if name == "melody":
        from ..scenes.melody import MelodyTask

        return MelodyTask(seed=seed, robot=robot)
    if name == "railway":
        from ..scenes.railway_task import RailwayTask

        return RailwayTask(seed=seed, robot=robot)
    raise ValueError(f"unknown robot task {name!r}; valid: melody, railway")


def check_task(name: str) -> str:
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; valid: {', '.join(TASKS)}")
    return name


def learn_skill(task: str, progress: bool = False, seed: int = 0, robot: str = "wam") -> Skill:
    """The task's skill, learned as its experiment learns it (LASA demonstrations for the S-shape,
    kinesthetic demonstrations on the simulated WAM for the robot tasks, with teacher noise
    drawn from ``seed``)."""
    check_task(task)
    if task == "s-shape":
        from ..scenes.s_shape import SShapeConfig, learn

        return learn(SShapeConfig(seed=seed))
    from ..scenes import robot_task as protocol

    return protocol.learn(robot_task(task, seed, robot), progress=progress)


def reference_paths(skill: Skill) -> list[np.ndarray]:
    """The demonstrations, or (for a skill loaded from a file, which keeps none) its unperturbed
    tHSMM reproduction by the kinematic point."""
    if skill.demos:
        return [np.asarray(x, float) for x in skill.demos]
    return [skill.rollout("thsmm")[0]]


def reference_path(skill: Skill, rest: float = 0.005) -> np.ndarray:
    """(n, D): the mean of :func:`reference_paths`, each resampled to the mean length, without the
    rest at its end (the samples after it last comes within ``rest`` x its span of its end point:
    a teacher who waits there, a movement that creeps in), so that arriving means reaching it."""
    paths = reference_paths(skill)
    n = int(round(np.mean([len(x) for x in paths])))
    u = np.linspace(0.0, 1.0, n)
    resampled = [np.column_stack([np.interp(u, np.linspace(0.0, 1.0, len(x)), x[:, j]) for j in range(x.shape[1])])
                 for x in paths]
    mean = np.mean(resampled, axis=0)
    far = np.linalg.norm(mean - mean[-1], axis=1) > rest * np.linalg.norm(np.ptp(mean, axis=0))
    moving = np.flatnonzero(far)
    return mean[:moving[-1] + 2] if len(moving) else mean[:1]


@dataclass(frozen=True)
class Selector:
    """The selector's entries: labels (as the paper writes them), the weightings, which is the knob."""

    labels: tuple[str, ...]
    keys: tuple[str, ...]
    entries: tuple
    knob_index: int

    def index_of(self, choice: WeightingChoice | None, lam: float | None, default: str) -> int:
        if lam is not None:
            return self.knob_index
        key = (choice or WeightingChoice.parse(default)).key
        return self.keys.index(key)


def make_selector(skill: Skill, choice: WeightingChoice | None = None, knob_step: float = 0.05) -> Selector:
    """The paper's six mechanisms, ``choice`` when it is none of them (a generalized (w1, w2),
    an HSMM of the other form), and the time-space knob last."""
    choices = [WeightingChoice.parse(n) for n in SELECTOR]
    if choice is not None and choice.key not in {c.key for c in choices}:
        if choice.name == "timespace":
            raise ValueError("give the time-space knob with --time LAM (it is the selector's last entry)")
        choices.append(choice)
    labels = [LABELS[c.name] if not c.options else c.label for c in choices]
    entries = [c.make(skill) for c in choices]
    knob = KnobFilters(lambda lam: skill.weighting("timespace", time=lam), knob_step)
    x0 = skill.start
    for w in entries + [knob.filters[len(knob.filters) // 2]]:       # compile the kernels before pacing starts
        w.advance(w.initial_state(), x0)
    return Selector(tuple(labels) + (KNOB_LABEL,), tuple(c.key for c in choices) + ("timespace",),
                    tuple(entries) + (knob,), len(entries))


# ---- the diagram --------------------------------------------------------------------------------

@dataclass
class LiveSetup:
    """A built live diagram and handles to its parts."""

    task: str
    skill: Skill
    diagram: Diagram
    panel: ControlPanel
    weighter: SwitchableWeighter
    hand: LiveHand | LivePoint
    clock: TaskClock
    view: LiveView
    selector: Selector
    duration: float
    """s: a task's nominal length; an episode lasts this plus the time held."""
    monitors: dict = field(default_factory=dict)
    station: Diagram | None = None
    robot_task: object = None


def _connect_common(builder, position_port, panel, weighter, bank, hand, clock, view):
    """The wiring every task shares (the module docstring's figure)."""
    builder.Connect(position_port, weighter.get_position_input_port())
    builder.Connect(position_port, bank.GetInputPort("position"))
    builder.Connect(panel.get_selection_output_port(), weighter.get_selection_input_port())
    builder.Connect(weighter.get_weights_output_port(), bank.GetInputPort("weights"))
    builder.Connect(panel.get_hold_output_port(), hand.GetInputPort("hold"))
    builder.Connect(panel.get_push_force_output_port(), hand.GetInputPort("push_force"))
    builder.Connect(position_port, clock.GetInputPort("position"))
    builder.Connect(hand.GetOutputPort("held"), clock.GetInputPort("held"))
    builder.Connect(position_port, view.GetInputPort("position"))
    builder.Connect(weighter.get_weights_output_port(), view.GetInputPort("weights"))
    builder.Connect(panel.get_selection_output_port(), view.GetInputPort("selection"))
    builder.Connect(clock.GetOutputPort("clock"), view.GetInputPort("clock"))
    builder.Connect(hand.GetOutputPort("held"), view.GetInputPort("held"))
    builder.Connect(hand.GetOutputPort("grab_point"), view.GetInputPort("grab_point"))
    builder.Connect(panel.get_push_force_output_port(), view.GetInputPort("push_force"))


def build_live(task: str, skill: Skill, meshcat: Meshcat, choice: WeightingChoice | None = None,
               lam: float | None = None, notes: NotePlayer | None = None, robot: str = "wam") -> LiveSetup:
    """The live diagram of ``task`` ("s-shape", "melody" or "railway") with ``skill``, starting with
    ``choice`` (default :data:`DEFAULT_WEIGHTING`) or, with ``lam``, the time-space knob at lam;
    the robot tasks on the arm ``robot`` (:mod:`hsmm_drake.station.arms`)."""
    from ..systems.bank import LinearSystemBank

    check_task(task)
    if lam is not None and not 0.0 <= float(lam) <= 1.0:
        raise ValueError(f"the knob's lam must lie in [0, 1], got {lam}")
    selector = make_selector(skill, choice)
    initial = selector.index_of(choice, lam, DEFAULT_WEIGHTING[task])
    if getattr(skill, "order", 1) != 1:
        raise ValueError(f"the live session runs first-order skills; this one is of order {skill.order} "
                         "(learn it with Skill.fit(order=1) or hsmm-drake fit --order 1)")
    dims = skill.systems.n_dims
    if (task == "s-shape") != (dims == 2):
        raise ValueError(f"the {task} task needs a {'2' if task == 's-shape' else '3'}-D skill, this one is {dims}-D")
    meshcat.Delete(PREFIX)
    builder = DiagramBuilder()
    panel = builder.AddNamedSystem("controls", ControlPanel(
        meshcat, selector.labels, selector.knob_index, initial, 0.5 if lam is None else float(lam), dims=dims))
    weighter = builder.AddNamedSystem("weighter", SwitchableWeighter(selector.entries, skill.dt))
    bank = builder.AddNamedSystem("bank", LinearSystemBank.from_systems(skill.systems, skill.dt))
    reference = reference_path(skill)
    clock = builder.AddNamedSystem("clock", TaskClock(reference, skill.dt, skill.dt,
                                                      max(1, int(round(DELAY_WINDOW / skill.dt)))))
    paths = reference_paths(skill)
    if task == "s-shape":
        return _build_point(builder, task, skill, meshcat, selector, panel, weighter, bank, clock, paths)
    return _build_robot(builder, task, skill, meshcat, selector, panel, weighter, bank, clock, paths, notes,
                        robot)


def _build_point(builder, task, skill, meshcat, selector, panel, weighter, bank, clock, paths) -> LiveSetup:
    everything = np.vstack(paths + [skill.hsmm.means_])
    centre = 0.5 * (everything.min(axis=0) + everything.max(axis=0))
    span = float(np.max(np.ptp(everything, axis=0)))
    scale = 0.6 / span                                           # the drawing is 0.6 m across
    embedding = Embedding(2, scale, tuple(-Embedding(2, scale).point(centre) + [0.0, 0.0, 0.45]))
    target = (0.1, 0.0, 0.45)
    layout = layout_facing((0.1, -0.95, 0.5), target, text_offset=(-0.62, 0.4), bars_offset=(-0.95, -0.25),
                           text_height=0.035, bar_width=0.03, bar_height=0.3, hand_radius=0.022,
                           push_length=0.15)
    draw_skill(meshcat, skill, embedding, layout, paths, thickness=0.004)
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    speeds = [np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)) / (len(x) * skill.dt) for x in paths]
    admittance = 2.0 * float(np.mean(speeds)) / MAX_FORCE
    point = builder.AddNamedSystem("point", LivePoint(skill.start, skill.dt, admittance))
    view = builder.AddNamedSystem("view", LiveView(meshcat, embedding, layout, skill.n_states, selector.labels))
    position = point.GetOutputPort("position")
    _connect_common(builder, position, panel, weighter, bank, point, clock, view)
    builder.Connect(bank.GetOutputPort("velocity_command"), point.GetInputPort("velocity_command"))
    diagram = builder.Build()
    diagram.set_name("live_s_shape")
    return LiveSetup(task, skill, diagram, panel, weighter, point, clock, view, selector,
                     duration=1.5 * skill.n_steps * skill.dt)


def _build_robot(builder, task, skill, meshcat, selector, panel, weighter, bank, clock, paths, notes,
                 arm: str = "wam") -> LiveSetup:
    from ..scenes.station import add_force_sources, end_effector_frame, make_wam_station, plant_of

    robot = robot_task(task, robot=arm)
    scenario = robot.scenario()
    station = builder.AddNamedSystem("station", make_wam_station(scenario, meshcat))
    plant = plant_of(station)
    hand = builder.AddNamedSystem("hand", LiveHand(plant, end_effector_frame(plant, scenario), panel.period,
                                                   offset=scenario.control_period))
    add_force_sources(builder, station, [hand])
    monitors = robot.add_monitors(builder, station)
    embedding = Embedding(3)
    target = np.asarray(scenario.camera_target, float)
    camera = target + LIVE_ZOOM * (np.asarray(scenario.camera_position, float) - target)   # a little closer
    if task == "melody":
        from ..scenes.melody import BUTTON_TOP, BUTTON_XY

        layout = layout_facing(camera, target, text_offset=(-0.5, 0.3),
                               bars_offset=(-0.5, -0.3), text_height=0.018, bar_width=0.012, bar_height=0.12,
                               hand_radius=0.03, push_length=0.12, depth=0.5)
        names = monitors["buttons"].button_names
        lights = ButtonLights(tuple(names), tuple((*BUTTON_XY[n], BUTTON_TOP) for n in names))
        view = LiveView(meshcat, embedding, layout, skill.n_states, selector.labels, buttons=lights, notes=notes)
    else:
        layout = layout_facing(camera, target, text_offset=(-0.45, 0.27),
                               bars_offset=(-0.45, -0.27), text_height=0.016, bar_width=0.011, bar_height=0.11,
                               hand_radius=0.03, push_length=0.12, depth=0.45)
        view = LiveView(meshcat, embedding, layout, skill.n_states, selector.labels, track=monitors["track"].track,
                        train_state_size=station.GetOutputPort("railway.state").size())
    draw_skill(meshcat, skill, embedding, layout, paths)
    view = builder.AddNamedSystem("view", view)
    position = station.GetOutputPort("wam.tip_position")
    _connect_common(builder, position, panel, weighter, bank, hand, clock, view)
    builder.Connect(bank.GetOutputPort("velocity_command"), station.GetInputPort("velocity_command"))
    if task == "melody":
        builder.Connect(monitors["buttons"].get_pressed_output_port(), view.GetInputPort("pressed"))
    else:
        builder.Connect(monitors["track"].GetOutputPort("derailed"), view.GetInputPort("derailed"))
        builder.Connect(station.GetOutputPort("railway.state"), view.GetInputPort("train_state"))
    diagram = builder.Build()
    diagram.set_name(f"live_{task}")
    return LiveSetup(task, skill, diagram, panel, weighter, hand, clock, view, selector, duration=robot.run_duration,
                     monitors=monitors, station=station, robot_task=robot)


# ---- the session ----------------------------------------------------------------------------------

@dataclass
class Episode:
    """One run of the task, from a (re)start to its end or a Reset."""

    number: int
    label: str
    """The weighting selected at the end."""
    duration: float
    held: float
    delay: float
    ended: str
    """"task end", "reset" or "stop"."""
    notes: dict = field(default_factory=dict)

    def summary(self) -> str:
        extra = "".join(f"; {k} {v}" for k, v in self.notes.items())
        return (f"episode {self.number} ({self.ended}), {self.label}: {self.duration:.1f} s, held {self.held:.1f} s, "
                f"delay {self.delay:+.2f} s{extra}")


def check_host(host) -> str:
    """A host name or address for Meshcat to listen on ("*": every interface)."""
    if not isinstance(host, str) or not host or not host.isprintable() or any(c in host for c in " /\t@"):
        raise ValueError(f"host must be a host name or an IP address such as 127.0.0.1 or 0.0.0.0, got {host!r}")
    return host


def is_loopback(host: str) -> bool:
    """Whether ``host`` is this machine only (127.0.0.0/8, ::1 or localhost)."""
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


@dataclass
class LiveStats:
    """What a session measured: simulated and wall-clock seconds spent advancing, and episodes."""

    simulated: float = 0.0
    wall: float = 0.0
    episodes: list = field(default_factory=list)

    @property
    def real_time_factor(self) -> float:
        return self.simulated / self.wall if self.wall > 0 else float("nan")


class LiveSession:
    """Runs a live task (module docstring).

    Args:
        task: "s-shape", "melody" or "railway".
        skill: its skill (:func:`learn_skill`, or :meth:`Skill.load`).
        choice: the weighting to start with (default :data:`DEFAULT_WEIGHTING`), or
        lam: the time-space knob's lam to start with the knob.
        port: the Meshcat port (default: Drake's, the first free from 7000).
        host: the interface Meshcat listens on (default: :data:`LOOPBACK`, this machine only;
            anyone who can open the page can push, hold, switch and stop the robot, so expose it,
            e.g. with "0.0.0.0" or "*", only on purpose).
        realtime_rate: the pacing (1: real time; 0: as fast as the machine goes).
        out: folder for the melody's WAV files where there is no sound card (None: not written).
        log: called with one line per episode and event.
        sound: play the melody's notes (None: where the machine has a sound card).
        robot: the arm of the robot tasks (``wam``, ``panda``, ``ur5``, ``xarm7``, ...).
        chunk: (s of simulated time) advanced between two looks at the requests.
        keep_frames: how many recent :class:`LiveFrame` s :meth:`frames` returns.
    """

    def __init__(self, task: str, skill: Skill, choice: WeightingChoice | None = None, lam: float | None = None,
                 port: int | None = None, realtime_rate: float = 1.0, out: Path | None = None,
                 log: Callable[[str], None] | None = None, sound: bool | None = None, chunk: float = 0.1,
                 keep_frames: int = 5000, robot: str = "wam", host: str = LOOPBACK):
        self.task = check_task(task)
        from ..station import get_arm

        get_arm(robot)                          # a clear error for an unknown arm
        self.robot = robot
        self.skill, self.choice, self.lam, self.port = skill, choice, lam, port
        self.host = check_host(host)
        if not (np.isfinite(realtime_rate) and realtime_rate >= 0):
            raise ValueError(f"realtime_rate must be >= 0 (0: no pacing), got {realtime_rate}")
        if port is not None and not (isinstance(port, int) and 1024 <= port <= 65535):
            raise ValueError(f"port must be an integer in 1024..65535, got {port!r}")
        self.realtime_rate, self.out, self.chunk = float(realtime_rate), out, float(chunk)
        self.log = log or (lambda line: None)
        self.sound = sound
        self.ready = threading.Event()
        self.url: str | None = None
        self.meshcat: Meshcat | None = None
        self.setup: LiveSetup | None = None
        self.simulator: Simulator | None = None
        self.stats = LiveStats()
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._frames = deque(maxlen=keep_frames)
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._episode = 1
        self._pace_from = None

    # -- for the user (any thread) ------------------------------------------------------------------
    def frames(self) -> list[LiveFrame]:
        """The recent frames the page showed, oldest first (thread-safe copy)."""
        with self._lock:
            return list(self._frames)

    def latest(self) -> LiveFrame | None:
        with self._lock:
            return self._frames[-1] if self._frames else None

    def request_stop(self) -> None:
        """Ends the session after the current chunk (Ctrl-C does this)."""
        self._stop.set()

    def start(self, **run_options) -> threading.Thread:
        """Runs :meth:`run` in a background thread; :attr:`ready` is set once the page is up."""
        def target():
            try:
                self.run(**run_options)
            except BaseException as err:        # reported by join()
                self.error = err
                self.ready.set()
            finally:
                self.release()
        self._thread = threading.Thread(target=target, name=f"hsmm_drake live {self.task}", daemon=True)
        self._thread.start()
        return self._thread

    def release(self) -> None:
        """Drops the session's Drake objects (the diagram, the simulator, the Meshcat), so that
        the Meshcat is destroyed here: Drake aborts the process when a Meshcat is destroyed in
        another thread than the one that made it. The background session does this as it ends;
        the frames and the statistics stay."""
        import gc

        self.simulator = self.setup = self.meshcat = None
        self._notes = None
        gc.collect()

    def is_running(self) -> bool:
        """Whether the background session (:meth:`start`) is still going."""
        return self._thread is not None and self._thread.is_alive()

    def wait_ready(self, timeout: float | None = None) -> str:
        """The page's URL, once the session is up (raises what the session raised)."""
        if not self.ready.wait(timeout):
            raise TimeoutError(f"the live session did not start within {timeout} s")
        if self.error is not None:
            raise self.error
        return self.url

    def join(self, timeout: float | None = None) -> LiveStats:
        """Waits for the background session; re-raises its error."""
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                raise TimeoutError(f"the live session did not end within {timeout} s")
        if self.error is not None:
            raise self.error
        return self.stats

    # -- the loop (the Meshcat thread) --------------------------------------------------------------
    def _on_frame(self, frame: LiveFrame) -> None:
        frame.episode = self._episode
        with self._lock:
            self._frames.append(frame)

    def run(self, wall_time: float | None = None, on_tick: Callable[["LiveSession"], None] | None = None,
            episodes: int | None = None) -> LiveStats:
        """Builds the page and the diagram, then simulates until Stop, :meth:`request_stop`,
        ``wall_time`` seconds, or ``episodes`` finished episodes. ``on_tick(session)`` is called
        between chunks, in this thread (it may use :attr:`meshcat`)."""
        self._open_meshcat()
        try:
            return self._reproduce(wall_time, on_tick, episodes)
        finally:
            self.ready.set()

    def _open_meshcat(self) -> Meshcat:
        params = MeshcatParams(host=self.host)
        if self.port is not None:
            params.port = self.port
        try:
            self.meshcat = Meshcat(params)
        except RuntimeError as err:
            raise ValueError(f"cannot start Meshcat{'' if self.port is None else f' on port {self.port}'}: "
                             f"{err}") from None
        return self.meshcat

    def _reproduce(self, wall_time, on_tick, episodes) -> LiveStats:
        """Builds the live diagram of :attr:`skill` on the open Meshcat and runs it (:meth:`run`)."""
        notes = None
        if self.task == "melody" and self.sound is not False:
            player = NotePlayer()
            if player.available:
                notes = player
            elif self.sound:
                self.log("no sound card here (aplay, /dev/snd): each episode's melody goes to a WAV file")
        self._notes = notes
        self.setup = build_live(self.task, self.skill, self.meshcat, self.choice, self.lam, notes,
                                robot=self.robot)
        self.setup.duration = self._episode_duration(self.setup)
        self.setup.view.add_listener(self._on_frame)
        self.simulator = Simulator(self.setup.diagram)
        self.simulator.set_target_realtime_rate(self.realtime_rate)
        self.simulator.Initialize()
        self._pace_from = None
        self.url = self.meshcat.web_url()
        self.ready.set()
        return self._loop(wall_time, on_tick, episodes)

    def _episode_duration(self, setup: LiveSetup) -> float:
        """How long (s, without the time held) an episode lasts: the task's nominal length."""
        return setup.duration

    def _loop(self, wall_time, on_tick, episodes) -> LiveStats:
        setup, sim = self.setup, self.simulator
        context = sim.get_mutable_context()
        resets_seen = setup.panel.requests(context)[0]
        started = time.perf_counter()
        while True:
            t = context.get_time()
            end = setup.duration + self._held(context)
            target = min(t + self.chunk, end) if end > t else t + self.chunk
            w0 = time.perf_counter()
            self._limit_catch_up(w0, t)
            sim.AdvanceTo(target)
            self.stats.wall += time.perf_counter() - w0
            self.stats.simulated += context.get_time() - t
            resets, stop = setup.panel.requests(context)
            if stop or self._stop.is_set():
                self._finish("stop")
                break
            ended = None
            if resets != resets_seen:
                resets_seen, ended = resets, "reset"
            elif context.get_time() >= setup.duration + self._held(context) - 1e-9:
                ended = "task end"
            if ended is not None:
                self._finish(ended)
                if episodes is not None and len(self.stats.episodes) >= episodes:
                    break
                self.reset()
            if on_tick is not None:
                on_tick(self)
            if wall_time is not None and time.perf_counter() - started >= wall_time:
                self._finish("stop")
                break
        return self.stats

    def _limit_catch_up(self, wall: float, t: float) -> None:
        """Drake paces from the last ``Initialize`` or ``ResetStatistics``: once behind, it runs
        flat out until it has caught up. A live user would see that as a fast-forward, so once
        the simulation is more than :data:`MAX_LAG` behind the wall clock the pacing starts
        afresh from now."""
        if self.realtime_rate <= 0:
            return
        if self._pace_from is None or (wall - self._pace_from[0]) * self.realtime_rate - (t - self._pace_from[1]) > MAX_LAG:
            self.simulator.ResetStatistics()
            self._pace_from = (wall, t)

    def _held(self, context) -> float:
        clock = self.setup.clock
        return float(clock.GetOutputPort("clock").Eval(clock.GetMyContextFromRoot(context))[1])

    def reset(self) -> None:
        """Restarts the task (module docstring): all state but the panel's to its default, t = 0."""
        setup, sim = self.setup, self.simulator
        context = sim.get_mutable_context()
        panel_context = setup.panel.GetMyMutableContextFromRoot(context)
        saved = [panel_context.get_discrete_state(i).get_value().copy()
                 for i in range(panel_context.num_discrete_state_groups())]
        setup.diagram.SetDefaultContext(context)
        for i, value in enumerate(saved):
            panel_context.get_mutable_discrete_state(i).SetFromVector(value)
        setup.panel.release(panel_context)
        for system in setup.diagram.GetSystems():
            if isinstance(system, VectorLogSink):
                system.FindMutableLog(context).Clear()
        context.SetTime(0.0)
        self._episode += 1
        sim.Initialize()
        self._pace_from = None

    def _finish(self, how: str) -> None:
        setup, context = self.setup, self.simulator.get_context()
        clock = setup.clock.GetOutputPort("clock").Eval(setup.clock.GetMyContextFromRoot(context))
        index, _ = setup.panel.selection(context)
        notes = {}
        if setup.task == "melody":
            from ..scenes.melody import KEY, melody_timing

            monitor = setup.monitors["buttons"]
            presses = monitor.press_events(context)
            notes["presses"] = ", ".join(f"{n.replace('button_', '')} {t:.2f} s" for t, n in presses) or "none"
            interval = melody_timing(presses, monitor.releases(context)).get(KEY)
            if interval is not None:
                notes["leave white -> reach red"] = f"{interval:.2f} s"
            if presses and self.out is not None and self._notes is None:
                from ..audio import write_melody_wav

                path = write_melody_wav(Path(self.out) / f"live_melody_episode{self._episode}.wav", presses)
                notes["wav"] = str(path)
        elif setup.task == "railway":
            derailment = setup.monitors["track"].derailment(context)
            deviation = setup.monitors["track"].max_deviation(context)[0]
            notes["train"] = ("on track" if derailment is None else
                              f"DERAILED at t {derailment[0]:.2f} s, s {derailment[1]:.3f} m")
            notes["max lateral deviation"] = f"{1000 * deviation:.0f} mm"
        else:
            x = setup.hand.GetOutputPort("position").Eval(setup.hand.GetMyContextFromRoot(context))
            notes["distance to the goal"] = f"{np.linalg.norm(x - setup.skill.goal):.1f}"
        episode = Episode(self._episode, setup.selector.labels[index], float(clock[0]), float(clock[1]),
                          float(clock[2]), how, notes)
        if clock[0] > 0 or how != "stop":
            self.stats.episodes.append(episode)
            self.log(episode.summary())
