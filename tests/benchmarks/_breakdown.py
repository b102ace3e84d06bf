"""Where the time of one WAM reproduction goes: exclusive wall time per Python system.

:func:`instrument` wraps every method defined on the project's Drake systems (controller,
weighter, bank, perturbation, button monitor, track monitor, teacher hand) with a timer
that keeps a stack, so a callback that pulls an upstream output (the bank evaluating the
weighter's weights, say) is charged only its own time. Whatever :meth:`Breakdown.report` does
not attribute to a Python system is Drake's C++: the plant's discrete step (SAP contact solve,
geometry queries), the framework's event dispatch and caching, the loggers, and the pybind
crossings into and out of the Python callbacks. The timers themselves cost about 1 us per call.

Used by bench_melody.py and bench_railway.py (``--breakdown``).
"""

from __future__ import annotations

import collections
import contextlib
import functools
import time


def _systems():
    from hsmm_drake.systems.bank import LinearSystemBank
    from hsmm_drake.systems.button_monitor import ButtonMonitor
    from hsmm_drake.systems.controller import CartesianCompliantController
    from hsmm_drake.systems.perturbation import PerturbationForceSource
    from hsmm_drake.systems.teacher import GuidingHand
    from hsmm_drake.systems.track_monitor import TrackMonitor
    from hsmm_drake.systems.weighter import HsmmWeighter

    return {"controller": CartesianCompliantController, "weighter (HSMM filter)": HsmmWeighter,
            "bank": LinearSystemBank, "perturbation": PerturbationForceSource,
            "button monitor": ButtonMonitor, "track monitor": TrackMonitor,
            "teacher hand": GuidingHand}


class Breakdown:
    def __init__(self):
        self.exclusive = collections.defaultdict(float)
        self.calls = collections.defaultdict(int)
        self._stack = []

    def wrap(self, label, function):
        stack, exclusive, calls = self._stack, self.exclusive, self.calls

        @functools.wraps(function)
        def timed(*args, **kwargs):
            start = time.perf_counter()
            stack.append(0.0)
            try:
                return function(*args, **kwargs)
            finally:
                children = stack.pop()
                elapsed = time.perf_counter() - start
                exclusive[label] += elapsed - children
                calls[label] += 1
                if stack:
                    stack[-1] += elapsed
        return timed

    def report(self, wall: float, steps: int) -> dict:
        """{system: {"s", "share", "us_per_step", "calls"}} plus "Drake C++ and framework"."""
        rows = {}
        python = 0.0
        for label, seconds in sorted(self.exclusive.items(), key=lambda kv: -kv[1]):
            python += seconds
            rows[label] = {"s": seconds, "share": seconds / wall, "us_per_step": 1e6 * seconds / steps,
                           "calls": self.calls[label]}
        rest = wall - python
        rows["Drake C++ and framework (rest)"] = {"s": rest, "share": rest / wall,
                                                  "us_per_step": 1e6 * rest / steps, "calls": None}
        return rows


@contextlib.contextmanager
def instrument(classes: dict | None = None):
    """Within the block, systems built from the project's classes (or ``classes``: label ->
    class) are timed; yields the :class:`Breakdown`. Build the diagram inside the block
    (callbacks bind at declaration)."""
    breakdown = Breakdown()
    saved = []
    for label, cls in (_systems() if classes is None else classes).items():
        for name, value in list(vars(cls).items()):
            if callable(value) and not isinstance(value, (staticmethod, classmethod, type)) \
                    and not name.startswith("__"):
                saved.append((cls, name, value))
                setattr(cls, name, breakdown.wrap(label, value))
    try:
        yield breakdown
    finally:
        for cls, name, value in saved:
            setattr(cls, name, value)


def print_breakdown(rows: dict, wall: float, simulated: float) -> None:
    print(f"  breakdown of one reproduction ({simulated:.1f} s simulated in {wall:.2f} s, instrumented):")
    for label, r in rows.items():
        print(f"    {label:32s} {r['s']:6.2f} s {100 * r['share']:5.1f} %  {r['us_per_step']:6.0f} us/step")


def time_reproduction(build, duration: float) -> tuple[dict, object, object]:
    """Build a WAM diagram with ``build()``, simulate ``duration`` s; returns (times, built, simulator)."""
    t0 = time.perf_counter()
    built = build()
    t1 = time.perf_counter()
    simulator = built.simulate(duration)
    t2 = time.perf_counter()
    return ({"simulated_s": duration, "build_s": t1 - t0, "simulate_s": t2 - t1,
             "rtf": duration / (t2 - t1), "rtf_end_to_end": duration / (t2 - t0)}, built, simulator)


def report_reproductions(timings: list[dict]) -> dict:
    """Prints the median real-time factor of the timed reproductions (and their range); returns
    the median one."""
    ranked = sorted(timings, key=lambda r: r["rtf"])
    median = ranked[(len(ranked) - 1) // 2]
    print(f"one reproduction (median of {len(ranked)}): {median['simulated_s']:.1f} s simulated in "
          f"{median['simulate_s']:.2f} s: {median['rtf']:.1f}x real time (target >= 10; range "
          f"{ranked[0]['rtf']:.1f}-{ranked[-1]['rtf']:.1f}x); with the build {median['rtf_end_to_end']:.1f}x")
    return median
