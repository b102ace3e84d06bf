"""Benchmark of the S-shape experiment (issue targets in brackets).

    python tests/benchmarks/bench_s_shape.py [--json out.json] [--repeats 5]

- the whole experiment, 6 mechanisms x (normal, perturbed), no recording, after learning  [<= 3 s]
- the stable-systems fit on the experiment's data (K = 6, D = 2)                           [<= 0.2 s]
  (K = 11, D = 3 on 2 x 1000 samples is in bench_stable_ds.py                              [<= 1 s])
- the HsmmWeighter's cost per step inside a Drake simulation at K = 6                       [<= 30 us]:
  loop time with the weighter minus loop time with a constant C++ weights source, split
  into the filter's own advance() and the Drake overhead.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from hsmm_drake.learning.stable_ds import fit_stable_linear_systems
from hsmm_drake.scenes.s_shape import PAPER_MECHANISMS, SShapeConfig, evaluate, learn
from hsmm_drake.systems.bank import LinearSystemBank
from hsmm_drake.systems.point_plant import KinematicPointPlant
from hsmm_drake.systems.weighter import HsmmWeighter
from hsmm_drake.weighting import make_weighting


def median_time(fn, repeats):
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return float(np.median(out))


def loop_seconds(skill, weights_system, n_steps):
    builder = DiagramBuilder()
    weights = builder.AddSystem(weights_system)
    bank = builder.AddSystem(LinearSystemBank.from_systems(skill.systems, skill.dt))
    plant = builder.AddSystem(KinematicPointPlant(skill.start, skill.dt))
    if weights_system.num_input_ports():
        builder.Connect(plant.get_output_port(), weights.get_input_port())
    builder.Connect(plant.get_output_port(), bank.GetInputPort("position"))
    builder.Connect(weights.get_output_port(), bank.GetInputPort("weights"))
    builder.Connect(bank.get_output_port(), plant.get_input_port())
    sim = Simulator(builder.Build())
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo(n_steps * skill.dt)
    return time.perf_counter() - t0


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    config = SShapeConfig()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        skill = learn(config)
        evaluate(skill, config, "hsmm")                                 # warm-up (JIT, imports)
        experiment = median_time(lambda: [evaluate(skill, config, n) for n in PAPER_MECHANISMS], args.repeats)
        vel = [np.gradient(x, skill.dt, axis=0) for x in skill.demos]
        H = [skill.hsmm.predict_proba(x) for x in skill.demos]
        fits = {f: median_time(lambda f=f: fit_stable_linear_systems(skill.demos, vel, H, formulation=f),
                               args.repeats) for f in ("per_state", "blended")}
    n_steps = 5000
    rows = {}
    for name in ("hsmm", "gmm", "hmm"):
        w = make_weighting(name, skill.hsmm)
        with_weighter = np.median([loop_seconds(skill, HsmmWeighter(w, skill.dt), n_steps) for _ in range(args.repeats)])
        constant = np.median([loop_seconds(skill, ConstantVectorSource(np.full(6, 1 / 6)), n_steps)
                              for _ in range(args.repeats)])
        X = skill.demos[0]
        state = w.initial_state()
        t0 = time.perf_counter()
        for _ in range(n_steps // len(X)):
            state = w.initial_state()
            for x in X:
                state, _ = w.advance(state, x)
        own = (time.perf_counter() - t0) / (n_steps // len(X) * len(X))
        per_step = (with_weighter - constant) / n_steps
        rows[name] = {"weighter_us": per_step * 1e6, "filter_us": own * 1e6, "drake_overhead_us": (per_step - own) * 1e6,
                      "loop_us": with_weighter / n_steps * 1e6}
    ok = experiment <= 3.0 and fits["per_state"] <= 0.2 and rows["hsmm"]["weighter_us"] <= 30.0
    print(f"S-shape experiment, 12 reproductions (no recording): {experiment:.3f} s   [<= 3 s]")
    print(f"stable fit K=6 D=2 on {sum(len(x) for x in skill.demos)} samples: per_state {fits['per_state'] * 1e3:.1f} ms, "
          f"blended {fits['blended'] * 1e3:.1f} ms   [<= 200 ms]")
    print(f"\n{'weighting':9s} {'weighter us':>11s} {'filter us':>9s} {'drake us':>8s} {'loop us':>8s}   (K=6, per step)")
    for name, r in rows.items():
        print(f"{name:9s} {r['weighter_us']:11.1f} {r['filter_us']:9.1f} {r['drake_overhead_us']:8.1f} {r['loop_us']:8.1f}")
    print(f"\ntarget HsmmWeighter <= 30 us/step at K=6: {'PASS' if rows['hsmm']['weighter_us'] <= 30 else 'FAIL'}; "
          f"all: {'PASS' if ok else 'FAIL'}")
    if args.json:
        args.json.write_text(json.dumps({"experiment_s": experiment, "stable_fit_s": fits, "weighter": rows,
                                         "all_pass": bool(ok)}, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
