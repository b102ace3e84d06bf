"""The melody task (Sec. IV, Fig. 3 top): tHSMM keeps the rhythm after a hold, GMM is late.

    python diagrams/melody.py --out outputs/melody [--runs 10] [--processes 2]

Records two kinesthetic demonstrations on the simulated WAM, learns an HSMM (K = 11) and stable
linear systems, reproduces the melody with tHSMM (w1 = 0, w2 = 1) and GMM (w1 = 1, w2 = 0) with and
without a 1.1 s hold placed after the arm leaves the white button, sweeps holds in parallel, and
writes metrics.json, melody_<weighting>.wav, fig3_melody.png and melody_<weighting>.html.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat

from hsmm_drake.audio import write_melody_wav
from hsmm_drake.scenes.melody import (BUTTON_XY, MelodyConfig, learn, run_melody, sweep_jobs, sweep_worker,
                                      white_release_time)
from hsmm_drake.scenes.robot_plots import figure3
from hsmm_drake.scenes.robot_task import run_parallel

KEY = "leave_white_to_reach_red"


def stats(values):
    v = np.array([x for x in values if x is not None], dtype=float)
    return {"mean": float(v.mean()) if len(v) else None, "std": float(v.std()) if len(v) else None, "n": int(len(v))}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("outputs/melody"))
    parser.add_argument("--runs", type=int, default=10, help="holds in the sweep (each with both weightings)")
    parser.add_argument("--processes", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-html", action="store_true")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    warnings.filterwarnings("ignore", category=RuntimeWarning, module="hsmm_drake.learning")
    config = MelodyConfig(seed=args.seed)

    t0 = time.perf_counter()
    skill = learn(config)
    model_path = skill.save(args.out / "melody_model.npz")
    print(f"learned from {len(skill.demos)} demonstrations in {time.perf_counter() - t0:.1f} s: {model_path}")

    normal, held, release = {}, {}, {}
    for w in ("thsmm", "gmm"):
        t1 = time.perf_counter()
        normal[w] = run_melody(skill, config, w)
        rtf = (config.task_duration + 4.0) / (time.perf_counter() - t1)
        release[w] = white_release_time(normal[w]["timing"])
        if release[w] is None:
            raise SystemExit(f"the {w} reproduction never pressed and released the white button")
        meshcat = None if args.no_html else Meshcat()
        held[w] = run_melody(skill, config, w, release[w] + config.hold_after_white, config.hold_duration, meshcat)
        print(f"{w}: normal {normal[w]['timing'].get(KEY)} s, held {held[w]['timing'].get(KEY)} s "
              f"(leave white -> reach red; normal run at {rtf:.1f}x real time)")
        presses = [(t, n) for t, n in held[w]["timing"]["presses"]]
        write_melody_wav(args.out / f"melody_{w}.wav", presses)
        if meshcat is not None:
            (args.out / f"melody_{w}.html").write_text(meshcat.StaticHtml())

    jobs = sweep_jobs(model_path, release, args.runs, args.seed)
    t2 = time.perf_counter()
    sweep = run_parallel(sweep_worker, jobs, args.processes, label="melody")
    sweep_s = time.perf_counter() - t2

    summary = {}
    for w in ("thsmm", "gmm"):
        runs = [r["timing"] for r in sweep if r["weighting"] == w]
        summary[w] = {"normal": normal[w]["timing"].get(KEY),
                      "held": stats([t.get(KEY) for t in runs]),
                      "held_press_to_press": stats([t.get("white_to_red_press_interval") for t in runs]),
                      "order_correct": f"{sum(t['order_correct'] for t in runs)}/{len(runs)}",
                      "delay": None}
        if summary[w]["held"]["mean"] is not None and summary[w]["normal"] is not None:
            summary[w]["delay"] = summary[w]["held"]["mean"] - summary[w]["normal"]
    metrics = {
        "interval": "leave white -> reach red (s), the paper's measure; press times from the ButtonMonitor",
        "paper": {"normal": "2.5 +- 0.5 s for both", "held_1.1s": {"thsmm": "2.5 +- 0.5 s", "gmm": "4.0 +- 0.5 s"}},
        "summary": summary,
        "normal": {w: normal[w]["timing"] for w in normal},
        "held": {w: held[w]["timing"] | {"hold": held[w]["hold"]} for w in held},
        "sweep": [{k: v for k, v in r.items() if k not in ("model", "config", "summary")} for r in sweep],
        "sweep_seconds": sweep_s,
        "learning": {"duration_means_s": (skill.hsmm.duration_means_ * skill.dt).tolist(),
                     "em_stop": skill.hsmm.monitor_.stop_reason, "eps": config.eps},
    }
    (args.out / "metrics.json").write_text(json.dumps(metrics, indent=1))

    buttons = [{"point": np.array([x, y, 0.85]), "style": s, "label": n[7:]}
               for (n, (x, y)), s in zip(BUTTON_XY.items(), ("wo", "ro", "bo"))]
    def mark_presses(ax, label, r):
        for t, name in r["timing"]["presses"]:
            ax.axvline(t, color={"button_white": "0.6", "button_red": "r", "button_blue": "b"}[name], ls="--", lw=1)
    figure3(args.out / "fig3_melody.png", skill, {"tHSMM (w1=0, w2=1)": held["thsmm"], "GMM (w1=1, w2=0)": held["gmm"]},
            title="melody task: 1.1 s hold after leaving white (dashed: presses)", markers=buttons, extra=mark_presses)

    print(f"\n{'weighting':9s} {'normal':>7s} {'held mean':>9s} {'std':>5s} {'delay':>6s} {'order':>6s}   (s, sweep of {args.runs})")
    for w, s in summary.items():
        h = s["held"]
        print(f"{w:9s} {s['normal']:7.2f} {h['mean']:9.2f} {h['std']:5.2f} {s['delay']:6.2f} {s['order_correct']:>6s}")
    print(f"sweep: {len(jobs)} runs in {sweep_s:.1f} s")
    for name in ["metrics.json", "fig3_melody.png", "melody_thsmm.wav", "melody_gmm.wav", "melody_model.npz"] + \
            ([] if args.no_html else ["melody_thsmm.html", "melody_gmm.html"]):
        print(f"{name}: {args.out / name}")


if __name__ == "__main__":
    main()
