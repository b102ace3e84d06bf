"""What the command line's help and outputs say matches what it does (a new user's report)."""

import numpy as np
import pytest

from hsmm_drake.cli import build_parser, main


def help_of(name: str) -> str:
    parser = build_parser()
    sub = next(a for a in parser._actions if hasattr(a, "choices") and isinstance(a.choices, dict))
    return " ".join(sub.choices[name].format_help().split())


def test_fit_refuses_an_abbreviated_option(tmp_path, capsys):
    """``fit --out DIR`` was taken as ``--output DIR`` and wrote a file named after the folder."""
    with pytest.raises(SystemExit) as exit_info:
        main(["fit", "demo.csv", "--dt", "0.01", "--out", str(tmp_path / "folder")])
    assert exit_info.value.code == 2
    assert "--out" in capsys.readouterr().err
    assert not (tmp_path / "folder").exists()


@pytest.mark.parametrize("name", ["s-shape", "melody", "railway", "reproduce", "live"])
def test_weighting_help_names_the_knob(name):
    assert "timespace:time=L" in help_of(name)


def test_live_help_says_each_tasks_default_in_words():
    text = help_of("live")
    assert "hsmm for the s-shape; thsmm for the melody; gmm for the railway" in text


def test_time_space_figure_is_written_as_png_and_pdf(tmp_path):
    from hsmm_drake import Skill
    from hsmm_drake.scenes.knob import per_state_example, per_state_figure

    t = np.linspace(0.0, 1.0, 80)
    demos = [np.column_stack([np.cos(np.pi * t), np.sin(np.pi * t)]) * 10 + 0.05 * i for i in range(3)]
    skill = Skill.fit(demos, 0.01, n_states=6, stability="via_points", order=1)
    written = per_state_figure(per_state_example(skill), tmp_path / "time_space.png")
    assert [p.name for p in written] == ["time_space.png", "time_space.pdf"]
    assert all(p.stat().st_size > 1000 for p in written)
