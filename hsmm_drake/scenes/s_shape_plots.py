"""Figures of the S-shape experiment: the paper's Fig. 2 layout and the (w1, w2) sweep."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

TITLES = {"time": "TIME (eq. 2)", "gmm": "GMM (eq. 3)", "hmm": "HMM (eq. 4)", "thmm": "tHMM",
          "hsmm": "HSMM (eq. 5)", "thsmm": "tHSMM"}


def _colours(k):
    return plt.cm.tab10(np.arange(k) % 10)


def _ellipse(ax, mean, cov, colour):
    vals, vecs = np.linalg.eigh(cov)
    angle = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
    ax.add_patch(Ellipse(mean, 2 * 2 * np.sqrt(vals[1]), 2 * 2 * np.sqrt(vals[0]), angle=angle,
                         facecolor=(*colour[:3], 0.3), edgecolor=colour, lw=1.5))


def figure2(skill, results, config, path):
    k = skill.hsmm.n_states
    colours = _colours(k)
    rows = 1 + len(results)
    fig, axes = plt.subplots(rows, 3, figsize=(13, 2.3 * rows), gridspec_kw={"width_ratios": [2, 2.6, 1.2]})
    ax = axes[0, 0]
    pmf = skill.hsmm.duration_pmf()
    for i in range(k):
        ax.plot(np.arange(1, pmf.shape[1] + 1), pmf[i], color=colours[i])
    ax.set(title="HSMM state durations p_i(d)", xlabel="d [steps]")
    ax = axes[0, 1]
    for demo in skill.demos:
        ax.plot(*demo.T, color="0.6", lw=0.8)
    for i in range(k):
        _ellipse(ax, skill.hsmm.means_[i], skill.hsmm.covars_[i], colours[i])
    ax.set(title="output Gaussians (2 sd) and demonstrations", aspect="equal")
    axes[0, 2].axis("off")
    axes[0, 2].text(0, 0.5, f"K = {k}, T = {config.n_samples}\nhold: iterations {config.hold[0]}-{config.hold[1]}"
                    f"\nT perturbed = {config.n_steps_perturbed}\nHSMM form: {config.form}", fontsize=9)
    first, last = config.hold
    for row, r in enumerate(results, start=1):
        (X, H), (Xp, Hp) = r["normal"], r["perturbed"]
        for i in range(k):
            axes[row, 0].plot(np.arange(1, len(H) + 1), H[:, i], color=colours[i])
            axes[row, 1].plot(np.arange(1, len(Hp) + 1), Hp[:, i], color=colours[i])
        axes[row, 1].axvspan(first, last, color="0.85", zorder=0)
        axes[row, 0].set_ylabel(TITLES.get(r["name"], r["name"]), fontsize=9)
        axes[row, 0].set_ylim(-0.05, 1.05)
        axes[row, 1].set_ylim(-0.05, 1.05)
        ax = axes[row, 2]
        for demo in skill.demos:
            ax.plot(*demo.T, color="0.8", lw=0.6)
        ax.scatter(*X.T, c=colours[H.argmax(axis=1)], marker="x", s=6, lw=0.6)
        ax.scatter(*Xp.T, facecolors="none", edgecolors=colours[Hp.argmax(axis=1)], marker="o", s=8, lw=0.5)
        ax.plot(*Xp[first - 1], "kx", ms=9, mew=2.5)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    axes[1, 0].set_title("weights h_i, normal")
    axes[1, 1].set_title("weights h_i, perturbed (hold shaded)")
    axes[1, 2].set_title("x normal, o perturbed", fontsize=9)
    axes[-1, 0].set_xlabel("iteration")
    axes[-1, 1].set_xlabel("iteration")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def sweep_figure(sweep, path):
    w1 = np.array(sweep["w1"])
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for ax, key, title in ((axes[0], "skipped_fraction_perturbed", "skipped fraction of the path after the hold"),
                           (axes[1], "path_error_perturbed", "mean distance to the demonstrated path")):
        Z = np.array(sweep[key])
        h = 0.5 / max(len(w1) - 1, 1)          # cells centred on the grid values
        im = ax.imshow(Z, origin="lower", extent=(-h, 1 + h, -h, 1 + h), aspect="auto", cmap="viridis")
        fig.colorbar(im, ax=ax)
        ax.set(xlabel="w2", ylabel="w1", title=title)
        for label, (a, b) in (("GMM", (1, 0)), ("HSMM", (1, 1)), ("tHSMM", (0, 1))):
            ax.annotate(label, (b, a), color="w", ha="center", va="center", fontsize=9, weight="bold")
    fig.suptitle("generalized weighting (eq. 6) with continuous w1, w2, held during iterations 95-160")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
