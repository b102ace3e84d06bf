"""The model railway task (Sec. IV, Fig. 3 bottom): GMM keeps the train on its track after a
hold, tHSMM takes a shortcut and derails it.

    python diagrams/railway.py --out outputs/railway [--runs 10] [--processes 2] [--no-html]

Records two kinesthetic demonstrations on the simulated WAM with the train in the hand (a
compliant grasp of the pusher tip on the train's coupling), learns an HSMM (K = 8) and stable
linear systems, reproduces the task with GMM (w1 = 1, w2 = 0) and tHSMM (w1 = 0, w2 = 1) with and
without a 1.1 s hold, sweeps holds in parallel, and writes metrics.json, fig3_railway.png and
railway_<weighting>.html (a red sphere appears where and when the train derails).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
import warnings
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat

from hsmm_drake.scenes.railway_task import (FIRST_CURVE, RailwayConfig, learn, run_railway, sweep_jobs, sweep_worker,
                                            time_at_arc_length, track)
from hsmm_drake.scenes.robot_plots import _ellipse  # (sets the Agg backend)
import matplotlib.pyplot as plt  # noqa: E402
from hsmm_drake.scenes.robot_task import run_parallel

WEIGHTINGS = ("gmm", "thsmm")
LABELS = {"gmm": "GMM (w1=1, w2=0)", "thsmm": "tHSMM (w1=0, w2=1)"}


def stats(values):
    v = np.array([x for x in values if x is not None], dtype=float)
    return {"mean": float(v.mean()) if len(v) else None, "std": float(v.std()) if len(v) else None,
            "max": float(v.max()) if len(v) else None, "n": int(len(v))}


def railway_figure(path, skill, runs: dict, title: str = ""):
    """Fig. 3 (bottom) layout in plan view: demonstrations and Gaussians on the track; each
    reproduction under perturbation with the hold (red x) and the derailment (red star); the
    weights over time with the hold shaded and the derailment time dashed."""
    k = skill.hsmm.n_states
    colours = plt.cm.tab10(np.arange(k) % 10)
    _, centre = track().sample(400, coupling=True)
    fig, axes = plt.subplots(len(runs), 3, figsize=(15, 4.6 * len(runs)),
                             gridspec_kw={"width_ratios": [0.8, 0.8, 1.8]})
    axes = np.atleast_2d(axes)
    for row, (label, r) in enumerate(runs.items()):
        ax = axes[row, 0]
        ax.plot(centre[:, 0], centre[:, 1], color="0.85", lw=6, solid_capstyle="round", label="track")
        for demo in skill.demos:
            ax.plot(demo[:, 0], demo[:, 1], color="0.4", lw=1)
        for i in range(k):
            _ellipse(ax, skill.hsmm.means_[i, :2], skill.hsmm.covars_[i][:2, :2], colours[i])
        ax.plot(*skill.demos[0][0, :2], "ko", ms=8)
        ax.set(title="demonstrations and Gaussians (2 sd)", xlabel="x [m]", ylabel="y [m]", aspect="equal")
        ax = axes[row, 1]
        ax.plot(centre[:, 0], centre[:, 1], color="0.85", lw=6, solid_capstyle="round")
        X = r["positions"]
        ax.plot(X[:, 0], X[:, 1], color="C0", lw=1.5, label="reproduction")
        ax.plot(*X[0, :2], "ko", ms=8)
        if r.get("hold"):
            i0 = int(np.searchsorted(r["times"], r["hold"][0]))
            ax.plot(*X[i0, :2], "rx", ms=14, mew=3, label="perturbation")
        result = r["track"]
        if result["derailed"]:
            ax.plot(*result["derailment_point"][:2], "r*", ms=18, mec="k", label="derailment")
        ax.set(title=f"{label}\nreproduction under perturbation", xlabel="x [m]", aspect="equal")
        ax.legend(fontsize=7, loc="center left")
        ax = axes[row, 2]
        for i in range(k):
            ax.plot(r["weight_times"], r["weights"][:, i], color=colours[i], lw=1.2)
        if r.get("hold"):
            ax.axvspan(r["hold"][0], r["hold"][0] + r["hold"][1], color="0.8", zorder=0)
        if result["derailed"]:
            ax.axvline(result["derailment_time"], color="r", ls="--", lw=1.5)
            ax.text(result["derailment_time"], 1.06, " derailed", color="r", fontsize=8)
        verdict = (f"derailed at t = {result['derailment_time']:.2f} s" if result["derailed"] else "on track")
        ax.set(title=f"{label}: weights h_i (hold shaded)\n{verdict}, max lateral deviation "
                     f"{1000 * result['max_lateral_deviation']:.0f} mm", xlabel="t [s]", ylim=(-0.05, 1.12))
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=85)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("outputs/railway"))
    parser.add_argument("--runs", type=int, default=10, help="holds in the sweep (each with both weightings)")
    parser.add_argument("--processes", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-html", action="store_true")
    parser.add_argument("--scan", type=int, default=0,
                        help="also hold (for hold_duration) at this many onsets spread along the whole track")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    warnings.filterwarnings("ignore", category=RuntimeWarning, module="hsmm_drake.learning")
    config = RailwayConfig(seed=args.seed)

    t0 = time.perf_counter()
    skill = learn(config)
    model_path = skill.save(args.out / "railway_model.npz")
    print(f"learned from {len(skill.demos)} demonstrations in {time.perf_counter() - t0:.1f} s: {model_path}")

    normal, held, rtf = {}, {}, {}
    for w in WEIGHTINGS:
        t1 = time.perf_counter()
        normal[w] = run_railway(skill, config, w)
        rtf[w] = config.run_duration / (time.perf_counter() - t1)
        start = time_at_arc_length(normal[w], config.hold_s)
        meshcat = None if args.no_html else Meshcat()
        held[w] = run_railway(skill, config, w, start, config.hold_duration, meshcat)
        n, h = normal[w]["track"], held[w]["track"]
        print(f"{w}: normal {'DERAILED' if n['derailed'] else 'on track'} "
              f"(max lateral deviation {1000 * n['max_lateral_deviation']:.0f} mm, {rtf[w]:.1f}x real time); "
              f"held at s = {config.hold_s} m (t = {start:.2f} s) for {config.hold_duration} s: "
              + (f"DERAILED at t = {h['derailment_time']:.2f} s, s = {h['derailment_s']:.3f} m" if h["derailed"]
                 else f"on track (max lateral deviation {1000 * h['max_lateral_deviation']:.0f} mm)"))
        if meshcat is not None:
            (args.out / f"railway_{w}.html").write_text(meshcat.StaticHtml())

    jobs = sweep_jobs(model_path, normal, args.runs, args.seed)
    t2 = time.perf_counter()
    sweep = run_parallel(sweep_worker, jobs, args.processes, label="railway")
    sweep_s = time.perf_counter() - t2

    scan = []
    if args.scan:
        onsets = np.linspace(0.0, track().length - 0.1, args.scan)
        scan_jobs = [{"model": str(model_path), "weighting": w, "run": i, "hold_s": float(s),
                      "hold_start": time_at_arc_length(normal[w], s), "hold_duration": config.hold_duration,
                      "config": {}} for i, s in enumerate(onsets) for w in WEIGHTINGS]
        t3 = time.perf_counter()
        scan = run_parallel(sweep_worker, scan_jobs, args.processes, label="scan")
        print(f"onset scan: {len(scan_jobs)} runs in {time.perf_counter() - t3:.1f} s")

    summary = {}
    for w in WEIGHTINGS:
        runs = [r["track"] for r in sweep if r["weighting"] == w]
        derailed = [r for r in runs if r["derailed"]]
        summary[w] = {"normal_derailed": normal[w]["track"]["derailed"],
                      "held_derailed": held[w]["track"]["derailed"],
                      "sweep_derail_fraction": len(derailed) / len(runs) if runs else None,
                      "sweep_derailed": f"{len(derailed)}/{len(runs)}",
                      "sweep_max_lateral_deviation_m": stats([r["max_lateral_deviation"] for r in runs]),
                      "sweep_max_lateral_load_N": stats([r["max_lateral_load"] for r in runs]),
                      "sweep_max_lift_N": stats([r["max_lift"] for r in runs]),
                      "sweep_derailment_time_after_release_s": stats(
                          [r["derailment_time"] - (j["hold_start"] + j["hold_duration"])
                           for r, j in zip(runs, [j for j in sweep if j["weighting"] == w]) if r["derailed"]]),
                      "sweep_arrival_delay_s": stats(
                          [r["arrival_time"] - normal[w]["track"]["arrival_time"] for r in runs
                           if r["arrival_time"] is not None and normal[w]["track"]["arrival_time"] is not None]),
                      "normal_real_time_factor": rtf[w]}
    probe = held["gmm"]["track"]
    metrics = {
        "setup": {"config": dataclasses.asdict(config), "track_length_m": track().length,
                  "lateral_limit_level_N": probe["lateral_limit"],
                  "derailment": "Nadal L/V > 1.122 (flange 65 deg, mu 0.3) for 10 ms, or the grasp lifts "
                                "the train by more than its weight (TrackMonitor)"},
        "paper": "GMM keeps the path after a hold and the train on its track; tHSMM shortcuts and derails it",
        "summary": summary,
        "normal": {w: normal[w]["track"] for w in WEIGHTINGS},
        "held": {w: held[w]["track"] | {"hold": held[w]["hold"], "hold_s": config.hold_s} for w in WEIGHTINGS},
        "sweep": [{k: v for k, v in r.items() if k not in ("model", "config", "summary")} for r in sweep],
        "sweep_seconds": sweep_s,
        "sweep_hold_s_range": list(FIRST_CURVE),
        "onset_scan": [{k: r[k] for k in ("weighting", "hold_s", "hold_start", "hold_duration", "track")}
                       for r in scan],
        "learning": {"duration_means_s": (skill.hsmm.duration_means_ * skill.dt).tolist(),
                     "em_stop": skill.hsmm.monitor_.stop_reason, "eps": config.eps,
                     "attractors": config.attractors},
    }
    (args.out / "metrics.json").write_text(json.dumps(metrics, indent=1))

    railway_figure(args.out / "fig3_railway.png", skill, {LABELS[w]: held[w] for w in WEIGHTINGS},
                   title=f"model railway: {config.hold_duration} s hold when the car is at s = {config.hold_s} m "
                         "(red x: hold, red star and dashed line: derailment)")

    print(f"\n{'weighting':9s} {'normal':>7s} {'held':>7s} {'sweep derailed':>15s} {'dev mm mean/max':>16s} "
          f"{'load N max':>11s} {'late at end s':>14s}   (sweep of {args.runs} holds)")
    for w, s in summary.items():
        dev, delay = s["sweep_max_lateral_deviation_m"], s["sweep_arrival_delay_s"]
        print(f"{w:9s} {'DERAIL' if s['normal_derailed'] else 'ok':>7s} {'DERAIL' if s['held_derailed'] else 'ok':>7s} "
              f"{s['sweep_derailed']:>15s} {1000 * dev['mean']:9.1f} /{1000 * dev['max']:5.1f} "
              f"{s['sweep_max_lateral_load_N']['max']:11.2f} {delay['mean']:14.2f}")
    print(f"sweep: {len(jobs)} runs in {sweep_s:.1f} s (holds beginning in the first curve, "
          f"s = {FIRST_CURVE[0]:.3f} ... {FIRST_CURVE[1]:.3f} m)")
    if scan:
        print("onset scan (hold of %.1f s beginning at s):" % config.hold_duration)
        for w in WEIGHTINGS:
            marks = "".join("X" if r["track"]["derailed"] else "." for r in scan if r["weighting"] == w)
            print(f"  {w:6s} {marks}   (s = 0 ... {track().length - 0.1:.2f} m; X derailed)")
    for name in ["metrics.json", "fig3_railway.png", "railway_model.npz"] + \
            ([] if args.no_html else [f"railway_{w}.html" for w in WEIGHTINGS]):
        print(f"{name}: {args.out / name}")


if __name__ == "__main__":
    main()
