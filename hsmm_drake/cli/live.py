"""``hsmm-drake live``: hold the robot yourself, in a browser, in real time.

Learns the task's skill (or loads ``--model``), starts Drake's Meshcat, prints its URL and
simulates the task paced at real time until Ctrl-C or the page's Stop button; the task starts
again when it ends or on Reset. The page's controls (open "Controls" at its top right)::

  Hold (key H)        grab the hand where it is; click again to let go
  Push (key P)        push with the force and direction of the sliders (up to 30 N); click again to stop
  weighting: X        drive with X from now on (TIME, GMM, HMM, tHMM, HSMM, tHSMM, the knob);
                      every filter runs all the time, so the new one is already up to date
  time-space knob     lam in [0, 1] (0: space, as GMM; 1: time, as tHSMM); moving it selects the knob
  Reset (key R), Stop

Teach mode (``--teach``, the robot tasks): the controller is off and a hand you move from the page
(arrow keys, PageUp/PageDown, sliders, a gamepad) guides the arm; Record / Stop record save each
demonstration as CSV in --out, Learn fits the skill while the arm stays yours, then the arm
reproduces it and the controls above act on it; Save writes the model file.

The S-shape's point is kinematic: Hold freezes it (the experiment's hold), Push moves it.
Try: ``hsmm-drake live --task melody``, hold the arm for a second after it leaves the white button
with tHSMM, then select GMM and do it again: tHSMM plays red on time, GMM late.
"""

from __future__ import annotations

import time
from pathlib import Path

from ..progress import say
from ._common import (TASK_DIMS, WEIGHTING_HELP, Command, add_common, add_robot, check_common, check_model_file,
                      check_model_robot, check_real, setup_logging, weighting_argument)


def add_arguments(parser) -> None:
    from ..live.session import DEFAULT_WEIGHTING, TASKS

    add_common(parser, out="outputs/live")
    parser.add_argument("--task", choices=TASKS, default="melody", help="the task (default: melody)")
    add_robot(parser)
    parser.add_argument("--port", type=int, default=None,
                        help="Meshcat's port (default: the first free one from 7000)")
    parser.add_argument("--host", default=None, metavar="HOST",
                        help="the interface the page listens on (default: 127.0.0.1, this machine only). "
                             "0.0.0.0 or '*' exposes it to the network: anyone who reaches it can push, "
                             "hold, switch and stop the robot")
    choice = parser.add_mutually_exclusive_group()
    choice.add_argument("--weighting", "-w", type=weighting_argument, default=None, metavar="W",
                        help=f"the weighting to start with: {WEIGHTING_HELP} (default: the task's own, "
                             + "; ".join(f"{w} for the {t}" for t, w in DEFAULT_WEIGHTING.items()) + ")")
    choice.add_argument("--time", type=float, default=None, metavar="LAM",
                        help="start with the time-space knob at LAM in [0, 1]")
    parser.add_argument("--model", type=Path, default=None,
                        help="a saved model file of the task (default: learn it now and save it in --out)")
    parser.add_argument("--teach", action="store_true",
                        help="teach the skill yourself first (robot tasks): guide the arm from the page, Record / "
                             "Stop record two or more demonstrations (saved as CSV in --out), Learn, then perturb "
                             "the reproduction as usual; Save writes the model file")
    parser.add_argument("--realtime-rate", type=float, default=1.0,
                        help="pacing: 1 is real time (default), 0 as fast as the machine goes")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="quit after S seconds (default: run until Ctrl-C or Stop)")
    parser.add_argument("--sound", choices=("auto", "on", "off"), default="auto",
                        help="play the melody's notes: auto (where there is a sound card; otherwise each "
                             "episode's melody is written to a WAV file in --out), on, off")


def check(args) -> None:
    from ..live.session import check_host

    check_common(args)
    if args.time is not None and not 0.0 <= args.time <= 1.0:
        raise ValueError(f"--time must lie in [0, 1], got {args.time}")
    if args.port is not None and not 1024 <= args.port <= 65535:
        raise ValueError(f"--port must be in 1024..65535, got {args.port}")
    check_real("--duration", args.duration, low=0.0, low_open=True)
    check_real("--realtime-rate", args.realtime_rate, low=0.0)
    if args.host is not None:
        try:
            check_host(args.host)
        except ValueError:
            raise ValueError(f"--host must be a host name or an IP address such as 127.0.0.1 or 0.0.0.0, "
                             f"got {args.host!r}") from None
    if args.teach and args.model is not None:
        raise ValueError("give --teach or --model, not both")
    if args.teach and args.task == "s-shape":
        raise ValueError("teach mode is for the robot tasks (--task melody or railway)")
    if args.model is not None:
        check_model_file("--model", args.model, args.task, TASK_DIMS[args.task])


def run(args) -> int:
    from ..live.session import LiveSession, is_loopback, learn_skill
    from ..recording import LOOPBACK
    from ..skill import Skill

    setup_logging(args.verbose)
    args.out.mkdir(parents=True, exist_ok=True)
    sound = {"auto": None, "on": True, "off": False}[args.sound]
    if args.teach:
        return _teach(args, sound)
    if args.model is not None:
        skill = Skill.load(args.model)
        if args.task != "s-shape":
            check_model_robot(args.model, args.robot)
        say(f"loaded {args.model}: K = {skill.n_states} states")
    else:
        t0 = time.perf_counter()
        skill = learn_skill(args.task, progress=True, seed=args.seed, robot=args.robot)
        arm = "" if args.robot == "wam" or args.task == "s-shape" else f"_{Path(args.robot).stem}"
        path = skill.save(args.out / f"live_{args.task.replace('-', '_')}{arm}_model.npz",
                          {"task": args.task, "robot": args.robot})
        say(f"learned K = {skill.n_states} states in {time.perf_counter() - t0:.1f} s; saved {path} "
            f"(next time: --model {path})")
    host = LOOPBACK if args.host is None else args.host
    if not is_loopback(host):
        say(f"warning: the page listens on {host!r}, not only on this machine: anyone who can reach this "
            "machine can open it and push, hold, switch or stop the robot")
    session = LiveSession(args.task, skill, choice=args.weighting, lam=args.time, port=args.port, host=host,
                          realtime_rate=args.realtime_rate, out=args.out, log=say, sound=sound, robot=args.robot)
    return _serve(session, args.duration, "Ctrl-C or Stop to quit")


def _teach(args, sound) -> int:
    from ..live.teach import TeachSession

    session = TeachSession(args.task, robot=args.robot, out=args.out, choice=args.weighting, lam=args.time,
                           port=args.port, realtime_rate=args.realtime_rate, log=say, sound=sound)
    return _serve(session, args.duration, "guide the arm with the arrow keys, PageUp/PageDown and the hand "
                                          "sliders; Record (C) / Stop record (X) twice or more, then Learn (L)")


def _serve(session, duration, what: str) -> int:
    """Start the session, say where its page is, run until it stops (or Ctrl-C), report."""
    session.start(wall_time=duration)
    try:
        url = session.wait_ready(timeout=600)
        say(f"open {url} in a browser (Controls at its top right): {what}")
        while session.is_running():
            time.sleep(0.2)
    except KeyboardInterrupt:
        say("stopping")
        session.request_stop()
    return _report(session)


def _report(session) -> int:
    stats = session.join(timeout=30)
    say(f"simulated {stats.simulated:.1f} s in {stats.wall:.1f} s (real-time factor {stats.real_time_factor:.2f}), "
        f"{len(stats.episodes)} episodes")
    return 0


COMMAND = Command("live", "a live Meshcat session: hold, push and switch the weighting in the browser, in real time",
                  add_arguments, run, description=__doc__, check=check)
