"""The paper's S-shape experiment (Sec. III, Fig. 2): six weightings, normal and held.

    python diagrams/s_shape.py --out outputs/s_shape

Learns one HSMM (K = 6) and one set of stable linear systems from the LASA S-shape
demonstrations, reproduces the movement with each weighting in a Drake diagram (weighter -> bank ->
kinematic point), without and with a hold during iterations 95-160, sweeps the generalized
weighting over a (w1, w2) grid, and writes fig2.png, sweep.png, metrics.json and s_shape.html.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from hsmm_drake.recording import record_point_reproductions
from hsmm_drake.scenes.s_shape import PAPER_MECHANISMS, SShapeConfig, evaluate, learn
from hsmm_drake.scenes.s_shape_plots import figure2, sweep_figure


def run_sweep(skill, config, n_grid):
    grid = np.linspace(0.0, 1.0, n_grid)
    keys = ("skipped_fraction_perturbed", "path_error_perturbed", "rmse_normal", "end_distance_perturbed")
    out = {"w1": grid.tolist(), "w2": grid.tolist(), **{k: [] for k in keys}}
    for w1 in grid:
        rows = [evaluate(skill, config, "generalized", w1=float(w1), w2=float(w2))["metrics"] for w2 in grid]
        for k in keys:
            out[k].append([r[k] for r in rows])
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("outputs/s_shape"), help="output folder")
    parser.add_argument("--form", choices=("occupancy", "paper"), default="occupancy")
    parser.add_argument("--grid", type=int, default=6, help="points per axis of the (w1, w2) sweep")
    parser.add_argument("--no-html", action="store_true", help="skip the Meshcat recording")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    config = SShapeConfig(form=args.form)

    skill = learn(config)
    t0 = time.perf_counter()
    results = [evaluate(skill, config, name) for name in PAPER_MECHANISMS]
    experiment_s = time.perf_counter() - t0
    other_form = "paper" if config.form == "occupancy" else "occupancy"
    other = SShapeConfig(form=other_form)
    form_comparison = {config.form: {r["name"]: r["metrics"]["rmse_normal"] for r in results if "hsmm" in r["name"]},
                       other_form: {n: evaluate(skill, other, n)["metrics"]["rmse_normal"] for n in ("hsmm", "thsmm")}}
    sweep = run_sweep(skill, config, args.grid)

    outputs = {"figure": args.out / "fig2.png", "sweep": args.out / "sweep.png",
               "metrics": args.out / "metrics.json", "model": args.out / "s_shape_model.npz"}
    figure2(skill, results, config, outputs["figure"])
    sweep_figure(sweep, outputs["sweep"])
    skill.save(outputs["model"], {"shape": config.shape})
    metrics = {
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(config).items()},
        "units": "mm (LASA data); iterations are steps of dt = %.5f s" % skill.dt,
        "learning": {"seconds": skill.fit_report["seconds"], "duration_means_steps": skill.hsmm.duration_means_.tolist(),
                     "duration_sd_steps": np.sqrt(skill.hsmm.duration_vars_).tolist(),
                     "em_stop": skill.hsmm.monitor_.stop_reason, "dmax": skill.hsmm.dmax_,
                     "stability": skill.stability, "fit_report": skill.fit_report,
                     "contraction_rates": skill.systems.contraction_rates().tolist(),
                     "lyapunov": None if skill.systems.lyapunov is None else skill.systems.lyapunov.tolist()},
        "experiment_seconds": experiment_s,
        "mechanisms": {r["name"]: r["metrics"] for r in results},
        "hsmm_form_rmse_normal": form_comparison,
        "sweep": sweep,
    }
    outputs["metrics"].write_text(json.dumps(metrics, indent=1))
    if not args.no_html:
        outputs["html"] = record_point_reproductions(
            args.out / "s_shape.html", skill.demos, {r["name"]: r["perturbed"][0] for r in results}, skill.dt,
            markers={r["name"]: r["metrics"]["hold_point"] for r in results})

    print(f"{'mechanism':9s} {'RMSE':>7s} {'end':>6s} {'end(p)':>7s} {'skipped(p)':>10s} {'path err(p)':>11s}")
    for r in results:
        m = r["metrics"]
        print(f"{r['name']:9s} {m['rmse_normal']:7.2f} {m['end_distance_normal']:6.2f} {m['end_distance_perturbed']:7.2f} "
              f"{m['skipped_fraction_perturbed']:10.2f} {m['path_error_perturbed']:11.2f}")
    print(f"(mm; 12 reproductions in {experiment_s:.2f} s after {skill.fit_report['seconds']:.2f} s of learning; "
          f"{skill.stability} systems)")
    for name, p in outputs.items():
        print(f"{name}: {p}")


if __name__ == "__main__":
    main()
