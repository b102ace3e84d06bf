"""``hsmm-drake s-shape``: the paper's S-shape experiment (Sec. III, Fig. 2).

Learns one HSMM and one set of stable linear systems from the LASA demonstrations of a shape,
reproduces the movement with each weighting in a Drake diagram (the skill's policy -> a
kinematic point), without and with a hold, sweeps the generalized weighting over a (w1, w2)
grid, and writes fig2.png/.pdf, sweep.png/.pdf, metrics.json, s_shape.html (a Meshcat recording
of the held reproductions) and s_shape_model.npz.
"""

from __future__ import annotations

import time

import numpy as np

from ..progress import progress_bar, say
from ..scenes.s_shape import PAPER_MECHANISMS as DEFAULT_WEIGHTINGS
from ._common import (Command, add_common, add_weighting, check_common, check_grid, check_int, check_weightings, number,
                      print_outputs, setup_logging, weightings, write_json)


def add_arguments(parser) -> None:
    add_common(parser, out="outputs/s_shape")
    parser.add_argument("--shape", default="Sshape", help="LASA shape (default: Sshape)")
    parser.add_argument("--states", type=int, default=6, help="number of states K (default: 6, the paper's)")
    parser.add_argument("--samples", type=int, default=200, help="T, samples per demonstration (default: 200)")
    parser.add_argument("--hold", type=int, nargs=2, default=(95, 160), metavar=("FIRST", "LAST"),
                        help="iterations during which the point is held (default: 95 160)")
    parser.add_argument("--steps", type=int, default=260, help="length of a held reproduction (default: 260)")
    parser.add_argument("--form", choices=("occupancy", "paper"), default="occupancy",
                        help="the HSMM forward variable's form (default: occupancy)")
    parser.add_argument("--stability", choices=("via_points", "auto", "certified"), default="via_points",
                        help="Skill.fit's stability formulation (default: via_points, the paper's: each system "
                             "contracts towards its own point; auto keeps the certified systems unless they "
                             "reproduce the demonstrations more than 25 %% worse)")
    add_weighting(parser, "the paper's six: " + ", ".join(DEFAULT_WEIGHTINGS))
    parser.add_argument("--grid", type=int, default=6, help="points per axis of the (w1, w2) sweep (default: 6; 0: none)")
    parser.add_argument("--knob", type=int, default=11,
                        help="values of the time-space knob swept beside eq. (6) (default: 11; 0: none)")
    parser.add_argument("--no-html", action="store_true", help="skip the Meshcat recording")


def check(args) -> None:
    from ..data import lasa_shapes

    check_common(args)
    shapes = lasa_shapes()
    if args.shape not in shapes:
        raise ValueError(f"--shape {args.shape!r} is not a LASA shape; valid: {', '.join(shapes)}")
    check_int("--states", args.states, low=1, high=1000)
    check_int("--samples", args.samples, low=2)
    if args.samples < args.states:
        raise ValueError(f"--samples {args.samples} must be at least --states {args.states} "
                         "(every state needs samples of every demonstration)")
    check_int("--steps", args.steps, low=2)
    first, last = args.hold
    if not (1 <= first <= last < args.steps):
        raise ValueError(f"--hold {first} {last} must satisfy 1 <= FIRST <= LAST < --steps ({args.steps})")
    check_weightings(args, DEFAULT_WEIGHTINGS)
    check_grid("--grid", args.grid)
    check_grid("--knob", args.knob)


def run(args) -> int:
    from ..recording import record_point_reproductions
    from ..scenes.knob import per_state_example, per_state_figure
    from ..scenes.s_shape import SShapeConfig, evaluate, learn, run_knob_sweep, run_sweep
    from ..plots import figure2, sweep_figure

    setup_logging(args.verbose)
    first, last = args.hold
    config = SShapeConfig(shape=args.shape, n_samples=args.samples, n_states=args.states, hold=(first, last),
                          n_steps_perturbed=args.steps, form=args.form, stability=args.stability, seed=args.seed)
    choices = weightings(args, DEFAULT_WEIGHTINGS)
    args.out.mkdir(parents=True, exist_ok=True)

    with progress_bar(1, f"{config.shape}: learning", "fit") as bar:
        skill = learn(config)
        bar.update(1)
    say(f"learned K = {skill.n_states} states from {len(skill.demos)} demonstrations in "
        f"{skill.fit_report['seconds']:.1f} s ({skill.stability} systems)")
    t0 = time.perf_counter()
    results = []
    with progress_bar(len(choices), f"{config.shape}: reproductions", "weighting") as bar:
        for choice in choices:
            results.append(evaluate(skill, config, choice))
            bar.update(1)
    experiment_s = time.perf_counter() - t0
    other_form = "paper" if config.form == "occupancy" else "occupancy"
    other = SShapeConfig(**{**vars(config), "form": other_form})
    form_comparison = {config.form: {r["name"]: r["metrics"]["rmse_normal"] for r in results if "hsmm" in r["name"]},
                       other_form: {n: evaluate(skill, other, n)["metrics"]["rmse_normal"] for n in ("hsmm", "thsmm")}}
    sweep = run_sweep(skill, config, args.grid, progress=True) if args.grid >= 2 else None
    knob = run_knob_sweep(skill, config, args.knob, progress=True) if args.knob >= 2 else None

    outputs = {"figure": figure2(skill, results, config, args.out / "fig2.png")}
    if sweep is not None:
        curves = [] if knob is None else [{"label": "time-space knob", "x": knob["time"],
                                           "xlabel": "time = lam (0: GMM, 1: tHSMM)", **knob}]
        outputs["sweep"] = sweep_figure(sweep, args.out / "sweep.png", curves=curves, hold=config.hold)
    per_state = None
    if skill.n_states == 6:
        per_state = per_state_example(skill)
        outputs["per_state"] = per_state_figure(per_state, args.out / "time_space.png")
    outputs["metrics"] = args.out / "metrics.json"
    outputs["model"] = skill.save(args.out / "s_shape_model.npz", {"shape": config.shape})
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
    }
    if sweep is not None:
        metrics["sweep"] = sweep
    if knob is not None:
        metrics["knob_sweep"] = knob
    if per_state is not None:         # time_space.png's figures: lag and skip per knob and hold
        labels = list(dict.fromkeys(label for label, _ in per_state["runs"]))
        keys = dict(zip(labels, ("gmm", "thsmm", "profile")))
        runs = {}
        for (label, hold), run in per_state["runs"].items():
            runs.setdefault(keys[label], {})[hold] = {
                "label": label, "hold": list(run["hold"]), "timing_lag": run["timing_lag"],
                "skipped_fraction": run["skipped_fraction"]}
        metrics["per_state_knob"] = {"profile": per_state["profile"], "runs": runs}
    write_json(outputs["metrics"], metrics)
    if not args.no_html:
        outputs["html"] = record_point_reproductions(
            args.out / "s_shape.html", skill.demos, {r["name"]: r["perturbed"][0] for r in results}, skill.dt,
            markers={r["name"]: r["metrics"]["hold_point"] for r in results},
            labels={r["name"]: r["label"].split(" (")[0] for r in results},
            caption=f"{config.shape}, held at iterations {first}-{last}; left to right: "
                    + ", ".join(r["label"] for r in results) + " (grey: demonstrations, black: where the hold began)")

    say(f"\n{'weighting':22s} {'RMSE':>7s} {'end':>6s} {'end(p)':>7s} {'skipped(p)':>10s} {'path err(p)':>11s}")
    for r in results:
        m = r["metrics"]
        say(f"{r['label']:22s} {m['rmse_normal']:7.2f} {m['end_distance_normal']:6.2f} "
            f"{m['end_distance_perturbed']:7.2f} {m['skipped_fraction_perturbed']:10.2f} "
            f"{m['path_error_perturbed']:11.2f}")
    say(f"(mm; (p): held at iterations {first}-{last}; {2 * len(results)} reproductions in "
        f"{number(experiment_s)} s after {number(skill.fit_report['seconds'])} s of learning)")
    print_outputs(outputs)
    return 0


COMMAND = Command("s-shape", "the S-shape experiment (Fig. 2): every weighting, normal and held",
                  add_arguments, run, description=__doc__, check=check)
