"""Figures of the robot experiments (Fig. 3 layout): demonstrations and Gaussians, reproductions
under perturbation with the hold marked, and the weights over time with the hold shaded."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402


def _ellipse(ax, mean, cov, colour):
    vals, vecs = np.linalg.eigh(cov)
    angle = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
    ax.add_patch(Ellipse(mean, 4 * np.sqrt(vals[1]), 4 * np.sqrt(vals[0]), angle=angle,
                         facecolor=(*colour[:3], 0.25), edgecolor=colour, lw=1.2))


def figure3(path, skill, runs: dict, axes_idx=(1, 2), axis_names=("y [m]", "z [m]"), title="",
            markers=None, extra=None):
    """runs: label -> result dict with positions, times, weights, weight_times, hold [start, duration]."""
    k = skill.hsmm.n_states
    colours = plt.cm.tab20(np.arange(k) % 20)
    a, b = axes_idx
    n = len(runs)
    fig, axes = plt.subplots(n, 3, figsize=(15, 3.6 * n), gridspec_kw={"width_ratios": [1, 1, 1.6]})
    axes = np.atleast_2d(axes)
    for row, (label, r) in enumerate(runs.items()):
        ax = axes[row, 0]
        for demo in skill.demos:
            ax.plot(demo[:, a], demo[:, b], color="0.5", lw=1)
        for i in range(k):
            idx = np.ix_([a, b], [a, b])
            _ellipse(ax, skill.hsmm.means_[i, [a, b]], skill.hsmm.covars_[i][idx], colours[i])
        ax.plot(*skill.demos[0][0, [a, b]], "ko", ms=8)
        ax.set(title="demonstrations and Gaussians (2 sd)", xlabel=axis_names[0], ylabel=axis_names[1], aspect="equal")
        ax = axes[row, 1]
        for demo in skill.demos:
            ax.plot(demo[:, a], demo[:, b], color="0.8", lw=1)
        X = r["positions"]
        ax.plot(X[:, a], X[:, b], color="C0", lw=1.5, label="reproduction")
        ax.plot(*X[0, [a, b]], "ko", ms=8)
        if r.get("hold"):
            i0 = int(np.searchsorted(r["times"], r["hold"][0]))
            ax.plot(*X[i0, [a, b]], "rx", ms=14, mew=3, label="perturbation")
        for m in (markers or []):
            ax.plot(*m["point"][[a, b]], m.get("style", "k*"), ms=12, mec="k", label=m.get("label"))
        ax.set(title=f"{label}: reproduction under perturbation", xlabel=axis_names[0], aspect="equal")
        ax.legend(fontsize=7, loc="best")
        ax = axes[row, 2]
        H, t = r["weights"], r["weight_times"]
        for i in range(k):
            ax.plot(t, H[:, i], color=colours[i], lw=1.2)
        if r.get("hold"):
            ax.axvspan(r["hold"][0], r["hold"][0] + r["hold"][1], color="0.8", zorder=0)
        if extra:
            extra(ax, label, r)
        ax.set(title=f"{label}: weights h_i (hold shaded)", xlabel="t [s]", ylim=(-0.05, 1.05))
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=85)
    plt.close(fig)
