"""The melody task (Sec. IV, Fig. 3 top): the WAM presses three big buttons in sequence.

Time matters here: after a person holds the arm, the tHSMM weighting (w1 = 0, w2 = 1) catches
up with the melody by taking a shortcut; the GMM weighting (w1 = 1, w2 = 0) plays it late.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import AddDirectives, ModelDirective

from ..systems.button_monitor import ButtonMonitor
from ..systems.teacher import KinestheticTeacher, TeacherPath
from ..skill import Skill
from .robot_task import WEIGHTINGS, hold, learn_skill, reproduce
from .wam import WamScenario

BUTTONS = ("button_white", "button_red", "button_blue")       # the melody's order
BUTTON_XY = {"button_white": (0.10, -0.25), "button_red": (0.10, 0.0), "button_blue": (0.10, 0.25)}
MELODY_DIRECTIVES = "package://hsmm_drake/scenes/melody_buttons.dmd.yaml"


@dataclasses.dataclass
class MelodyConfig:
    """The task and its learning; positions in m (world), times in s."""
    n_demos: int = 2                 # as in the paper
    n_states: int = 11               # as in the paper
    downsample: int = 10             # learn at 20 ms from the 2 ms control-rate recording
    reg: float = 1e-4                # m^2 added to the output covariances (1 cm spread at least)
    eps: float = 3.0                 # contraction margin of the linear systems (1/s); see learn()
    up_height: float = 0.87          # pusher ball centre above a button (cap top + 4 cm)
    press_height: float = 0.76       # the teacher's hand pushes towards this height (the cap stops it)
    side: float = 0.04               # each press comes in from the left and leaves to the right
    slide: float = 0.02              # the ball slides this far each way across the cap while pressing
    first_time: float = 2.0          # from the start pose to the first button
    press_time: float = 0.5          # down onto the cap, across it, and up again
    move_time: float = 2.2           # from one button to the next
    position_noise: float = 0.004
    timing_noise: float = 0.04
    hold_after_white: float = 0.3    # the hold begins this long after the arm leaves white
    hold_duration: float = 1.1
    seed: int = 0

    @property
    def task_duration(self) -> float:
        return self.first_time + 3 * 3 * self.press_time + 2 * self.move_time + 1.0


def melody_scenario(perturbations=()) -> WamScenario:
    return WamScenario(directives=[ModelDirective(add_directives=AddDirectives(file=MELODY_DIRECTIVES))],
                       perturbations=list(perturbations))


def teacher_path(config: MelodyConfig) -> TeacherPath:
    points, times, t = [], [], 0.0
    for k, name in enumerate(BUTTONS):
        x, y = BUTTON_XY[name]
        for p, dt in (((x, y - config.side, config.up_height), config.first_time if k == 0 else config.move_time),
                      ((x, y - config.slide, config.press_height), config.press_time),
                      ((x, y + config.slide, config.press_height), config.press_time),
                      ((x, y + config.side, config.up_height), config.press_time)):
            t += dt
            points.append(list(p))
            times.append(t)
    return TeacherPath(via_points=points, times=times, position_noise=config.position_noise,
                       timing_noise=config.timing_noise, rest=0.5)


def add_button_monitor(builder, plant):
    monitor = builder.AddNamedSystem("buttons", ButtonMonitor(plant))
    builder.Connect(plant.get_state_output_port(), monitor.get_input_port())
    return {"buttons": monitor}


def record_demonstrations(config: MelodyConfig):
    """Kinesthetic demonstrations of the melody: (list of (N_m, 3) arrays, control period)."""
    return KinestheticTeacher(teacher_path(config), seed=config.seed).record(melody_scenario(), config.n_demos)


def learn(config: MelodyConfig, raw_demos=None, control_period=None) -> Skill:
    """HSMM (K = 11) and stable systems that contract at >= eps towards their segments' ends.

    With the default eps = 3/s (time constant 1/3 s) a time-driven weighting that has moved on
    during a hold pulls the arm to the current via point fast enough to catch up, as the paper's
    robot did; with eps = 1e-3 and free attractors the arm reached red 1.1 s late under tHSMM
    as well (measured; see the closing note of the melody issue).
    """
    if raw_demos is None:
        raw_demos, control_period = record_demonstrations(config)
    skill = learn_skill(raw_demos, control_period, config.n_states, config.downsample, reg=config.reg,
                        eps=config.eps)
    skill.raw_demos = raw_demos
    return skill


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
            out["leave_white_to_reach_red"] = float(first["button_red"] - leave_white)
    if "button_red" in first and "button_blue" in first:
        out["red_to_blue_press_interval"] = float(first["button_blue"] - first["button_red"])
    return out


def run_melody(skill: Skill, config: MelodyConfig, weighting: str, hold_start=None, hold_duration=None,
               meshcat=None) -> dict:
    """One reproduction on the WAM; returns the logs and the melody's timing."""
    w1, w2 = WEIGHTINGS[weighting]
    perturbations = [] if hold_start is None else [hold(hold_start, hold_duration)]
    built, simulator = reproduce(skill, melody_scenario(perturbations), w1, w2, config.task_duration + 4.0,
                                 add_monitors=add_button_monitor, meshcat=meshcat)
    context = simulator.get_context()
    monitor = built.monitors["buttons"]
    log = built.position_log.FindLog(context)
    weights = built.weights_log.FindLog(context)
    timing = melody_timing(monitor.press_events(context), monitor.releases(context))
    return {"weighting": weighting, "hold": None if hold_start is None else [hold_start, hold_duration],
            "times": log.sample_times(), "positions": log.data().T, "weight_times": weights.sample_times(),
            "weights": weights.data().T, "timing": timing, "meshcat": meshcat}


def sweep_worker(job: dict) -> dict:
    """A sweep run in a worker process: loads the model file, runs, returns plain data."""
    skill = Skill.load(job["model"])
    config = MelodyConfig(**job.get("config", {}))
    result = run_melody(skill, config, job["weighting"], job["hold_start"], job["hold_duration"])
    timing = result["timing"]
    interval = timing.get("leave_white_to_reach_red")
    summary = (f"{job['weighting']:5s} hold {job['hold_start']:.2f}+{job['hold_duration']:.2f} s: "
               f"leave white -> reach red {interval if interval is None else round(interval, 2)} s, "
               f"order {'ok' if timing['order_correct'] else 'WRONG'}")
    return {**job, "timing": timing, "summary": summary}


def sweep_jobs(model_path: Path, white_release: dict, n_runs: int, seed: int, config_overrides=None) -> list:
    """Holds that begin 0.1-0.6 s after the arm leaves white and last 1.0-1.2 s, for each weighting."""
    rng = np.random.default_rng(seed)
    jobs = []
    for run in range(n_runs):
        offset, duration = float(rng.uniform(0.1, 0.6)), float(rng.uniform(1.0, 1.2))
        for weighting in ("thsmm", "gmm"):
            jobs.append({"model": str(model_path), "weighting": weighting, "run": run,
                         "hold_start": white_release[weighting] + offset, "hold_duration": duration,
                         "hold_offset": offset, "config": config_overrides or {}})
    return jobs


def white_release_time(timing: dict) -> float | None:
    return next((t for t, n in timing["releases"] if n == "button_white"), None)
