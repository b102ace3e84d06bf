"""Every figure of hsmm_drake, in one place.

- :func:`figure2`: the paper's Fig. 2 (S-shape): the HSMM's durations and Gaussians, the HMM/HSMM
  connectivity graph, the perturbed trajectories of HMM, HSMM and tHSMM against the
  demonstrations over time, and per mechanism the weights (normal, perturbed) and the 2-D
  reproductions, with a colour key;
- :func:`sweep_figure`: the generalized weighting over a (w1, w2) grid, plus any extra curves;
- :func:`robot_figure`: Fig. 3 layout for a robot task (demonstrations and Gaussians,
  reproduction under perturbation, weights over time); :func:`melody_figure`,
  :func:`railway_figure` set it up for each task;
- :func:`reproduction_figure`: one skill's reproduction (``hsmm-drake reproduce``).

:func:`save_figure` writes each figure as PNG (150 dpi) and PDF.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, Ellipse, FancyArrowPatch, Patch  # noqa: E402

from .mechanism import EQUATIONS, LABELS  # noqa: E402

DPI = 150
FIG2_ORDER = ("hsmm", "thsmm", "hmm", "thmm", "gmm", "time")
"""The order of the mechanisms in the paper's Fig. 2."""
TIMELINE_COLOURS = {"hmm": "tab:red", "hsmm": "tab:blue", "thsmm": "tab:green"}
"""The paper's colours of the perturbed trajectories (top right of Fig. 2)."""


def state_colours(k: int) -> np.ndarray:
    """One colour per state (RGBA rows), the same in every panel."""
    return plt.cm.tab10(np.arange(k) % 10)


def save_figure(fig, path) -> list[Path]:
    """Writes ``fig`` as ``path`` (PNG, 150 dpi) and as the same name with ``.pdf``; closes it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    png, pdf = path.with_suffix(".png"), path.with_suffix(".pdf")
    fig.savefig(png, dpi=DPI)
    fig.savefig(pdf)
    plt.close(fig)
    return [png, pdf]


def ellipse(ax, mean, cov, colour, n_sd: float = 2.0, alpha: float = 0.3) -> None:
    """The n_sd contour of a 2-D Gaussian, filled lightly."""
    vals, vecs = np.linalg.eigh(cov)
    angle = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
    ax.add_patch(Ellipse(mean, 2 * n_sd * np.sqrt(vals[1]), 2 * n_sd * np.sqrt(vals[0]), angle=angle,
                         facecolor=(*colour[:3], alpha), edgecolor=colour, lw=1.3))


def _square_limits(points: np.ndarray, margin: float = 0.06):
    """x and y limits of one square box around the points (the same span on both axes)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2 * (1 + margin)
    return (centre[0] - half, centre[0] + half), (centre[1] - half, centre[1] + half)


# ---- Fig. 2 ----------------------------------------------------------------------------------------

def connectivity_graph(ax, hsmm, colours) -> None:
    """The HMM (top: self-transitions, geometric durations) and the HSMM (bottom: no
    self-transition, an explicit duration p_i(d) drawn above each state) on the same states."""
    k = hsmm.n_states
    hmm = hsmm.to_hmm()
    pmf = hsmm.duration_pmf()
    r = 0.3
    for row, (y, A, name) in enumerate(((2.1, hmm.transmat_, "HMM"), (0.0, hsmm.transmat_, "HSMM"))):
        ax.text(-0.5, y, name, ha="right", va="center", fontsize=9, weight="bold")
        for i in range(k):
            ax.add_patch(Circle((i, y), r, facecolor=colours[i], edgecolor="k", lw=0.8, zorder=3))
            ax.text(i, y, str(i + 1), ha="center", va="center", fontsize=8, color="w", zorder=4)
            for j in range(k):
                if i == j or A[i, j] < 0.02:
                    continue
                rad = 0.0 if j == i + 1 else -0.5
                ax.add_patch(FancyArrowPatch((i + r, y), (j - r, y), arrowstyle="-|>", mutation_scale=8,
                                             connectionstyle=f"arc3,rad={rad}", lw=0.6 + 1.2 * A[i, j],
                                             color="0.25", zorder=2))
            if row == 0 and A[i, i] >= 0.02:          # the HMM's self-transition a_ii
                ax.add_patch(FancyArrowPatch((i - 0.12, y + r * 0.95), (i + 0.12, y + r * 0.95),
                                             arrowstyle="-|>", mutation_scale=7,
                                             connectionstyle="arc3,rad=-2.6", lw=0.8, color="0.25"))
            if row == 1:                               # p_i(d) above the HSMM's state
                d = np.arange(1, pmf.shape[1] + 1)
                x = i - 0.42 + 0.84 * d / d[-1]
                ax.plot(x, y + r + 0.1 + 0.8 * pmf[i] / pmf.max(), color=colours[i], lw=1.2)
    ax.text((k - 1) / 2, 2.95, "HMM: self-transitions a_ii (geometric durations)", ha="center", fontsize=8)
    ax.text((k - 1) / 2, -0.68, "HSMM: no self-transition, durations p_i(d) drawn above", ha="center", fontsize=8)
    ax.set_xlim(-1.3, k - 0.5)
    ax.set_ylim(-0.95, 3.2)
    ax.set_aspect("equal")
    ax.axis("off")


def figure2(skill, results, config, path) -> list[Path]:
    """The paper's Fig. 2 for the S-shape experiment.

    Args:
        skill: the learned :class:`~hsmm_drake.skill.Skill` (demonstrations in mm).
        results: the :func:`~hsmm_drake.scenes.s_shape.evaluate` dicts (name, normal (X, H),
            perturbed (X, H)); drawn in the paper's order, those present.
        config: the :class:`~hsmm_drake.scenes.s_shape.SShapeConfig` (hold, T).
        path: output PNG path (a PDF is written beside it).
    """
    by_name = {r["name"]: r for r in results}
    names = [n for n in FIG2_ORDER if n in by_name] + [n for n in by_name if n not in FIG2_ORDER]
    k = skill.hsmm.n_states
    colours = state_colours(k)
    first, last = config.hold
    demos = skill.demos
    every = np.vstack([np.vstack(demos)] + [by_name[n]["perturbed"][0] for n in names]
                      + [by_name[n]["normal"][0] for n in names])
    xlim, ylim = _square_limits(every)
    rows = len(names)
    fig = plt.figure(figsize=(14.5, 3.4 + 2.35 * rows + 0.6))
    outer = fig.add_gridspec(3, 1, height_ratios=[3.4, 2.35 * rows, 0.6], hspace=0.16,
                             left=0.06, right=0.985, top=0.965, bottom=0.02)
    top = outer[0].subgridspec(1, 4, width_ratios=[0.95, 0.95, 1.5, 1.3], wspace=0.3)

    ax = fig.add_subplot(top[0])
    pmf = skill.hsmm.duration_pmf()
    d = np.arange(1, pmf.shape[1] + 1)
    for i in range(k):
        ax.plot(d, pmf[i], color=colours[i], lw=1.4)
    ax.set_title("state durations p_i(d)", fontsize=10)
    ax.set(xlabel="d [iterations]", ylabel="probability")
    ax.set_xlim(0, min(d[-1], 3 * float(skill.hsmm.duration_means_.max())))
    ax = fig.add_subplot(top[1])
    for demo in demos:
        ax.plot(*demo.T, color="k", lw=0.7)
    for i in range(k):
        ellipse(ax, skill.hsmm.means_[i], skill.hsmm.covars_[i], colours[i])
    ax.set_title("output Gaussians (2 sd), demonstrations", fontsize=10)
    ax.set(xlabel="x1 [mm]", ylabel="x2 [mm]",
           xlim=xlim, ylim=ylim)
    ax.set_box_aspect(1)
    connectivity_graph(fig.add_subplot(top[2]), skill.hsmm, colours)
    fig.axes[-1].set_title("connectivity of the states", fontsize=10)
    lines = top[3].subgridspec(2, 1, hspace=0.12)
    for dim in range(2):
        ax = fig.add_subplot(lines[dim])
        for demo in demos:
            ax.plot(np.arange(1, len(demo) + 1), demo[:, dim], color="k", lw=0.7)
        for name in ("hmm", "hsmm", "thsmm"):
            if name in by_name:
                Xp = by_name[name]["perturbed"][0]
                ax.plot(np.arange(1, len(Xp) + 1), Xp[:, dim], color=TIMELINE_COLOURS[name], lw=1.4,
                        label=LABELS[name])
        ax.axvspan(first, last, color="0.88", zorder=0)
        ax.set_ylabel(f"x{dim + 1} [mm]")
        if dim == 0:
            ax.set_title("perturbed trajectories over time", fontsize=10)
            ax.tick_params(labelbottom=False)
        else:
            ax.set_xlabel("iteration n")
            ax.legend(fontsize=7, ncol=2, loc="upper right", handlelength=1.2,
                      handles=[Line2D([], [], color="k", lw=0.7, label="demonstrations")]
                      + ax.get_legend_handles_labels()[0])

    grid = outer[1].subgridspec(rows, 3, width_ratios=[1.45, 1.75, 0.62], wspace=0.22, hspace=0.32)
    T, Tp = config.n_samples, config.n_steps_perturbed
    for row, name in enumerate(names):
        r = by_name[name]
        (X, H), (Xp, Hp) = r["normal"], r["perturbed"]
        label = f"{LABELS.get(name, name)} ({EQUATIONS[name]})" if name in EQUATIONS else name
        for col, (W, n_max) in enumerate(((H, T), (Hp, Tp))):
            ax = fig.add_subplot(grid[row, col])
            for i in range(k):
                ax.plot(np.arange(1, len(W) + 1), W[:, i], color=colours[i], lw=1.3)
            if col == 1:
                ax.axvspan(first, last, color="0.88", zorder=0)
            ax.set(xlim=(1, n_max), ylim=(-0.05, 1.05))
            ax.set_yticks([0, 0.5, 1])
            if col == 0:
                ax.set_ylabel(f"{label}\nh_i", fontsize=9)
            if row == 0:
                ax.set_title(["weights h_i, normal (T = %d)" % T,
                              "weights h_i, held at iterations %d-%d (T = %d)" % (first, last, Tp)][col],
                             fontsize=10)
            if row < rows - 1:
                ax.tick_params(labelbottom=False)
            else:
                ax.set_xlabel("iteration n")
        ax = fig.add_subplot(grid[row, 2])
        for demo in demos:
            ax.plot(*demo.T, color="0.75", lw=0.6)
        ax.scatter(*X.T, c=colours[H.argmax(axis=1)], marker="x", s=7, lw=0.6)
        ax.scatter(*Xp.T, facecolors="none", edgecolors=colours[Hp.argmax(axis=1)], marker="o", s=9, lw=0.5)
        ax.plot(*Xp[first - 1], "kx", ms=10, mew=2.8)
        ax.set(xlim=xlim, ylim=ylim)
        ax.set_box_aspect(1)
        ax.tick_params(labelsize=6)
        if row == 0:
            ax.set_title("2-D reproductions", fontsize=10)
        if row == rows - 1:
            ax.set_xlabel("x1 [mm]", fontsize=8)
        ax.set_ylabel("x2 [mm]", fontsize=8, labelpad=1)

    key = fig.add_subplot(outer[2])
    key.axis("off")
    handles = [Patch(facecolor=colours[i], label=f"state {i + 1}") for i in range(k)]
    handles += [Line2D([], [], color="k", lw=0.7, label="demonstration"),
                Line2D([], [], ls="", marker="x", color="0.3", label="normal reproduction"),
                Line2D([], [], ls="", marker="o", mfc="none", color="0.3", label="perturbed reproduction"),
                Line2D([], [], ls="", marker="x", color="k", ms=9, mew=2.5, label="where the hold begins"),
                Patch(facecolor="0.88", label=f"hold: iterations {first}-{last}")]
    key.legend(handles=handles, loc="center", ncol=min(len(handles), 8), fontsize=8, frameon=False,
               title="key: a point's colour is its most probable state", title_fontsize=8)
    return save_figure(fig, path)


# ---- the (w1, w2) sweep -------------------------------------------------------------------------------

SWEEP_PANELS = (("skipped_fraction_perturbed", "skipped fraction of the path after the hold", ""),
                ("path_error_perturbed", "mean distance to the demonstrated path", " [mm]"))


def sweep_figure(sweep: dict, path, curves: list[dict] | None = None, hold=None) -> list[Path]:
    """The generalized weighting's grid over (w1, w2) (``sweep``: "w1", "w2" and one (n, n) grid
    per measure of :data:`SWEEP_PANELS`), and below it any further ``curves``: dicts with
    ``label``, ``x`` (values of the knob), ``xlabel`` and the same measures as lists. ``hold``:
    (first, last) iterations of the hold, for the title."""
    w1 = np.array(sweep["w1"])
    curves = list(curves or [])
    n_rows = 1 + bool(curves)
    fig, axes = plt.subplots(n_rows, 2, figsize=(10, 4.2 * n_rows), squeeze=False)
    h = 0.5 / max(len(w1) - 1, 1)          # cells centred on the grid values
    for ax, (key, title, unit) in zip(axes[0], SWEEP_PANELS):
        im = ax.imshow(np.array(sweep[key]), origin="lower", extent=(-h, 1 + h, -h, 1 + h), aspect="auto",
                       cmap="viridis")
        fig.colorbar(im, ax=ax, label=unit.strip(" []") or None)
        ax.set(xlabel="w2", ylabel="w1", title=title + unit)
        for label, (a, b) in (("GMM", (1, 0)), ("HSMM", (1, 1)), ("tHSMM", (0, 1))):
            ax.annotate(label, (b, a), color="w", ha="center", va="center", fontsize=9, weight="bold")
    for ax, (key, title, unit) in zip(axes[1] if curves else [], SWEEP_PANELS):
        for curve in curves:
            ax.plot(curve["x"], curve[key], marker="o", label=curve["label"])
        ax.set(xlabel=curves[0].get("xlabel", "knob"), title=title + unit)
        ax.legend(fontsize=8)
    held = f"iterations {hold[0]}-{hold[1]}" if hold else "the perturbation"
    below = f"; below: {', '.join(c['label'] for c in curves)}" if curves else ""
    fig.suptitle(f"held during {held}. Top: the generalized weighting (eq. 6) with continuous w1, w2{below}")
    fig.tight_layout()
    return save_figure(fig, path)


# ---- robot tasks (Fig. 3) -------------------------------------------------------------------------

def robot_figure(path, skill, runs: dict, *, plane=(1, 2), axis_labels=("y [m]", "z [m]"), title="",
                 background=None, markers=(), events=None) -> list[Path]:
    """Fig. 3 layout, one row per run: demonstrations and Gaussians (2 sd), the reproduction
    under perturbation (start: large dot, hold: red cross), the weights over time (hold shaded).

    Args:
        runs: label -> :class:`~hsmm_drake.scenes.robot_task.RunResult`.
        plane: the two world axes drawn (0 = x, 1 = y, 2 = z).
        background: ``f(ax)`` drawing the task's setup under the paths (e.g. the track).
        markers: dicts with ``point`` (3,), ``style``, ``label`` drawn in the reproduction panels.
        events: ``f(ax_path, ax_weights, result)`` marking task events (presses, derailments); it
            may return a line for the weights panel's title.
    """
    k = skill.hsmm.n_states
    colours = plt.cm.tab20(np.arange(k) % 20)
    a, b = plane
    idx = np.ix_([a, b], [a, b])
    demos = list(skill.demos)              # a skill loaded from a file keeps none
    pts = np.vstack([d[:, [a, b]] for d in demos] + [skill.hsmm.means_[:, [a, b]]]
                    + [r.positions[:, [a, b]] for r in runs.values()]
                    + [np.atleast_2d(m["point"])[:, [a, b]] for m in markers])
    xlim, ylim = _square_limits(pts, margin=0.12)
    n = len(runs)
    fig, axes = plt.subplots(n, 3, figsize=(15, 4.3 * n + 0.5), squeeze=False,
                             gridspec_kw={"width_ratios": [1, 1, 1.7]}, constrained_layout=True)
    for row, (label, r) in enumerate(runs.items()):
        ax = axes[row, 0]
        if background:
            background(ax)
        for demo in demos:
            ax.plot(demo[:, a], demo[:, b], color="0.35", lw=1)
        for i in range(k):
            ellipse(ax, skill.hsmm.means_[i, [a, b]], skill.hsmm.covars_[i][idx], colours[i], alpha=0.25)
        ax.plot(*skill.start[[a, b]], "ko", ms=8)
        ax.set(title="demonstrations, Gaussians (2 sd)" if demos else "Gaussians (2 sd)", xlabel=axis_labels[0], ylabel=axis_labels[1],
               xlim=xlim, ylim=ylim)
        ax.set_box_aspect(1)
        ax = axes[row, 1]
        if background:
            background(ax)
        for demo in demos:
            ax.plot(demo[:, a], demo[:, b], color="0.8", lw=1)
        X = r.positions
        ax.plot(X[:, a], X[:, b], color="C0", lw=1.5, label="reproduction")
        ax.plot(*X[0, [a, b]], "ko", ms=8, label="start")
        if r.hold:
            i0 = int(np.searchsorted(r.times, r.hold[0]))
            ax.plot(*X[i0, [a, b]], "rx", ms=13, mew=3, label="perturbation")
        for m in markers:
            ax.plot(*np.asarray(m["point"])[[a, b]], m.get("style", "k*"), ms=11, mec="k", label=m.get("label"))
        ax.set(title="reproduction under perturbation", xlabel=axis_labels[0], xlim=xlim, ylim=ylim)
        ax.set_box_aspect(1)
        ax.legend(fontsize=7, loc="best")
        ax_w = axes[row, 2]
        for i in range(k):
            ax_w.plot(r.weight_times, r.weights[:, i], color=colours[i], lw=1.2)
        if r.hold:
            ax_w.axvspan(r.hold[0], r.hold[0] + r.hold[1], color="0.82", zorder=0, label="hold")
        note = events(ax, ax_w, r) if events else None
        ax_w.set(title="weights h_i (hold shaded)" + (f"\n{note}" if note else ""), xlabel="t [s]",
                 ylabel="h_i", ylim=(-0.05, 1.08))
        axes[row, 0].annotate(label, xy=(-0.3, 0.5), xycoords="axes fraction", rotation=90, ha="center",
                              va="center", fontsize=11, weight="bold")
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)


BUTTON_COLOURS = {"button_white": "0.6", "button_red": "r", "button_blue": "b"}


def melody_figure(path, skill, runs: dict, title: str = "") -> list[Path]:
    """Fig. 3 (top) for the melody: the y-z plane seen from the front; dashed lines mark the
    presses (white grey, red, blue)."""
    from .scenes.melody import BUTTON_XY

    buttons = [{"point": np.array([x, y, 0.83]), "style": s, "label": n[7:]}
               for (n, (x, y)), s in zip(BUTTON_XY.items(), ("wo", "ro", "bo"))]

    def presses(ax_path, ax_weights, result):
        for t, name in result.presses:
            ax_weights.axvline(t, color=BUTTON_COLOURS[name], ls="--", lw=1)
        interval = result.timing.get("leave_white_to_reach_red")
        return None if interval is None else f"leave white -> reach red: {interval:.2f} s"

    return robot_figure(path, skill, runs, plane=(1, 2), axis_labels=("y [m]", "z [m]"), title=title,
                        markers=buttons, events=presses)


def railway_figure(path, skill, runs: dict, track, title: str = "") -> list[Path]:
    """Fig. 3 (bottom) for the railway, in plan view: the track under the paths; a red star and a
    dashed line where and when the train derails."""
    _, centre = track.sample(400, coupling=True)

    def draw_track(ax):
        ax.plot(centre[:, 0], centre[:, 1], color="0.85", lw=6, solid_capstyle="round", zorder=0)

    def derailment(ax_path, ax_weights, result):
        t = result.track
        if t["derailed"]:
            ax_path.plot(*t["derailment_point"][:2], "r*", ms=16, mec="k", label="derailment")
            ax_path.legend(fontsize=7, loc="best")
            ax_weights.axvline(t["derailment_time"], color="r", ls="--", lw=1.5)
        verdict = f"derailed at t = {t['derailment_time']:.2f} s" if t["derailed"] else "on track"
        return f"{verdict}, max lateral deviation {1000 * t['max_lateral_deviation']:.0f} mm"

    return robot_figure(path, skill, runs, plane=(0, 1), axis_labels=("x [m]", "y [m]"), title=title,
                        background=draw_track, events=derailment)


# ---- one reproduction ---------------------------------------------------------------------------

def reproduction_figure(path, skill, runs: dict, holds=(), units: str = "", title: str = "") -> list[Path]:
    """One row per run (label -> (X, H)): the path (the first two dimensions; start dot, hold
    cross, goal star, Gaussians) and the weights over the iterations (holds shaded)."""
    k = skill.hsmm.n_states
    colours = state_colours(k)
    unit = f" [{units}]" if units else ""
    n = len(runs)
    fig, axes = plt.subplots(n, 2, figsize=(12, 4.2 * n + 0.4), squeeze=False,
                             gridspec_kw={"width_ratios": [1, 1.6]}, constrained_layout=True)
    for row, (label, (X, H)) in enumerate(runs.items()):
        ax = axes[row, 0]
        D = X.shape[1]
        if D >= 2:
            for i in range(k):
                ellipse(ax, skill.hsmm.means_[i, :2], skill.hsmm.covars_[i][:2, :2], colours[i], alpha=0.2)
            ax.scatter(X[:, 0], X[:, 1], c=colours[H.argmax(axis=1)], s=6)
            ax.plot(*X[0, :2], "ko", ms=8, label="start")
            if skill.goal is not None:
                ax.plot(*skill.goal[:2], "k*", ms=12, label="goal")
            for first, _ in holds:
                if first - 1 < len(X):
                    ax.plot(*X[first - 1, :2], "kx", ms=11, mew=2.5, label="hold")
            ax.set(xlabel=f"x1{unit}", ylabel=f"x2{unit}", title=f"{label}: path")
            ax.set_aspect("equal", adjustable="datalim")
        else:
            ax.plot(np.arange(1, len(X) + 1), X[:, 0])
            ax.set(xlabel="iteration n", ylabel=f"x1{unit}", title=f"{label}: path")
        ax.legend(fontsize=7)
        ax = axes[row, 1]
        for i in range(k):
            ax.plot(np.arange(1, len(H) + 1), H[:, i], color=colours[i], lw=1.2, label=f"state {i + 1}")
        for first, last in holds:
            ax.axvspan(first, last, color="0.88", zorder=0)
        ax.set(xlabel=f"iteration n (dt = {skill.dt:.4g} s)", ylabel="h_i", ylim=(-0.05, 1.05),
               title=f"{label}: weights (holds shaded)")
        ax.legend(fontsize=7, ncol=2, loc="upper right")
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)
