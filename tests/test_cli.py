"""The command line: subcommands found, fit from files, reproduce a model file, clear errors;
the weighting choice and the demonstration loader it rests on."""

import json
import re

import numpy as np
import pytest

from hsmm_drake.cli import commands, main
from hsmm_drake.data import load_demonstrations
from hsmm_drake.mechanism import WeightingChoice
from hsmm_drake.skill import Skill


def test_subcommands_are_found_and_documented(capsys):
    assert {"s-shape", "melody", "railway", "fit", "reproduce"} <= set(commands())
    with pytest.raises(SystemExit) as stop:
        main(["--help"])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    for name in ("s-shape", "melody", "railway", "fit", "reproduce"):
        assert name in text
    for name in ("melody", "railway", "s-shape"):
        with pytest.raises(SystemExit):
            main([name, "--help"])
        text = capsys.readouterr().out
        for option in ("--out", "--seed", "--verbose", "--weighting", "--w1", "--states", "--hold"):
            assert option in text, (name, option)


@pytest.mark.parametrize("text, name, pair, key", [
    ("thsmm", "thsmm", (0.0, 1.0), "thsmm"),
    ("GMM", "gmm", (1.0, 0.0), "gmm"),
    ("w1=1,w2=1", "hsmm", (1.0, 1.0), "hsmm"),
    ("w1=0.3, w2=1", "generalized", (0.3, 1.0), "generalized_w1=0.3_w2=1"),
    ("generalized:w1=0.5,w2=0.5,form=paper", "generalized", (0.5, 0.5), "generalized_form=paper_w1=0.5_w2=0.5"),
    ("time", "time", None, "time"),
    ("hsmm:form=paper", "hsmm", (1.0, 1.0), "hsmm_form=paper"),
])
def test_weighting_choices_parse(text, name, pair, key):
    choice = WeightingChoice.parse(text)
    assert (choice.name, choice.weights_pair, choice.key) == (name, pair, key)


def test_weighting_choice_labels_and_errors():
    assert WeightingChoice.parse("thsmm").label == "tHSMM (w1=0, w2=1)"
    assert WeightingChoice.parse("hmm").label == "HMM"
    with pytest.raises(ValueError, match="unknown weighting 'hsmmm'"):
        WeightingChoice.parse("hsmmm")
    with pytest.raises(ValueError, match="w1 must lie in"):
        WeightingChoice.parse("w1=2,w2=0")
    with pytest.raises(ValueError, match="not a number"):
        WeightingChoice.parse("w1=a,w2=0")


def _demos(n=3, T=120, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, T)
    return [np.column_stack([np.cos(np.pi * t), np.sin(np.pi * t)]) * 10 + 0.2 * rng.normal(size=2)
            for _ in range(n)]


def test_demonstrations_load_from_npy_npz_and_csv(tmp_path):
    demos = _demos()
    np.save(tmp_path / "stack.npy", np.array(demos[:2]))
    np.savez(tmp_path / "more.npz", a=demos[2], b=demos[0][:50])
    dt = 0.01
    t = np.arange(len(demos[1])) * dt
    np.savetxt(tmp_path / "one.csv", np.column_stack([t, demos[1]]), delimiter=",", header="t,x,y", comments="")
    np.savetxt(tmp_path / "plain.txt", demos[0])
    got, none = load_demonstrations([tmp_path / "stack.npy", tmp_path / "more.npz", tmp_path / "plain.txt"])
    assert none is None and len(got) == 5 and got[3].shape == (50, 2)
    timed, period = load_demonstrations([tmp_path / "one.csv"], time_column=True)
    assert period == pytest.approx(dt) and np.allclose(timed[0], demos[1])
    with pytest.raises(ValueError, match="unknown suffix"):
        load_demonstrations([tmp_path / "x.json"]) if (tmp_path / "x.json").write_text("{}") else None
    with pytest.raises(ValueError, match="different dimensions"):
        np.save(tmp_path / "three.npy", np.zeros((10, 3)))
        load_demonstrations([tmp_path / "plain.txt", tmp_path / "three.npy"])
    with pytest.raises(ValueError, match="no such file"):
        load_demonstrations([tmp_path / "missing.csv"])


def test_fit_then_reproduce_writes_a_model_a_figure_metrics_and_html(tmp_path, capsys):
    for i, demo in enumerate(_demos()):
        np.savetxt(tmp_path / f"demo{i}.csv", demo, delimiter=",")
    model = tmp_path / "skill.npz"
    files = [str(tmp_path / f"demo{i}.csv") for i in range(3)]
    assert main(["fit", *files, "--dt", "0.01", "--states", "3", "-o", str(model)]) == 0
    text = capsys.readouterr().out
    assert model.is_file() and "model:" in text
    banks = Skill.load(model).banks
    line = next((row for row in text.splitlines() if "own systems for:" in row), "")
    for name in banks:                     # each weighting's own systems, with their metric's frequency
        assert re.search(rf"\b{name}\b( \((certified|the shared ones|metric [0-9.]+/s)|,|$)", line), line
    assert bool(banks) == bool(line)
    out = tmp_path / "repro"
    assert main(["reproduce", str(model), "-w", "thsmm", "--w1", "1", "--w2", "0", "--hold", "40", "70",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "tHSMM (w1=0, w2=1)" in text and "GMM (w1=1, w2=0)" in text
    for name in ("reproduction.png", "reproduction.pdf", "metrics.json", "reproduction.html"):
        assert (out / name).stat().st_size > 500, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["weightings"]) == {"thsmm", "gmm"} and metrics["holds"] == [[40, 70]]
    assert "tHSMM" in (out / "reproduction.html").read_text()


def test_bad_input_gets_a_clear_error_and_no_traceback(tmp_path, capsys):
    assert main(["fit", str(tmp_path / "missing.csv"), "--dt", "0.01"]) == 2
    assert "missing.csv: no such file" in capsys.readouterr().err
    np.savetxt(tmp_path / "d.csv", _demos(1)[0], delimiter=",")
    assert main(["fit", str(tmp_path / "d.csv")]) == 2
    assert "--dt" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["reproduce", "m.npz", "-w", "nonsense"])
    assert "unknown weighting" in capsys.readouterr().err


def test_the_fit_summary_names_what_auto_chose_for_a_bank():
    from hsmm_drake.cli.fit import _bank_text

    assert _bank_text("gmm", {"omega": 2.0, "pinned": [3, 4]}) == "gmm (metric 2/s, pinned 3,4)"
    assert _bank_text("hmm", {"certified": True}) == "hmm (certified)"
    assert _bank_text("hsmm", {"shared_capture_factor": 2.0}) == "hsmm (the shared ones, capture x2)"


def test_the_fit_summary_says_when_the_capture_arms():
    from types import SimpleNamespace

    from hsmm_drake.cli.fit import _arming_text

    def skill(shared, banks):
        return SimpleNamespace(systems=SimpleNamespace(capture_arming=shared),
                               banks={k: SimpleNamespace(capture_arming=v) for k, v in banks.items()})

    assert _arming_text(skill(False, {"gmm": False})) is None
    assert _arming_text(skill(True, {"hmm": True, "gmm": True, "time": False})).endswith("(shared, gmm, hmm)")
