"""The melody task (Sec. IV, Fig. 3 top): the WAM presses three big buttons in sequence.

Time matters here: after a person holds the arm, the tHSMM weighting (w1 = 0, w2 = 1) catches
up with the melody by taking a shortcut; the GMM weighting (w1 = 1, w2 = 0) plays it late.
:class:`MelodyTask` supplies the scenario, the teacher's path, the button monitor and the
:class:`MelodyResult`; :mod:`hsmm_drake.scenes.robot_task` does the rest.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np
from pydrake.multibody.parsing import AddDirectives, ModelDirective

from ..systems.button_monitor import ButtonMonitor
from ..systems.teacher import TeacherHold, TeacherPath
from .robot_task import HoldJob, RobotTask, RunResult, TaskConfig
from .station import WamScenario

BUTTONS = ("button_white", "button_red", "button_blue")       # the melody's order
BUTTON_XY = {"button_white": (0.10, -0.25), "button_red": (0.10, 0.0), "button_blue": (0.10, 0.25)}
BUTTON_TOP = 0.83
"""Height (m, world) of the caps' tops."""
MELODY_DIRECTIVES = "package://hsmm_drake/scenes/melody_buttons.dmd.yaml"
KEY = "leave_white_to_reach_red"
"""The paper's measure: from the arm leaving white to reaching red (s)."""


@dataclasses.dataclass
class MelodyConfig(TaskConfig):
    """The task and its learning; positions in m (world), times in s."""
    n_states: int = 11               # as in the paper
    eps: float = 3.0                 # contraction margin of the linear systems (1/s); see MelodyTask
    attractors: str = "segment_ends"
    up_height: float = 0.87          # pusher ball centre above a button (cap top + 4 cm)
    press_height: float = 0.76       # the teacher's hand pushes towards this height (the cap stops it)
    side: float = 0.04               # each press comes in from the left and leaves to the right
    slide: float = 0.02              # the ball slides this far each way across the cap while pressing
    first_time: float = 2.0          # from the start pose to the first button
    press_time: float = 0.5          # down onto the cap, across it, and up again
    move_time: float = 2.2           # from one button to the next
    position_noise: float = 0.004    # m, per via point, between demonstrations
    timing_noise: float = 0.04       # relative, per segment, between demonstrations
    hold_after_white: float = 0.3    # the default hold begins this long after the arm leaves white
    start_height: float = 0.15       # an arm other than the WAM starts this far above the first via point

    @property
    def task_duration(self) -> float:
        return self.first_time + 3 * 3 * self.press_time + 2 * self.move_time + 1.0


@dataclasses.dataclass
class MelodyResult(RunResult):
    """A melody reproduction: the button events and the intervals the paper reports."""

    timing: dict = dataclasses.field(default_factory=dict)
    """:func:`melody_timing`: presses and releases [(t, name)], order_correct and the intervals."""

    @property
    def presses(self) -> list[tuple[float, str]]:
        return [(float(t), n) for t, n in self.timing.get("presses", [])]

    @property
    def white_release(self) -> float | None:
        return next((t for t, n in self.timing.get("releases", []) if n == "button_white"), None)

    def metrics(self) -> dict:
        return super().metrics() | {"timing": self.timing}

    def summary(self) -> str:
        interval = self.timing.get(KEY)
        order = "in order" if self.timing.get("order_correct") else "WRONG ORDER"
        leave = "white never left" if interval is None else f"leave white -> reach red {interval:.2f} s"
        return f"{super().summary()}: {leave}, {order}"


def melody_timing(presses, releases) -> dict:
    """Press order and the intervals the paper reports (s)."""
    order = [name for _, name in presses]
    first = {}
    for t, name in presses:
        first.setdefault(name, t)
    leave_white = next((t for t, n in releases if n == "button_white"), None)
    out = {"presses": [[float(t), n] for t, n in presses], "releases": [[float(t), n] for t, n in releases],
           "order_correct": order == list(BUTTONS)}
    if "button_white" in first and "button_red" in first:
        out["white_to_red_press_interval"] = float(first["button_red"] - first["button_white"])
        if leave_white is not None:
            out[KEY] = float(first["button_red"] - leave_white)
    if "button_red" in first and "button_blue" in first:
        out["red_to_blue_press_interval"] = float(first["button_blue"] - first["button_red"])
    return out


class MelodyTask(RobotTask):
    """The melody: HSMM (K = 11) and stable systems that contract at >= eps towards their
    segments' ends.

    With the default eps = 3/s (time constant 1/3 s) a time-driven weighting that has moved on
    during a hold pulls the arm to the current via point fast enough to catch up, as the paper's
    robot did; with eps = 1e-3 and free attractors the arm reached red 1.1 s late under tHSMM
    as well (measured; see the closing note of the melody issue).
    """

    name: ClassVar[str] = "melody"
    config_type: ClassVar[type] = MelodyConfig
    weightings: ClassVar[tuple[str, ...]] = ("thsmm", "gmm")
    recording_note: ClassVar[str] = "the buttons, left to right: white, red, blue (the melody's order)"

    def scenario(self, perturbations=()) -> WamScenario:
        """The arm on its table behind the three buttons; the camera looks along the row of
        buttons from the front, so the three stand apart. The WAM stands on its mount in its
        ready pose; any other arm stands where it reaches every via point of the teacher's path
        (:func:`~hsmm_drake.station.place_arm`) and starts with the tip ``start_height`` above
        the first (:func:`~hsmm_drake.station.start_posture`)."""
        arm = {}
        if self.config.robot != "wam":
            from ..station import place_arm, start_posture

            points = np.asarray(self.teacher_path().via_points, float)
            mount = place_arm(self.config.robot, points)
            start = points[0] + [0.0, 0.0, self.config.start_height]
            arm = dict(robot=self.config.robot, arm_mount=mount,
                       initial_positions=start_posture(self.config.robot, mount, start))
        return WamScenario(directives=[ModelDirective(add_directives=AddDirectives(file=MELODY_DIRECTIVES))],
                           perturbations=list(perturbations),
                           camera_position=[1.0, -0.42, 1.32], camera_target=[0.0, 0.0, 0.88], **arm)

    def teacher_path(self) -> TeacherPath:
        c = self.config
        points, times, t = [], [], 0.0
        for k, name in enumerate(BUTTONS):
            x, y = BUTTON_XY[name]
            for p, dt in (((x, y - c.side, c.up_height), c.first_time if k == 0 else c.move_time),
                          ((x, y - c.slide, c.press_height), c.press_time),
                          ((x, y + c.slide, c.press_height), c.press_time),
                          ((x, y + c.side, c.up_height), c.press_time)):
                t += dt
                points.append(list(p))
                times.append(t)
        return TeacherPath(via_points=points, times=times, position_noise=c.position_noise,
                           timing_noise=c.timing_noise, rest=0.5)

    @property
    def run_duration(self) -> float:
        return self.config.task_duration + 4.0

    def teacher_hold(self) -> TeacherHold:
        """The teacher's hand held the default hold's while after leaving white; the melody's
        teacher then catches up with the rhythm (the skip the paper wants of its robot)."""
        c = self.config
        leave_white = c.first_time + 3 * c.press_time
        return TeacherHold(start=leave_white + c.hold_after_white, duration=c.hold_duration, recover="catch_up")

    def add_monitors(self, builder, station) -> dict:
        from .station import plant_of

        monitor = builder.AddNamedSystem("buttons", ButtonMonitor(plant_of(station)))
        builder.Connect(station.GetOutputPort("plant_state"), monitor.get_input_port())
        return {"buttons": monitor}

    def make_result(self, common, run, context) -> MelodyResult:
        monitor = run.monitors["buttons"]
        return MelodyResult(**common, timing=melody_timing(monitor.press_events(context),
                                                           monitor.releases(context)))

    def default_hold(self, normal: MelodyResult) -> tuple[float, float]:
        release = normal.white_release
        if release is None:
            raise ValueError(f"the {normal.label} reproduction never pressed and released the white button")
        return release + self.config.hold_after_white, self.config.hold_duration

    def hold_jobs(self, normal: dict, n_runs: int, seed: int) -> list[HoldJob]:
        """Holds that begin 0.1-0.6 s after the arm leaves white and last 1.0-1.2 s, the same
        for each weighting."""
        rng = np.random.default_rng(seed)
        release = {}
        for w, result in normal.items():
            release[w] = result.white_release
            if release[w] is None:
                raise ValueError(f"the normal {w} run never released the white button")
        jobs = []
        for i in range(n_runs):
            offset, duration = float(rng.uniform(0.1, 0.6)), float(rng.uniform(1.0, 1.2))
            for w in normal:
                jobs.append(HoldJob(w, release[w] + offset, duration, i, {"hold_offset": offset}))
        return jobs
