"""One reproduction of a robot task (melody, railway) with any weighting and perturbation schedule.

Builds its own diagram from the task's scene functions (nothing Drake crosses a process) and
returns plain data: the hand's positions at the skill's sample period and the task's outcome.
The weighter runs the filter once per sample of the learned skill and holds its weights in
between (``HsmmWeighter(..., sampled=True)``), as the robot experiments do.
"""

from __future__ import annotations

import numpy as np

from .results import MelodyOutcome, RailwayOutcome


def _weighter(skill, mechanism: str, options: dict):
    from ..systems.weighter import HsmmWeighter

    return HsmmWeighter(skill.weighting(mechanism, **options), skill.dt, sampled=True)


def task_config(task: str, options: dict):
    if task == "melody":
        from ..scenes.melody import MelodyConfig
        return MelodyConfig(**options)
    from ..scenes.railway_task import RailwayConfig
    return RailwayConfig(**options)


def movement_duration(task: str, config) -> float:
    """The demonstrated task's nominal duration (s): what an onset in "fraction" is a fraction of."""
    return float(config.task_duration)


def run_duration(task: str, config) -> float:
    """How long a reproduction is simulated: the tasks' own choices (diagrams/melody.py, railway.py)."""
    return float(config.task_duration + 4.0) if task == "melody" else float(config.run_duration)


def run_robot(task: str, config, skill, mechanism: str, options: dict, perturbations: list) -> dict:
    """Simulate once; returns {"X": (N, 3) hand positions every skill.dt from t = 0, "outcome":
    MelodyOutcome or RailwayOutcome}."""
    from ..systems.bank import LinearSystemBank
    from ..scenes.wam import build_wam_diagram

    # a weighting with options drives the shared systems, a named one its own (Skill.systems_for)
    bank = LinearSystemBank.from_systems(skill.systems if options else skill.systems_for(mechanism), skill.dt)
    weighter = _weighter(skill, mechanism, options)
    if task == "melody":
        from ..scenes.melody import add_button_monitor, melody_scenario, melody_timing

        built = build_wam_diagram(melody_scenario(perturbations), weighter=weighter, bank=bank,
                                  add_monitors=add_button_monitor)
        simulator = built.simulate(run_duration(task, config))
        context = simulator.get_context()
        monitor = built.monitors["buttons"]
        presses = monitor.press_events(context)
        timing = melody_timing(presses, monitor.releases(context))
        outcome = MelodyOutcome(order_correct=bool(timing["order_correct"]), n_presses=len(presses),
                                leave_white_to_reach_red=timing.get("leave_white_to_reach_red", np.nan),
                                white_to_red_press_interval=timing.get("white_to_red_press_interval", np.nan),
                                red_to_blue_press_interval=timing.get("red_to_blue_press_interval", np.nan))
    else:
        from ..scenes.railway_task import RailwayRig, railway_scenario, track_result

        scenario = railway_scenario(perturbations)
        rig = RailwayRig(config, scenario.control_period)
        built = build_wam_diagram(scenario, weighter=weighter, bank=bank, **rig.hooks())
        simulator = built.simulate(run_duration(task, config))
        context = simulator.get_context()
        monitor = built.monitors["track"]
        train = built.monitors["train_log"].FindLog(context)
        s_log = train.data()[0]
        arrived = np.flatnonzero(s_log >= monitor.track.length - 0.01)
        track = track_result(monitor, context, float(s_log[-1]),
                             float(train.sample_times()[arrived[0]]) if len(arrived) else None)
        outcome = RailwayOutcome(derailed=bool(track["derailed"]),
                                 derailment_time=_nan(track["derailment_time"]),
                                 derailment_s=_nan(track["derailment_s"]),
                                 max_lateral_load=track["max_lateral_load"], lateral_limit=track["lateral_limit"],
                                 max_lateral_deviation=track["max_lateral_deviation"],
                                 completed=bool(track["completed"]), train_arrival_time=_nan(track["arrival_time"]))
    log = built.position_log.FindLog(simulator.get_context())
    return {"X": sample(log.sample_times(), log.data().T, skill.dt), "outcome": outcome}


def sample(times: np.ndarray, X: np.ndarray, dt: float) -> np.ndarray:
    """X at t = 0, dt, 2 dt, ... (the nearest logged sample; the log runs at the control period)."""
    n = int(np.floor(times[-1] / dt + 1e-9)) + 1
    index = np.searchsorted(times, np.arange(n) * dt - 1e-9)
    return X[np.minimum(index, len(X) - 1)].copy()


def _nan(v):
    return np.nan if v is None else float(v)
