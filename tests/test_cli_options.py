"""Every option of every subcommand is checked before any work starts: a bad value ends the command
with exit status 2 and one line, ``hsmm-drake <cmd>: error: ...``, naming the option.

The learning, the simulations and the study's runs are replaced by a sentinel that raises
:class:`WorkStarted`: a check that comes too late (after learning) fails the test, and each
subcommand's valid baseline must reach the sentinel (so the checks refuse only what is bad).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from hsmm_drake.cli import main

ROOT = Path(__file__).resolve().parents[1]


class WorkStarted(BaseException):
    """Raised where the command's real work would begin (not an Exception: nothing catches it)."""


def _started(*args, **kwargs):
    raise WorkStarted


@pytest.fixture(autouse=True)
def no_work(monkeypatch):
    """Learning, reproductions, live sessions and study runs all stop at the sentinel."""
    from hsmm_drake.live import session
    from hsmm_drake.scenes import robot_task, s_shape
    from hsmm_drake.skill import Skill
    from hsmm_drake.study import engine, report

    monkeypatch.setattr(robot_task, "learn", _started)
    monkeypatch.setattr(robot_task, "run", _started)
    monkeypatch.setattr(s_shape, "learn", _started)
    monkeypatch.setattr(Skill, "fit", classmethod(_started))
    monkeypatch.setattr(Skill, "rollout", _started)
    monkeypatch.setattr(session, "learn_skill", _started)
    monkeypatch.setattr(session, "LiveSession", _started)
    monkeypatch.setattr(engine, "run_study", _started)
    monkeypatch.setattr(report, "make_report", _started)


def _skill(D: int):
    from hsmm_drake.skill import Skill

    t = np.linspace(0.0, 1.0, 60)[:, None]
    base = np.hstack([np.cos(np.pi * t), np.sin(np.pi * t), t][:D])
    rng = np.random.default_rng(D)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return Skill.fit([base + 0.01 * rng.normal(size=base.shape) for _ in range(2)], 0.02, 2)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Model files (a 2-D skill of ``fit``, a 3-D skill written for the melody task), demonstrations,
    a ragged table, a file where a folder is due, a study file that is not YAML."""
    d = tmp_path_factory.mktemp("cli_options")
    paths = {"plane": _skill(2).save(d / "plane.npz", {"source": ["x.csv"]}),
             "melody": _skill(3).save(d / "melody.npz", {"task": "melody"})}
    t = np.linspace(0, 1, 40)
    np.savetxt(d / "demo.csv", np.column_stack([t, t ** 2]), delimiter=",")
    (d / "ragged.csv").write_text("1,2\n3,4\n5,6,7\n8,9\n")
    (d / "a_file").write_text("not a folder")
    (d / "bad.yaml").write_text("skills: [1, 2\nweightings: {")
    (d / "results").mkdir()
    return {**paths, "demo": d / "demo.csv", "ragged": d / "ragged.csv", "file": d / "a_file",
            "bad_yaml": d / "bad.yaml", "dir": d, "missing": d / "missing.npz"}


BASE = {
    "fit": ["{demo}", "--dt", "0.02", "-o", "{dir}/out.npz"],
    "reproduce": ["{plane}", "--out", "{dir}/repro"],
    "s-shape": ["--out", "{dir}/s"],
    "melody": ["--out", "{dir}/m"],
    "railway": ["--out", "{dir}/r"],
    "live": ["--task", "s-shape", "--out", "{dir}/l"],
    "study": [str(ROOT / "studies" / "smoke.yaml"), "--out", "{dir}/study"],
    "report": ["{dir}/results"],
}

ROBOT = [(["--states", "0"], "--states"), (["--states", "two"], "--states"),
         (["-w", "hsmmm"], "--weighting"), (["--w1", "2", "--w2", "0"], "--w1"), (["--w1", "0.5"], "--w1"),
         (["--hold", "1", "-2"], "--hold DURATION"), (["--hold", "-1", "1"], "--hold START"),
         (["--hold", "1000", "1"], "--hold"), (["--hold", "nan", "1"], "--hold START"),
         (["--hold-duration", "0"], "--hold-duration"), (["--hold-duration", "1000"], "--hold-duration"),
         (["--runs", "-1"], "--runs"), (["--processes", "0"], "--processes"),
         (["--model", "{missing}"], "--model"), (["--model", "{plane}"], "--model"),
         (["--model", "{demo}"], "--model"), (["--no-html=1"], "--no-html"),
         (["--out", "{file}"], "--out"), (["--seed", "-1"], "--seed"), (["--verbose=1"], "--verbose")]
COMMON = [(["--out", "{file}"], "--out"), (["--seed", "-1"], "--seed"), (["--seed", "x"], "--seed"),
          (["--verbose=1"], "--verbose")]

CASES = [
    # fit
    *[("fit", extra, option) for extra, option in [
        (["{missing}"], "missing.npz"), (["{ragged}"], "ragged table"),
        (["-o", "{dir}"], "--output"), (["-o", "{dir}/no/such/folder/m.npz"], "--output"),
        (["--dt", "0"], "--dt"), (["--dt", "-1"], "--dt"), (["--dt", "nan"], "--dt"), (["--dt", "x"], "--dt"),
        (["--time-column=1"], "--time-column"), (["--delimiter", ""], "--delimiter"),
        (["--states", "0"], "--states"), (["--stability", "maybe"], "--stability"),
        (["--eps", "0"], "--eps"), (["--eps", "inf"], "--eps"), (["--attractors", "none"], "--attractors"),
        (["--form", "other"], "--form"), *COMMON[1:]]],            # fit writes a file (-o), not a folder
    # reproduce
    *[("reproduce", extra, option) for extra, option in [
        (["{missing}"], "model"), (["{demo}"], "model"),
        (["-w", "nonsense"], "--weighting"), (["--w1", "2", "--w2", "0"], "--w1"), (["--w2", "1"], "--w1"),
        (["--hold", "300", "400", "--steps", "250"], "--hold"), (["--hold", "0", "5"], "--hold"),
        (["--hold", "10", "5"], "--hold"), (["--hold", "1", "x"], "--hold"),
        (["--steps", "0"], "--steps"), (["--steps", "-3"], "--steps"),
        (["--x0", "1"], "--x0"), (["--x0", "nan", "0"], "--x0"), (["--units", "m\nm"], "--units"),
        (["--no-html=1"], "--no-html"), *COMMON]],
    # s-shape
    *[("s-shape", extra, option) for extra, option in [
        (["--shape", "Oshape"], "--shape"), (["--states", "0"], "--states"), (["--samples", "1"], "--samples"),
        (["--samples", "4"], "--samples"), (["--hold", "160", "95"], "--hold"),
        (["--hold", "95", "300"], "--hold"), (["--steps", "1"], "--steps"), (["--form", "x"], "--form"),
        (["-w", "x"], "--weighting"), (["--w1", "2", "--w2", "0"], "--w1"), (["--grid", "1"], "--grid"),
        (["--grid", "-2"], "--grid"), (["--knob", "1"], "--knob"), (["--no-html=1"], "--no-html"), *COMMON]],
    # the robot tasks
    *[("melody", extra, option) for extra, option in ROBOT],
    *[("railway", extra, option) for extra, option in ROBOT + [(["--model", "{melody}"], "melody task"),
                                                               (["--scan", "-1"], "--scan")]],
    # live
    *[("live", extra, option) for extra, option in [
        (["--task", "knitting"], "--task"), (["--port", "80"], "--port"), (["-w", "x"], "--weighting"),
        (["--time", "2"], "--time"), (["-w", "gmm", "--time", "0.5"], "--time"),
        (["--model", "{missing}"], "--model"), (["--model", "{melody}"], "--model"),
        (["--task", "melody", "--model", "{plane}"], "--model"),
        (["--realtime-rate", "-1"], "--realtime-rate"), (["--duration", "0"], "--duration"),
        (["--sound", "loud"], "--sound"), (["--host", ""], "--host"), (["--host", "http://x"], "--host"),
        *COMMON]],
    # study and report
    *[("study", extra, option) for extra, option in [
        (["{missing}"], "missing.npz"), (["{bad_yaml}"], "not valid YAML"), (["--out", "{file}"], "--out"),
        (["--engine", "spark"], "--engine"), (["--scheduler", "nonsense"], "--scheduler"),
        (["--engine", "serial", "--scheduler", "tcp://h:8786"], "--scheduler"),
        (["--workers", "0"], "--workers"), (["--limit", "0"], "--limit"),
        (["--retry-failed=1"], "--retry-failed"), (["--dry-run=1"], "--dry-run"),
        (["--no-progress=1"], "--no-progress"), (["--report=1"], "--report")]],
    *[("report", extra, option) for extra, option in [
        (["{missing}"], "DIR"), (["{file}"], "DIR"), (["--out", "{file}"], "--out")]],
]


def _argv(command, extra, files):
    base = list(BASE[command])
    if extra and not extra[0].startswith("-"):        # a positional argument replaces the base's
        base = [extra[0]] + base[1:]
        extra = extra[1:]
    if "--out" in extra and "--out" in base:
        i = base.index("--out")
        del base[i:i + 2]
    return [command] + [a.format(**files) for a in base + list(extra)]


def _run(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as stop:
        code = stop.code
    return code, capsys.readouterr()


@pytest.mark.parametrize("command", sorted(BASE))
def test_valid_options_reach_the_work(command, files, capsys):
    with pytest.raises(WorkStarted):
        main(_argv(command, [], files))


def test_study_and_report_errors_have_the_prefix(files, capsys):
    code, captured = _run(["study", str(files["bad_yaml"]), "--out", str(files["dir"] / "s")], capsys)
    assert code == 2 and captured.err.startswith("hsmm-drake study: error: ")
    code, captured = _run(["report", str(files["missing"])], capsys)
    assert code == 2 and captured.err.startswith("hsmm-drake report: error: ")


@pytest.mark.parametrize(("command", "extra", "option"), CASES,
                         ids=[f"{c} {' '.join(e)}" for c, e, _ in CASES])
def test_a_bad_option_is_refused_in_one_line_before_any_work(command, extra, option, files, capsys):
    code, captured = _run(_argv(command, extra, files), capsys)
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert code == 2, (code, captured.err)
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"hsmm-drake {command}: error: "), lines[0]
    assert option.lower() in lines[0].lower(), (option, lines[0])
