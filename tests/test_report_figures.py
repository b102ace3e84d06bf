"""The study report's figures on the smoke study: what the tables name is drawn, every point is on
scale, and every legend entry stands for something drawn."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

pd = pytest.importorskip("pandas")
pytest.importorskip("pyarrow")

from hsmm_drake.study.engine import run_study  # noqa: E402
from hsmm_drake.study.report import knob_figure, load_results, overview_figure  # noqa: E402
from hsmm_drake.study.spec import load_study  # noqa: E402

SMOKE = Path(__file__).resolve().parents[1] / "studies" / "smoke.yaml"


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke")
    run_study(load_study(SMOKE), out, engine="serial", progress=False)
    return load_results(out)


@pytest.fixture
def figures(monkeypatch):
    """The figures the report closes, kept open for inspection."""
    kept, close = [], plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: kept.append(fig))
    yield kept
    for fig in kept:
        close(fig)


def drawn(line) -> bool:
    x, y = (np.asarray(v, float) for v in line.get_data())
    finite = np.isfinite(x) & np.isfinite(y)
    return bool(finite.any()) and (finite.sum() >= 2 or line.get_marker() not in (None, "None", "", " "))


def check_legends(fig, proxies=("one skill (median)",)):
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None:
            continue
        labelled = {line.get_label(): line for line in ax.get_lines()}
        for text in legend.get_texts():
            label = text.get_text()
            if label in proxies:
                assert any(drawn(line) for line in ax.get_lines() if line.get_label().startswith("_")), label
            elif label in labelled:
                assert drawn(labelled[label]), f"legend entry {label!r} has nothing drawn"


def check_on_scale(ax):
    low, high = ax.get_ylim()
    for line in ax.get_lines():
        y = np.asarray(line.get_ydata(), float)
        y = y[np.isfinite(y)]
        assert np.all((y >= low) & (y <= high)), f"{line.get_label()}: {y} outside {low, high}"
    for collection in ax.collections:          # error bars
        for segment in getattr(collection, "get_segments", lambda: [])():
            ys = np.asarray(segment)[:, 1]
            assert np.all((ys >= low - 1e-9) & (ys <= high + 1e-9))


def test_knob_figure_draws_gmm_and_thsmm_at_its_ends(smoke, figures, tmp_path):
    knob_figure(smoke, "hold", tmp_path / "hold.png")
    fig = figures[-1]
    lag, side, path_error, _ = fig.axes
    median = next(line for line in lag.get_lines() if line.get_label() == "median of all runs")
    assert {0.0, 0.5, 1.0} <= set(np.round(median.get_xdata(), 6))       # GMM, the knob at 0.5, tHSMM
    for ax in fig.axes:
        check_on_scale(ax)
    assert lag.get_ylim() == side.get_ylim()                              # one scale per row
    check_legends(fig)


def test_knob_figure_keeps_other_mechanisms_on_scale(smoke, figures, tmp_path):
    """With a mechanism outside the knob's family (HSMM), its median sits within the row's scale,
    however far it is from the knob's points."""
    extra = smoke[smoke.weighting == "gmm"].copy()
    extra["weighting"], extra["mechanism"], extra["knob"] = "hsmm", "hsmm", np.nan
    extra["lag"] = extra["lag"] + 5.0                                     # far off the knob's range
    knob_figure(pd.concat([smoke, extra]), "hold", tmp_path / "hold.png")
    fig = figures[-1]
    lag, side = fig.axes[:2]
    for ax in fig.axes:
        check_on_scale(ax)
    assert lag.get_ylim()[1] > extra[extra.kind == "hold"]["lag"].median()


def test_overview_draws_the_corners_and_only_what_its_legend_names(smoke, figures, tmp_path):
    overview_figure(smoke, tmp_path / "overview.png")
    fig = figures[-1]
    for ax in fig.axes:
        kinds = [line for line in ax.get_lines() if line.get_label() in ("hold", "push", "displacement")]
        assert kinds
        for line in kinds:
            assert {0.0, 0.5, 1.0} <= set(np.round(line.get_xdata(), 6))
    check_legends(fig)
    unperturbed = [line for line in fig.axes[2].get_lines() if line.get_label() == "unperturbed"]
    assert unperturbed and drawn(unperturbed[0])
