"""Real-time budget of the live sessions (a script, not collected by pytest).

    python tests/benchmarks/bench_live.py [--tasks s-shape melody railway] [--models DIR]
                                          [--repeats 3] [--browser] [--paced] [--breakdown]
                                          [--json PATH]

For each task, one episode of the live session (``hsmm-drake live``: the control panel, every
weighting's filter, the hand, the clock, the view and the station's Meshcat visualizer, all
publishing to a Meshcat page) with a scripted 1.1 s hold, **with pacing off**
(``realtime_rate=0``). Prints, per task, the real-time factor it sustains (simulated time over
the wall time of ``Simulator.AdvanceTo``; median and range of --repeats; the live loop keeps up
with real time while it is above 1) and the wall time per 2 ms control step.

--browser   a headless Chromium has the page open while it runs (the page then receives every
            message and renders on the same 2 cores)
--paced     one more episode paced at real time: the rate it achieved (1.00 when it keeps up)
--breakdown the exclusive wall time of each Python system of one episode
Without --models DIR (holding live_<task>_model.npz or <task>_model.npz) the skills are learned first.
"""

import argparse
import collections
import json
import platform
import sys
import time
import warnings
from pathlib import Path

import msgpack

from _breakdown import instrument

from hsmm_drake.live.session import LiveSession, learn_skill
from hsmm_drake.skill import Skill

HOLD_AT = {"s-shape": 2.0, "melody": 4.0, "railway": 2.0}
"""s: when the scripted hold begins (the point mid-S; the arm past the white button; in the first curve)."""
HOLD_FOR = 1.1


def _click(session, name):
    session.meshcat._InjectWebsocketMessage(msgpack.packb({"type": "button", "name": name}))


def scripted_hold(start):
    steps = [(start, "Hold"), (start + HOLD_FOR, "Hold")]

    def tick(session):
        while steps and session.simulator.get_context().get_time() >= steps[0][0]:
            _click(session, steps.pop(0)[1])
    return tick


def load_or_learn(task, models):
    if models is not None:
        for name in (f"live_{task.replace('-', '_')}_model.npz", f"{task.replace('-', '_')}_model.npz"):
            if (models / name).is_file():
                return Skill.load(models / name)
    t0 = time.perf_counter()
    skill = learn_skill(task)
    print(f"{task}: learned in {time.perf_counter() - t0:.1f} s")
    return skill


def episode(task, skill, rate=0.0, browser=False, on_tick=None):
    """One episode; returns (stats, session)."""
    session = LiveSession(task, skill, realtime_rate=rate, sound=False)
    tick = on_tick or scripted_hold(HOLD_AT[task])
    if not browser:
        return session.run(on_tick=tick, episodes=1), session
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import browser as chromium

    session.start(on_tick=tick, episodes=1)
    url = session.wait_ready(120)
    with chromium.Browser() as page:
        page.open_meshcat(url)
        session.join(600)
    return session.stats, session


def live_systems() -> dict:
    """The Python systems of a live session, for :func:`_breakdown.instrument`."""
    from hsmm_drake.live.controls import ControlPanel
    from hsmm_drake.live.systems import LiveHand, LivePoint, SwitchableWeighter, TaskClock
    from hsmm_drake.live.view import LiveView
    from hsmm_drake.systems.bank import LinearSystemBank
    from hsmm_drake.systems.button_monitor import ButtonMonitor
    from hsmm_drake.systems.controller import CartesianCompliantController
    from hsmm_drake.systems.track_monitor import TrackMonitor

    return {"controller": CartesianCompliantController, "weighter (all filters)": SwitchableWeighter,
            "bank": LinearSystemBank, "hand": LiveHand, "point": LivePoint, "controls (Meshcat reads)": ControlPanel,
            "clock": TaskClock, "view (Meshcat writes)": LiveView, "button monitor": ButtonMonitor,
            "track monitor": TrackMonitor}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=["s-shape", "melody", "railway"])
    parser.add_argument("--models", type=Path, default=None)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--browser", action="store_true")
    parser.add_argument("--paced", action="store_true")
    parser.add_argument("--breakdown", action="store_true")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore", category=RuntimeWarning, module="hsmm_drake.learning")
    rows = collections.OrderedDict()
    for task in args.tasks:
        skill = load_or_learn(task, args.models)
        episode(task, skill, on_tick=lambda s: s.request_stop())          # warm up (numba, imports)
        runs = []
        for _ in range(args.repeats):
            stats, session = episode(task, skill, browser=args.browser)
            runs.append({"simulated_s": stats.simulated, "wall_s": stats.wall, "rtf": stats.real_time_factor})
        runs.sort(key=lambda r: r["rtf"])
        median = runs[(len(runs) - 1) // 2]
        row = {"weighting": stats.episodes[-1].label, "runs": runs, "rtf": median["rtf"],
               "rtf_min": runs[0]["rtf"], "rtf_max": runs[-1]["rtf"], "simulated_s": median["simulated_s"],
               "us_per_2ms_step": 1e6 * median["wall_s"] / (median["simulated_s"] / 0.002),
               "browser": args.browser}
        if args.paced:
            stats, _ = episode(task, skill, rate=1.0, browser=args.browser)
            row["paced_rate"] = stats.real_time_factor
        if args.breakdown:
            with instrument(live_systems()) as breakdown:
                stats, _ = episode(task, skill)
            row["breakdown"] = breakdown.report(stats.wall, round(stats.simulated / 0.002))
        rows[task] = row

    print(f"\nlive sessions, pacing off{' (a headless Chromium on the page)' if args.browser else ''}; "
          f"one episode with a {HOLD_FOR} s hold, median of {args.repeats}:")
    print(f"{'task':9s} {'weighting':10s} {'simulated':>9s} {'real-time factor':>22s} {'us/2ms':>7s}"
          + (f" {'paced':>6s}" if args.paced else ""))
    for task, r in rows.items():
        print(f"{task:9s} {r['weighting']:10s} {r['simulated_s']:8.1f}s {r['rtf']:8.2f}x ({r['rtf_min']:.2f}-"
              f"{r['rtf_max']:.2f}x) {r['us_per_2ms_step']:7.0f}" + (f" {r['paced_rate']:6.2f}" if args.paced else ""))
    for task, r in rows.items():
        if "breakdown" in r:
            print(f"  {task}: exclusive wall time per system")
            for label, b in r["breakdown"].items():
                print(f"    {label:32s} {b['s']:6.2f} s {100 * b['share']:5.1f} %  {b['us_per_step']:6.0f} us/step")
    if args.json is not None:
        args.json.write_text(json.dumps({"machine": platform.platform(), "processor": platform.processor(),
                                         "tasks": rows}, indent=1))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
