"""The perturbation study: YAML validation, serial vs Dask, resumability, failures, report, CLI."""

import copy
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from hsmm_drake.study import engine
from hsmm_drake.study.cli import main_report, main_study
from hsmm_drake.study.engine import make_batches, run_study
from hsmm_drake.study.report import make_report
from hsmm_drake.study.results import ResultStore
from hsmm_drake.study.spec import StudyError, load_study, study_from_dict

SMOKE = Path(__file__).resolve().parents[1] / "studies" / "smoke.yaml"
TIMING = ["seconds"]            # measured, not computed: the only columns allowed to differ


def smoke_data() -> dict:
    return yaml.safe_load(SMOKE.read_text())


def rows(out):
    df = ResultStore(out).dataframe()
    return df.sort_values("run_id").reset_index(drop=True)


@pytest.fixture(scope="module")
def serial_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    summary = run_study(load_study(SMOKE), out, engine="serial", progress=False)
    assert (summary.total, summary.written, summary.failed, summary.learned) == (12, 12, 0, 1)
    return out


def test_smoke_study_rows(serial_out):
    df = rows(serial_out)
    assert len(df) == 12 and set(df.status) == {"ok"} and df.run_id.is_unique
    assert set(df.kind) == {"none", "hold", "push", "displacement"}
    held = df[df.kind == "hold"].set_index("weighting")
    assert held.loc["gmm", "lag"] == pytest.approx(1.0, abs=0.02)          # the GMM resumes: late by the hold
    assert held.loc["thsmm", "lag"] < 0.5 < held.loc["thsmm", "skipped_fraction"]   # tHSMM skips and catches up
    assert held.loc["timespace(0.5)", "knob"] == 0.5 and held.loc["gmm", "knob"] == 0.0
    none = df[df.kind == "none"]
    assert none.lag.isna().all() and (none.arrival_delay == 0).all() and none.arrived.all()
    assert (df.path_error > 0).all() and np.isfinite(df.end_error).all()


def test_serial_and_dask_give_identical_rows(serial_out, tmp_path):
    """Two LocalCluster worker processes; they must import this checkout's hsmm_drake (the engine
    checks it and raises otherwise)."""
    summary = run_study(load_study(SMOKE), tmp_path, engine="dask", workers=2, progress=False)
    assert summary.workers == 2 and summary.written == 12
    a, b = rows(serial_out).drop(columns=TIMING), rows(tmp_path).drop(columns=TIMING)
    assert list(a.columns) == list(b.columns)
    assert a.equals(b)
    assert (tmp_path / "models").is_dir() and len(list((tmp_path / "models").glob("*.npz"))) == 1


def test_interrupted_study_resumes_and_writes_every_run_once(tmp_path, serial_out):
    data = smoke_data()
    data["settings"] = {"runs_per_batch": 3}
    study = study_from_dict(data)
    batches = make_batches(study.runs(), 3)
    assert len(batches) == 5 and sum(map(len, batches)) == 12      # a knob run counts 1.5
    first_two = len(batches[0]) + len(batches[1])
    shutil.copytree(serial_out / "models", tmp_path / "models")         # learned once: load, not re-learn

    def interrupt(batch_rows, summary):
        if summary.batches == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(study, tmp_path, engine="serial", progress=False, on_batch=interrupt)
    assert len(rows(tmp_path)) == first_two
    (tmp_path / "results" / ".part-leftover.tmp").write_bytes(b"half a file")   # a write cut short
    second = run_study(study, tmp_path, engine="serial", progress=False)
    assert (second.skipped, second.written, second.learned) == (first_two, 12 - first_two, 0)
    df = rows(tmp_path)
    assert len(df) == 12 and df.run_id.is_unique and set(df.run_id) == {r.run_id for r in study.runs()}
    pd_serial = rows(serial_out).drop(columns=TIMING)
    assert df.drop(columns=TIMING).equals(pd_serial)          # batches of 3 or 12: the same rows
    third = run_study(study, tmp_path, engine="serial", progress=False)
    assert (third.written, third.skipped) == (0, 12)


def test_a_failed_run_is_recorded_and_the_study_goes_on(tmp_path, serial_out):
    data = smoke_data()
    data["weightings"] = ["gmm"]
    data["perturbations"] = [{"kind": "hold", "onset": 0.47, "duration": 0.33},
                             {"kind": "hold", "name": "too_late", "onset": 1e4, "duration": 1.0, "unit": "s"}]
    shutil.copytree(serial_out / "models", tmp_path / "models")
    summary = run_study(study_from_dict(data), tmp_path, engine="serial", progress=False)
    assert (summary.written, summary.failed) == (2, 1)
    df = rows(tmp_path).set_index("perturbation")
    assert df.loc["hold", "status"] == "ok"
    assert df.loc["too_late", "status"] == "failed" and "ends before the perturbation" in df.loc["too_late", "error"]
    again = run_study(study_from_dict(data), tmp_path, engine="serial", progress=False, retry_failed=True)
    assert (again.written, again.failed) == (1, 1) and len(rows(tmp_path)) == 2


def test_a_skill_that_cannot_be_learned_fails_its_runs(tmp_path):
    data = smoke_data()
    data["skills"][0]["n_samples"] = 10
    data["skills"][0]["n_states"] = 12               # more states than samples
    data["perturbations"] = data["perturbations"][:2]
    summary = run_study(study_from_dict(data), tmp_path, engine="serial", progress=False)
    df = rows(tmp_path)
    assert summary.failed == len(df) == 6 and df.error.str.contains("learning skill 'lasa/Sshape' failed").all()


def test_report(serial_out, tmp_path):
    written = make_report(serial_out, tmp_path)
    assert {"hold", "push", "displacement", "overview", "summary"} <= set(written)
    text = written["summary"].read_text()
    assert "### hold" in text and "| gmm | 1 |" in text and "timespace(0.5)" in text
    assert main_report([str(serial_out), "--out", str(tmp_path / "again")]) == 0
    assert main_report([str(tmp_path / "nothing")]) == 2


def test_cli(tmp_path, capsys):
    assert main_study([str(SMOKE), "--out", str(tmp_path), "--dry-run"]) == 0
    assert "12 to run in 1 batches of 1 skills" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    data = smoke_data()
    data["perturbations"][1]["onset"] = [0.2, -0.3]
    bad.write_text(yaml.safe_dump(data))
    assert main_study([str(bad), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml" in err and "perturbations[1](onset=-0.3).onset: must be >= 0" in err


def _with(path, value):
    data = smoke_data()
    target = data
    for key in path[:-1]:
        target = target[key]
    if value is KeyError:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return data


@pytest.mark.parametrize("path, value, message", [
    (("skils",), [], r"top level: unknown field 'skils'"),
    (("skills",), [], r"skills: must be a non-empty list"),
    (("skills", 0, "task"), "juggling", r"skills\[0\]\.task: must be one of s_shape, lasa"),
    (("skills", 0, "shapes"), ["Sshape", "Sshap"], r"skills\[0\]\.shapes\[1\]: unknown LASA shape 'Sshap'"),
    (("skills", 0, "n_states"), 0, r"skills\[0\]\.n_states: must be an integer >= 1"),
    (("skills", 0, "stability"), "maybe", r"skills\[0\]\.stability"),
    (("skills", 0), {"task": "s_shape", "options": {"n_state": 4}}, r"skills\[0\]\.options: unknown field 'n_state'"),
    (("skills", 0), {"task": "melody", "options": {"n_states": "many"}}, r"skills\[0\]\.options\.n_states: expected a int"),
    (("weightings", 1), "thsmmm", r"weightings\[1\]\.name: must be one of"),
    (("weightings", 2), {"name": "timespace"}, r"weightings\[2\]: the 'timespace' weighting needs 'time'"),
    (("weightings", 2), {"name": "timespace", "time": 1.5}, r"weightings\[2\]\.time: must be a number in \[0, 1\]"),
    (("weightings", 2), {"name": "gmm", "w1": 1}, r"weightings\[2\]: unknown option 'w1' of the 'gmm' weighting"),
    (("weightings", 2), {"name": "timespace", "grid": {"time": 0.3}}, r"weightings\[2\]\.grid\.time: must be a non-empty list"),
    (("weightings", 2), "gmm", r"weightings: 'gmm' appears twice"),
    (("perturbations", 1, "kind"), "poke", r"perturbations\[1\]\.kind: must be one of"),
    (("perturbations", 2, "distance"), -1, r"perturbations\[2\]\.distance: must be >= 0"),
    (("perturbations", 2, "colour"), "red", r"perturbations\[2\]: unknown field 'colour'"),
    (("perturbations", 1, "duration"), 1.5, r"perturbations\[1\] \(onset 0.47, duration 1.5\).*settings\.horizon"),
    (("seeds",), [0, 0], r"seeds: \[0, 0\] repeats a seed"),
    (("seeds",), [-1], r"seeds\[0\]: must be an integer >= 0"),
    (("settings",), {"horizon": -1}, r"settings\.horizon: must be"),
    (("settings",), {"runs_per_batch": 2.5}, r"settings\.runs_per_batch: must be an integer"),
    (("settings",), {"horizon": 2, "speed": 3}, r"settings: unknown field 'speed'"),
])
def test_yaml_validation_names_the_field(tmp_path, path, value, message):
    f = tmp_path / "study.yaml"
    f.write_text(yaml.safe_dump(_with(path, copy.deepcopy(value))))
    with pytest.raises(StudyError, match=message) as info:
        load_study(f)
    assert str(info.value).startswith(str(f))


def test_default_studies_load():
    root = SMOKE.parent
    study = load_study(root / "perturbations.yaml")
    assert (len(study.skills), len(study.weightings), len(study.perturbations)) == (31, 18, 37)
    assert len(study.runs()) == 20646 and len({r.run_id for r in study.runs()}) == 20646
    robot = load_study(root / "robot.yaml")
    assert {s.task for s in robot.skills} == {"melody", "railway"}


def test_run_ids_follow_what_determines_a_run():
    a, b = study_from_dict(smoke_data()), study_from_dict(dict(smoke_data(), name="other"))
    assert [r.run_id for r in a.runs()] == [r.run_id for r in b.runs()]        # the name is not part of a run
    c = study_from_dict(dict(smoke_data(), settings={"horizon": 2.5}))
    assert not {r.run_id for r in a.runs()} & {r.run_id for r in c.runs()}
    d = study_from_dict(dict(smoke_data(), settings={"runs_per_batch": 5}))     # batching is not
    assert [r.run_id for r in a.runs()] == [r.run_id for r in d.runs()]


def test_engine_arguments(tmp_path):
    study = study_from_dict(smoke_data())
    with pytest.raises(ValueError, match="unknown engine"):
        run_study(study, tmp_path, engine="spark")
    with pytest.raises(ValueError, match="needs the dask engine"):
        run_study(study, tmp_path, engine="serial", scheduler="tcp://localhost:8786")
    with engine._locked(tmp_path):
        with pytest.raises(RuntimeError, match="another study is writing"):
            run_study(study, tmp_path, engine="serial", progress=False)
