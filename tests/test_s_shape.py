"""System test of the S-shape experiment: the behaviour the paper reports (Sec. III-A, Fig. 2)."""

import numpy as np
import pytest

from hsmm_drake.scenes.s_shape import PAPER_MECHANISMS, SShapeConfig, evaluate, learn


@pytest.fixture(scope="module")
def experiment():
    config = SShapeConfig()
    skill = learn(config)
    results = {name: evaluate(skill, config, name) for name in PAPER_MECHANISMS}
    return skill, config, results


def _m(results, name):
    return results[name]["metrics"]


def test_learned_systems_keep_the_stability_guarantee_and_arrive(experiment):
    skill, config, results = experiment
    assert np.all(skill.systems.contraction_rates() <= -skill.systems.eps * (1 - 1e-9))
    for name in PAPER_MECHANISMS:
        X, _ = skill.rollout(name, n_steps=5 * config.n_samples, hold=[config.hold])
        assert np.linalg.norm(X[-1] - skill.goal) < 0.5, name


def test_without_perturbation_every_mechanism_but_thmm_draws_the_s_and_thmm_is_worst(experiment):
    skill, _, results = experiment
    span = np.linalg.norm(np.ptp(np.vstack(skill.demos), axis=0))
    rmse = {n: _m(results, n)["rmse_normal"] for n in PAPER_MECHANISMS}
    assert max(rmse, key=rmse.get) == "thmm"
    for name in PAPER_MECHANISMS:
        if name != "thmm":
            assert rmse[name] < 0.1 * span, name
            assert _m(results, name)["skipped_fraction_normal"] == 0.0, name
            assert _m(results, name)["end_distance_normal"] < 0.1 * span, name


def test_with_the_hold_time_driven_weightings_skip_and_gmm_resumes(experiment):
    _, _, results = experiment
    for name in ("thsmm", "time", "thmm"):
        assert _m(results, name)["skipped_fraction_perturbed"] > 0.3, name
    gmm = _m(results, "gmm")
    assert gmm["skipped_fraction_perturbed"] == 0.0
    assert gmm["weights_change_during_hold"] == 0.0          # GMM's weights are frozen during the hold


def test_hsmm_lies_between_gmm_and_thsmm(experiment):
    _, _, results = experiment
    gmm, hsmm, thsmm = (_m(results, n) for n in ("gmm", "hsmm", "thsmm"))
    assert gmm["skipped_fraction_perturbed"] <= hsmm["skipped_fraction_perturbed"] <= thsmm["skipped_fraction_perturbed"]
    assert gmm["path_error_perturbed"] <= hsmm["path_error_perturbed"] <= thsmm["path_error_perturbed"]
    assert hsmm["weights_change_during_hold"] > 0.1          # time goes on for the HSMM during the hold


def test_generalized_corners_reproduce_gmm_hsmm_thsmm(experiment):
    skill, config, results = experiment
    for (w1, w2), name in (((1.0, 0.0), "gmm"), ((1.0, 1.0), "hsmm"), ((0.0, 1.0), "thsmm")):
        got = evaluate(skill, config, "generalized", w1=w1, w2=w2)
        np.testing.assert_allclose(got["perturbed"][0], results[name]["perturbed"][0], atol=1e-8)


def test_occupancy_form_reproduces_the_demonstrations_better_than_the_paper_form(experiment):
    """The reason the occupancy form is the default (README)."""
    skill, _, results = experiment
    paper = SShapeConfig(form="paper")
    for name in ("hsmm", "thsmm"):
        assert _m(results, name)["rmse_normal"] < evaluate(skill, paper, name)["metrics"]["rmse_normal"]


def test_diagram_script_writes_its_outputs(tmp_path):
    import runpy
    import sys
    from pathlib import Path
    script = Path(__file__).resolve().parents[1] / "diagrams" / "s_shape.py"
    argv = sys.argv
    sys.argv = [str(script), "--out", str(tmp_path), "--grid", "2"]
    try:
        with pytest.raises(SystemExit) as stop:
            runpy.run_path(str(script), run_name="__main__")
    finally:
        sys.argv = argv
    assert stop.value.code == 0
    for name in ("fig2.png", "fig2.pdf", "sweep.png", "metrics.json", "s_shape.html", "s_shape_model.npz"):
        assert (tmp_path / name).stat().st_size > 1000, name
    html = (tmp_path / "s_shape.html").read_text()
    assert "<script" in html and "animation" in html.lower()
    assert "left to right: TIME (eq. 2)" in html or "TIME" in html      # the caption names the panels
    import json

    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert set(metrics["sweep"]) >= {"w1", "w2", "skipped_fraction_perturbed", "path_error_perturbed"}
    assert set(metrics["mechanisms"]) == {"time", "gmm", "hmm", "thmm", "hsmm", "thsmm"}
