"""The report of a study: figures and a Markdown summary, from its Parquet dataset (pandas).

For each perturbation type of the point tasks, ``<kind>.png``: the lag and the path error
against the time-space knob (lam: 0 = GMM, 1 = tHSMM), one thin line per skill (its median over
onsets, durations and seeds) and the median of all runs with their interquartile range and
10-90 % range, GMM and tHSMM drawn as the knob's ends (lam 0 and 1); beside it the other
mechanisms (median and interquartile range) on the same scale. ``overview.png`` puts the four types' medians together, with the delay in arriving at the
goal beside the lag. ``summary.md`` tabulates every
perturbation type x weighting (and the robot tasks' own outcomes), and the failures.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .results import ResultStore
from .spec import POINT_TASKS, ROBOT_TASKS

MECHANISM_ORDER = ("time", "gmm", "hmm", "thmm", "hsmm", "thsmm", "generalized")
KIND_ORDER = ("hold", "push", "slow_down", "displacement", "sequence")
METRICS = {"lag": "lag (fraction of the perturbation's duration)",
           "path_error": "path error (fraction of the span)"}


def load_results(out):
    """All rows of a study folder as a DataFrame (raises if there are none)."""
    df = ResultStore(out).dataframe()
    if df.empty:
        raise FileNotFoundError(f"{out}: no results (expected Parquet files in {Path(out) / 'results'})")
    return df


def weighting_order(df) -> list[str]:
    labels = df[["weighting", "mechanism", "knob"]].drop_duplicates()
    def key(row):
        m = row.mechanism
        rank = MECHANISM_ORDER.index(m) if m in MECHANISM_ORDER else len(MECHANISM_ORDER)
        return (rank, 0.0 if math.isnan(row.knob) else row.knob, row.weighting)
    return [r.weighting for r in sorted(labels.itertuples(), key=key)]


def kinds_of(df) -> list[str]:
    present = [k for k in df["kind"].unique() if k != "none"]
    return sorted(present, key=lambda k: (KIND_ORDER.index(k) if k in KIND_ORDER else 99, k))


def _quantiles(values):
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return (np.nan,) * 5
    return tuple(np.percentile(v, [10, 25, 50, 75, 90]))


# -- figures ------------------------------------------------------------------------------------------------
def knob_figure(df, kind: str, path: Path, title: str = "") -> Path:
    """Lag and path error against the knob for one perturbation type (point tasks)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = df[(df.kind == kind) & df.task.isin(POINT_TASKS)]
    normal = df[(df.kind == "none") & df.task.isin(POINT_TASKS)]
    # The knob's family: the timespace weightings and its corners, GMM (lam 0) and tHSMM (lam 1),
    # which the tables name so (WeightingSpec.knob); the other mechanisms stand beside it.
    knob = runs[np.isfinite(runs.knob)]
    others = [w for w in weighting_order(runs) if w not in set(knob.weighting)]
    # sharey: one scale per row, fitted to the knob's and the other mechanisms' data together
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), gridspec_kw={"width_ratios": [3, 1.4]}, squeeze=False,
                             sharey="row")
    lams = np.sort(knob.knob.unique())
    for row, (metric, label) in enumerate(METRICS.items()):
        ax, side = axes[row]
        for _, per_skill in knob.groupby("skill"):
            med = per_skill.groupby("knob")[metric].median()
            ax.plot(med.index, med.values, ".-", color="0.6", lw=0.6, ms=3, alpha=0.6)
        q = np.array([_quantiles(knob[knob.knob == lam][metric]) for lam in lams]).reshape(-1, 5)
        if len(lams):
            ax.fill_between(lams, q[:, 0], q[:, 4], color="C0", alpha=0.12, label="10-90 % of runs")
            ax.fill_between(lams, q[:, 1], q[:, 3], color="C0", alpha=0.3, label="interquartile range")
            ax.plot(lams, q[:, 2], "o-", color="C0", lw=2.2, label="median of all runs")
        if metric == "path_error" and len(normal):
            nk = normal[np.isfinite(normal.knob)]
            med = nk.groupby("knob")[metric].median()
            if len(med):
                ax.plot(med.index, med.values, "x--", color="k", lw=1.2, label="unperturbed (median)")
        if knob.skill.nunique():
            ax.plot([], [], ".-", color="0.6", lw=0.6, ms=3, label="one skill (median)")
        for lam, name in ((0.0, "GMM"), (1.0, "tHSMM")):
            if lam in set(lams):
                ax.annotate(name, (lam, q[list(lams).index(lam), 2]), textcoords="offset points",
                            xytext=(4, 6), fontsize=8)
        ax.set_xlabel("time-space knob lam (0 = GMM, 1 = tHSMM)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if row == 0:
            ax.axhline(0.0, color="k", lw=0.6)
            ax.legend(fontsize=8, loc="best")
        qs = np.array([_quantiles(runs[runs.weighting == w][metric]) for w in others]).reshape(-1, 5)
        x = np.arange(len(others))
        if len(others):
            side.errorbar(x, qs[:, 2], yerr=[qs[:, 2] - qs[:, 1], qs[:, 3] - qs[:, 2]], fmt="s", color="C3",
                          capsize=3)
            if metric == "path_error" and len(normal):
                nm = [normal[normal.weighting == w][metric].median() for w in others]
                side.plot(x, nm, "_", color="k", ms=14, label="unperturbed")
        side.set_xticks(x, [_short_label(w) for w in others], rotation=45, ha="right", fontsize=8)
        side.set_xlim(-0.5, max(len(others), 1) - 0.5)
        if not others:
            side.text(0.5, 0.5, "none in this study", transform=side.transAxes, ha="center", color="0.4")
        side.grid(alpha=0.3)
        side.set_title("other mechanisms (median, IQR)", fontsize=9)
    n_skills = runs.skill.nunique()
    fig.suptitle(title or f"{kind}: {len(runs)} runs of {n_skills} skills (point experiment)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _short_label(label: str) -> str:
    return label.replace("generalized", "gen.").replace("w1=", "").replace("w2=", "")


def overview_figure(df, path: Path) -> Path:
    """The median lag and path error against the knob, one line per perturbation type."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    point = df[df.task.isin(POINT_TASKS) & np.isfinite(df.knob)]        # the knob, GMM (0) and tHSMM (1)
    point = point.assign(relative_delay=point.arrival_delay / point.duration_s)
    metrics = {"lag": METRICS["lag"], "relative_delay": "arrival delay (fraction of the perturbation's duration)",
               "path_error": METRICS["path_error"]}
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    for i, kind in enumerate(kinds_of(point)):
        runs = point[point.kind == kind]
        for ax, metric in zip(axes, metrics):
            q = runs.groupby("knob")[metric].quantile([0.25, 0.5, 0.75]).unstack()
            ax.fill_between(q.index, q[0.25], q[0.75], color=f"C{i}", alpha=0.15)
            ax.plot(q.index, q[0.5], "o-", color=f"C{i}", label=kind, ms=4)
    base = point[point.kind == "none"].groupby("knob")["path_error"].median()
    if len(base):
        axes[2].plot(base.index, base.values, "kx--", lw=1, label="unperturbed")
    for ax, label in zip(axes, metrics.values()):
        ax.set_xlabel("time-space knob lam (0 = GMM, 1 = tHSMM)")
        ax.set_ylabel(label, fontsize=9)
        ax.grid(alpha=0.3)
        ax.axhline(0.0, color="k", lw=0.6)
    axes[0].legend(fontsize=8)
    axes[2].legend(fontsize=8)
    fig.suptitle(f"Perturbations of {point.skill.nunique()} skills: median and interquartile range of the runs")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


ROBOT_OUTCOMES = {"melody": ("interval_change", "melody: change of leave-white -> reach-red (s)"),
                  "railway": ("max_lateral_load", "railway: max lateral rail load (N)")}


def robot_figure(df, path: Path) -> Path:
    """Each robot task's own outcome against the knob, one panel per perturbation type; a point
    per run (the onsets), the median as a line; mechanisms off the knob (HSMM) at the right."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    robot = df[df.task.isin(ROBOT_TASKS)]
    tasks = [t for t in ROBOT_TASKS if t in set(robot.task)]
    kinds = kinds_of(robot)
    fig, axes = plt.subplots(len(tasks), len(kinds), figsize=(3.6 * len(kinds), 3.3 * len(tasks)), squeeze=False)
    for row, task in enumerate(tasks):
        column, label = ROBOT_OUTCOMES[task]
        runs = robot[robot.task == task]
        for col, kind in enumerate(kinds):
            ax = axes[row][col]
            r = runs[runs.kind == kind]
            on = r[np.isfinite(r.knob)]
            ax.plot(on.knob, on[column], "o", color="C0", alpha=0.5, ms=4)
            med = on.groupby("knob")[column].median()
            ax.plot(med.index, med.values, "-", color="C0", lw=2, label="median (knob)")
            off = [w for w in weighting_order(r) if w not in set(on.weighting)]
            for k, w in enumerate(off):
                values = r[r.weighting == w][column]
                ax.plot(np.full(len(values), 1.15 + 0.1 * k), values, "s", color=f"C{k + 3}", ms=4, label=w)
            if task == "railway" and r.lateral_limit.notna().any():
                ax.axhline(r.lateral_limit.median(), color="r", ls="--", lw=1, label="derails above")
            else:
                ax.axhline(0.0, color="k", lw=0.6)
            ax.set_title(f"{task}: {kind}", fontsize=10)
            ax.set_xlabel("knob lam (0 = GMM, 1 = tHSMM)", fontsize=8)
            if col == 0:
                ax.set_ylabel(label, fontsize=8)
            ax.grid(alpha=0.3)
            if col == 0:
                ax.legend(fontsize=7)
    fig.suptitle("Robot tasks: the task's own outcome after each perturbation (one point per onset)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# -- tables ---------------------------------------------------------------------------------------------------
def _fmt(x, digits=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    return f"{x:.{digits}g}" if isinstance(x, (float, np.floating)) else str(x)


def _fixed(x, digits):
    return "-" if not math.isfinite(x) else f"{x:.{digits}f}"


def _iqr(series, digits=2):
    _, lo, med, hi, _ = (float(v) for v in _quantiles(series))
    if not math.isfinite(med):
        return "-"
    return f"{med:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _share(series) -> str:
    s = series.dropna()
    return "-" if len(s) == 0 else f"{100.0 * s.astype(bool).mean():.0f} %"


HEADLINE = (("gmm", "GMM (lam 0)"), ("timespace(0.5)", "lam 0.5"), ("thsmm", "tHSMM (lam 1)"), ("hsmm", "HSMM"),
            ("time", "TIME"))


def headline_table(df) -> list[str]:
    """Median lag / path error of the corners, the knob's middle, HSMM and TIME, per perturbation
    type, for all point skills and split by the skills' stable-systems formulation."""
    point = df[df.task.isin(POINT_TASKS)]
    columns = [(w, name) for w, name in HEADLINE if w in set(point.weighting)]
    if point.empty or not columns:
        return []
    lines = ["## Headline: lag / path error (medians)", "",
             "lag as a fraction of the perturbation's duration, path error as a fraction of the span; "
             "the unperturbed path error is in the row 'none'.", ""]
    groups = [("all skills", point)] + [(f"{f} skills", point[point.formulation == f])
                                        for f in sorted(point.formulation.dropna().unique())]
    for title, part in groups:
        if part.empty:
            continue
        lines += [f"**{title}** ({part.skill.nunique()})", "",
                  "| perturbation | " + " | ".join(name for _, name in columns) + " |",
                  "|---|" + "---|" * len(columns)]
        for kind in ["none"] + kinds_of(part):
            cells = []
            for w, _ in columns:
                r = part[(part.kind == kind) & (part.weighting == w)]
                lag = r.lag.median() if kind != "none" else math.nan
                cells.append(f"{_fixed(lag, 2)} / {_fixed(r.path_error.median(), 3)}")
            lines.append(f"| {kind} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def point_table(df) -> list[str]:
    point = df[df.task.isin(POINT_TASKS)]
    if point.empty:
        return []
    lines = ["## Point experiment (S-shape and LASA)", "",
             "Median [interquartile range] over skills, onsets, durations and seeds. lag: how far behind "
             "the unperturbed run after the perturbation (fraction of its duration; 1 = delayed by all of it, "
             "0 = on time); skipped: fraction of the remaining path not visited; path error and its max: "
             "distance to the demonstrated path from the onset on (fraction of the span); arrival delay "
             "in seconds.", ""]
    order = weighting_order(point)
    for kind in ["none"] + kinds_of(point):
        runs = point[point.kind == kind]
        lines += [f"### {kind}", "",
                  "| weighting | runs | lag | lag (s) | skipped | path error | path error max | arrived | arrival delay (s) |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for w in order:
            r = runs[runs.weighting == w]
            if r.empty:
                continue
            lines.append(f"| {w} | {len(r)} | {_iqr(r.lag)} | {_iqr(r.lag_s)} | {_iqr(r.skipped_fraction)} | "
                         f"{_iqr(r.path_error, 3)} | {_iqr(r.path_error_max, 3)} | {_share(r.arrived)} | "
                         f"{_iqr(r.arrival_delay)} |")
        lines.append("")
    return lines


def robot_table(df) -> list[str]:
    robot = df[df.task.isin(ROBOT_TASKS)]
    if robot.empty:
        return []
    lines = ["## Robot tasks (the WAM in Drake)", ""]
    for task in [t for t in ROBOT_TASKS if t in set(robot.task)]:
        runs = robot[robot.task == task]
        if task == "melody":
            head = ("| perturbation | weighting | runs | lag | path error max | order correct | "
                    "leave white -> reach red (s) | change (s) |")
        else:
            head = ("| perturbation | weighting | runs | lag | path error max | derailed | max rail load (N) | "
                    "max lateral deviation (mm) |")
        lines += [f"### {task}", "", head, "|" + "---|" * (head.count("|") - 1)]
        for kind in ["none"] + kinds_of(runs):
            for w in weighting_order(runs):
                r = runs[(runs.kind == kind) & (runs.weighting == w)]
                if r.empty:
                    continue
                common = f"| {kind} | {w} | {len(r)} | {_iqr(r.lag)} | {_iqr(r.path_error_max, 3)} |"
                if task == "melody":
                    lines.append(f"{common} {_share(r.order_correct)} | {_iqr(r.leave_white_to_reach_red)} | "
                                 f"{_iqr(r.interval_change)} |")
                else:
                    lines.append(f"{common} {_share(r.derailed)} | {_iqr(r.max_lateral_load)} | "
                                 f"{_iqr(1000 * r.max_lateral_deviation, 1)} |")
        lines.append("")
    return lines


def failures_table(df) -> list[str]:
    failed = df[df.status == "failed"]
    if failed.empty:
        return []
    counts = failed.error.fillna("?").str.slice(0, 160).value_counts().head(10)
    lines = ["## Failed runs", "", "| runs | error |", "|---|---|"]
    lines += [f"| {n} | {e.replace('|', '/')} |" for e, n in counts.items()]
    return lines + [""]


def make_report(out, report_dir=None) -> dict:
    """Write the figures and ``summary.md`` of the study in ``out``; returns their paths."""
    out = Path(out)
    df = load_results(out)
    report_dir = Path(report_dir) if report_dir else out / "report"
    report_dir.mkdir(parents=True, exist_ok=True)
    ok = df[df.status == "ok"]
    written = {}
    point = ok[ok.task.isin(POINT_TASKS)]
    if not point.empty:
        for kind in kinds_of(point):
            written[kind] = knob_figure(ok, kind, report_dir / f"{kind}.png")
        if (point.mechanism == "timespace").any():
            written["overview"] = overview_figure(ok, report_dir / "overview.png")
    robot = ok[ok.task.isin(ROBOT_TASKS)]
    if not robot.empty and kinds_of(robot):
        written["robot"] = robot_figure(ok, report_dir / "robot.png")
    lines = [f"# Perturbation study: {out.name}", "",
             f"{len(df)} runs ({int((df.status == 'failed').sum())} failed) of {df.skill.nunique()} skills, "
             f"{df.weighting.nunique()} weightings, {df[df.kind != 'none'].perturbation_spec.nunique()} perturbations, "
             f"{df.seed.nunique()} seeds.", ""]
    lines += [f"![{k}]({p.name})" for k, p in written.items()] + [""]
    lines += headline_table(ok) + point_table(ok) + robot_table(ok) + failures_table(df)
    summary = report_dir / "summary.md"
    summary.write_text("\n".join(lines) + "\n")
    written["summary"] = summary
    return written
