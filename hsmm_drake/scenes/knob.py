"""The time-space knob on the S-shape: its sweep beside eq. (6), and a knob that changes along the task.

``knob_sweep`` runs the paper's hold (iterations 95-160 of 260) for 11 values of lam, as
``run_sweep`` in diagrams/s_shape.py does for the generalized (w1, w2) grid, and returns the same
metrics. ``per_state_example`` is a skill whose first half must keep its path (lam = 0 for its first
three states) and whose second half must keep its rhythm (lam = 1 for the last three): a hold in
the first half delays the rest of the task, a hold in the second half is caught up.
"""

from __future__ import annotations

import numpy as np

from ..metrics import path_progress, skipped_fraction, timing_lag
from ..skill import Skill

FIRST_HALF_PATH_SECOND_HALF_RHYTHM = (0.0, 0.0, 0.0, 1.0, 1.0, 1.0)
EARLY_HOLD, LATE_HOLD = (40, 100), (130, 190)


def knob_sweep(skill: Skill, lams=np.linspace(0.0, 1.0, 11), hold=(95, 160), n_steps=260, skip_tolerance=0.1):
    """Skip, lag and unperturbed RMSE (against the mean demonstration) for each lam."""
    path = np.mean(skill.demos, axis=0)
    span = float(np.linalg.norm(np.ptp(np.vstack(skill.demos), axis=0)))
    out = {"time": [float(v) for v in lams], "skipped_fraction_perturbed": [], "timing_lag": [], "rmse_normal": []}
    for lam in lams:
        Xn, _ = skill.rollout(skill.weighting("timespace", time=lam), n_steps=n_steps)
        Xp, _ = skill.rollout(skill.weighting("timespace", time=lam), n_steps=n_steps, hold=[hold])
        out["skipped_fraction_perturbed"].append(skipped_fraction(Xp[hold[1]:], Xn, Xp[hold[0] - 1],
                                                                  skip_tolerance * span))
        out["timing_lag"].append(timing_lag(Xp, Xn, Xn, hold))
        out["rmse_normal"].append(float(np.sqrt(np.mean(np.sum((Xn[:len(path)] - path) ** 2, axis=1)))))
    return out


def per_state_example(skill: Skill, profile=FIRST_HALF_PATH_SECOND_HALF_RHYTHM, n_steps=400) -> dict:
    """GMM, tHSMM and a per-state profile under an early and a late hold: paths, progress, lag, skip."""
    if len(profile) != skill.n_states:
        raise ValueError(f"the profile needs one value per state ({skill.n_states}), got {len(profile)}")
    span = float(np.linalg.norm(np.ptp(np.vstack(skill.demos), axis=0)))
    knobs = {"GMM (lam = 0)": 0.0, "tHSMM (lam = 1)": 1.0, "profile " + str(list(profile)): np.asarray(profile)}
    runs = {}
    for label, lam in knobs.items():
        Xn, _ = skill.rollout(skill.weighting("timespace", time=lam), n_steps=n_steps)
        for hold_name, hold in (("early", EARLY_HOLD), ("late", LATE_HOLD)):
            Xp, Hp = skill.rollout(skill.weighting("timespace", time=lam), n_steps=n_steps, hold=[hold])
            runs[(label, hold_name)] = {
                "normal": Xn, "perturbed": Xp, "weights": Hp, "hold": hold,
                "progress_normal": path_progress(Xn, Xn), "progress_perturbed": path_progress(Xp, Xn),
                "timing_lag": timing_lag(Xp, Xn, Xn, hold),
                "skipped_fraction": skipped_fraction(Xp[hold[1]:], Xn, Xp[hold[0] - 1], 0.1 * span)}
    return {"profile": list(profile), "runs": runs, "demos": skill.demos}


def per_state_figure(example: dict, path) -> list:
    """Two rows (early and late hold) x two panels (the 2-D paths; progress along the path against
    the iteration, with the hold shaded); written as PNG and PDF, whose paths it returns."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(dict.fromkeys(label for label, _ in example["runs"]))
    colours = dict(zip(labels, ("tab:red", "tab:green", "tab:blue")))
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5), gridspec_kw={"width_ratios": [1, 1.4]})
    for row, hold_name in enumerate(("early", "late")):
        ax_path, ax_progress = axes[row]
        for demo in example["demos"]:
            ax_path.plot(*demo.T, color="0.8", lw=0.8)
        hold = None
        for label in labels:
            run = example["runs"][(label, hold_name)]
            hold = run["hold"]
            X = run["perturbed"]
            ax_path.plot(*X.T, color=colours[label], lw=1.4,
                         label=f"{label}: lag {run['timing_lag']:.2f}, skip {run['skipped_fraction']:.2f}")
            ax_path.plot(*X[hold[0] - 1], "x", color="k", ms=9, mew=2)
            steps = np.arange(1, len(X) + 1)
            ax_progress.plot(steps, run["progress_normal"], color=colours[label], lw=0.8, ls=":")
            ax_progress.plot(steps, run["progress_perturbed"], color=colours[label], lw=1.4, label=label)
        ax_path.set(title=f"{hold_name} hold, iterations {hold[0]}-{hold[1]} (x: where it is held)",
                    xlabel="x [mm]", ylabel="y [mm]", aspect="equal")
        ax_path.legend(fontsize=7, loc="lower left")
        ax_progress.axvspan(*hold, color="0.85")
        ax_progress.set(title="progress along the unperturbed path (dotted: unperturbed)",
                        xlabel="iteration", ylabel="arc length [mm]")
        ax_progress.legend(fontsize=8, loc="lower right")
    fig.suptitle(f"A knob that changes along the task: lam = {example['profile']} (first half keeps its path, "
                 "second half its rhythm)", fontsize=10)
    fig.tight_layout()
    from ..plots import save_figure

    return save_figure(fig, path)
