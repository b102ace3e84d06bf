"""Skills that always arrive (hsmm_drake.skill.Skill): certificates, via points, rollouts, goals, files."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsmm_drake.data import load_lasa
from hsmm_drake.learning.lyapunov import estimate_lyapunov_matrix
from hsmm_drake.learning.stable_ds import LinearSystems, fit_stable_linear_systems
from hsmm_drake.scenes.s_shape import reproduce
from hsmm_drake.skill import Skill, rotation_between

MECHANISMS = ("time", "gmm", "hmm", "thmm", "hsmm", "thsmm")
BENCHMARKS = Path(__file__).resolve().parent / "benchmarks"


def _fit(shape, stability, **kwargs):
    demos, dt = load_lasa(shape, 200)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)       # EM at its iteration cap
        kwargs = {"n_states": 6, "order": 1, **kwargs}    # the first-order formulations
        return Skill.fit(demos, dt, stability=stability, **kwargs)


@pytest.fixture(scope="module")
def certified():
    return _fit("Angle", "certified")


@pytest.fixture(scope="module")
def via_points():
    return _fit("BendedLine", "via_points")


# -- the certificate ------------------------------------------------------------------------------


def test_certificate_is_verified_from_eigenvalues(certified):
    sy = certified.systems
    assert sy.certified and certified.stability == "certified"
    assert np.all(np.linalg.eigvalsh(sy.lyapunov) > 0)
    assert np.all(sy.contraction_rates() <= -sy.eps * (1 - 1e-6))
    assert np.all(sy.step_norms() <= 1 - 0.5 * sy.step * sy.eps)
    np.testing.assert_allclose(np.einsum("kij,j->ki", sy.A, certified.goal) + sy.b, 0.0, atol=1e-9)
    # Angle's demonstrations descend one quadratic V: the estimate finds it
    assert certified.fit_report["lyapunov_exists"]


def test_lyapunov_function_decreases_for_any_convex_weights(certified):
    sy = certified.systems
    rng = np.random.default_rng(0)
    X = certified.goal + 40.0 * rng.normal(size=(2000, 2))
    H = rng.dirichlet(np.full(sy.n_systems, 0.3), size=2000)
    e = X - certified.goal
    V = np.einsum("ni,ij,nj->n", e, sy.lyapunov, e)
    assert np.all(sy.lyapunov_derivative(X, H) <= -2 * sy.eps * V * (1 - 1e-6))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), switch=st.integers(1, 20), scale=st.floats(0.1, 1e3))
def test_any_weight_sequence_converges_under_the_euler_step(certified, seed, switch, scale):
    """Adversarial weights (random convex, switched every few steps) with the rollout's Euler step:
    V contracts by at least 1 - step eps / 2 per step, from any start."""
    sy = certified.systems
    rng = np.random.default_rng(seed)
    x = certified.goal + scale * rng.normal(size=2)
    e = x - certified.goal
    V = e @ sy.lyapunov @ e
    rate = (1 - 0.5 * sy.step * sy.eps) ** 2
    for n in range(200):
        if n % switch == 0:
            h = rng.dirichlet(np.full(sy.n_systems, 0.2))
        x = x + sy.step * sy.velocity_one(x, h)
        e = x - certified.goal
        V_next = e @ sy.lyapunov @ e
        assert V_next <= rate * V * (1 + 1e-9) + 1e-300
        V = V_next


def test_every_mechanism_and_a_hold_arrive_with_a_certificate(certified):
    for name in MECHANISMS + ("generalized",):
        options = {"w1": 0.3, "w2": 0.6} if name == "generalized" else {}
        X, _ = certified.rollout(certified.weighting(name, **options), n_steps=1200, hold=[(50, 200)])
        assert np.linalg.norm(X[-1] - certified.goal) < 1e-3, name


def test_lyapunov_estimate_reports_data_that_no_quadratic_v_descends():
    t = np.linspace(0, 1, 200)
    s = 1 + np.sin(np.pi * t) - t              # out along a ray and back: V = s^2 u'Pu grows, for any P
    away = np.column_stack([s, 0.5 * s])
    estimate = estimate_lyapunov_matrix(away, np.gradient(away, t, axis=0), np.zeros(2))
    assert not estimate.exists and estimate.violation_fraction > 0.3
    line = np.column_stack([1 - t, 2 * (1 - t)])
    assert estimate_lyapunov_matrix(line, np.gradient(line, t, axis=0), np.zeros(2)).exists


# -- via points -----------------------------------------------------------------------------------


def test_via_point_systems_pin_the_last_attractor_to_the_goal(via_points):
    sy = via_points.systems
    assert not sy.certified and via_points.stability == "via_points"
    np.testing.assert_allclose(sy.A[-1] @ via_points.goal + sy.b[-1], 0.0, atol=1e-9)
    assert np.all(sy.contraction_rates() <= -sy.eps * (1 - 1e-6))
    assert np.all(sy.step_norms() <= 1 - 0.5 * sy.step * sy.eps)
    np.testing.assert_allclose(via_points.goal, np.mean([x[-1] for x in via_points.demos], axis=0))


def test_capture_hands_over_to_the_last_system_near_the_goal(via_points):
    sy = via_points.systems
    r, g, K = sy.capture_radius, via_points.goal, sy.n_systems
    h = np.full(K, 1.0 / K)
    np.testing.assert_array_equal(sy.blend_weights(g + [r, 0.0], h.copy()), h)
    np.testing.assert_array_equal(sy.blend_weights(g + [0.0, 0.4 * r], h.copy()), np.eye(K)[-1])
    mid = sy.blend_weights(g + [0.75 * r, 0.0], h.copy())
    np.testing.assert_allclose(mid, 0.5 * h + 0.5 * np.eye(K)[-1])


@pytest.mark.parametrize("name", MECHANISMS)
def test_every_mechanism_arrives_with_via_points(via_points, name):
    for demo in via_points.demos[:3]:
        X, _ = via_points.rollout(name, demo[0], 5 * len(demo), hold=[(60, 120)])
        assert np.linalg.norm(X[-1] - via_points.goal) < 0.5


# -- rollout = the Drake diagram ----------------------------------------------------------------


@pytest.mark.parametrize("name", MECHANISMS)
@pytest.mark.parametrize("fixture", ["certified", "via_points"])
def test_rollout_equals_the_drake_diagram_step_for_step(request, fixture, name):
    skill = request.getfixturevalue(fixture)
    X, H = reproduce(skill, skill.weighting(name), 260, [(95, 160)])
    Xn, Hn = skill.rollout(name, n_steps=260, hold=[(95, 160)])
    np.testing.assert_array_equal(Xn, X)
    np.testing.assert_array_equal(Hn, H)


def test_the_policy_diagram_has_the_documented_ports(certified):
    policy = certified.policy("hsmm")
    assert policy.GetInputPort("position").size() == 2
    assert policy.GetOutputPort("velocity_command").size() == 2
    assert policy.GetOutputPort("weights").size() == certified.n_states


# -- goals, files, fitting choices ------------------------------------------------------------------


@pytest.mark.parametrize("fixture", ["certified", "via_points"])
def test_a_moved_goal_is_reached_by_every_mechanism_and_keeps_the_guarantees(request, fixture):
    skill = request.getfixturevalue(fixture)
    span = np.ptp(np.vstack(skill.demos), axis=0)
    goal = skill.goal + 0.1 * span
    moved = skill.with_goal(goal)
    np.testing.assert_allclose(moved.goal, goal)
    np.testing.assert_allclose(moved.systems.contraction_rates(), skill.systems.contraction_rates(), atol=1e-9)
    if skill.systems.certified:
        rates = moved.systems.lyapunov_derivative(goal + [[3.0, -2.0]], np.full((1, skill.n_states), 1 / skill.n_states))
        assert rates[0] < 0
    for name in MECHANISMS:
        X, _ = moved.rollout(name, n_steps=1000)
        assert np.linalg.norm(X[-1] - goal) < 0.5, name


def test_moved_skill_is_the_image_of_the_original():
    rng = np.random.default_rng(3)
    for D in (1, 2, 3):
        u, v = rng.normal(size=D), rng.normal(size=D)
        R = rotation_between(u, v)
        np.testing.assert_allclose(R @ R.T, np.eye(D), atol=1e-12)
        np.testing.assert_allclose(R @ (u / np.linalg.norm(u)), v / np.linalg.norm(v), atol=1e-12)
    np.testing.assert_allclose(rotation_between([1.0, 0], [-1.0, 0]) @ [1.0, 0], [-1.0, 0], atol=1e-12)


def test_save_and_load_give_the_same_reproduction(tmp_path, certified, via_points):
    for skill in (certified, via_points):
        path = skill.save(tmp_path / f"{skill.stability}.npz")
        loaded = Skill.load(path)
        assert loaded.stability == skill.stability and loaded.systems.certified == skill.systems.certified
        np.testing.assert_array_equal(loaded.rollout("hsmm")[0], skill.rollout("hsmm")[0])


def test_fit_accepts_demonstrations_of_any_lengths_and_auto_reports_its_choice():
    demos, dt = load_lasa("Sine", 200)
    uneven = [demos[0], demos[1][::2], demos[2][:150], np.repeat(demos[3], 2, axis=0)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        skill = Skill.fit(uneven, dt, 6)
    report = skill.fit_report
    assert report["chosen"] == skill.stability in ("certified", "via_points")
    assert set(report["training_rmse"]) == {"certified", "via_points"}
    assert skill.n_steps == round(np.mean([len(x) for x in uneven]))


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"stability": "safe"}, "unknown stability 'safe'"),
    ({"attractors": "mid"}, "unknown attractors 'mid'"),
    ({"form": "x"}, "unknown HSMM form"),
])
def test_fit_rejects_unknown_options(kwargs, match):
    demos, dt = load_lasa("Line", 50)
    with pytest.raises(ValueError, match=match):
        Skill.fit(demos, dt, **kwargs)


def test_fit_and_rollout_name_bad_input(certified):
    demos, dt = load_lasa("Line", 50)
    with pytest.raises(ValueError, match="dt must be"):
        Skill.fit(demos, -1.0)
    with pytest.raises(ValueError, match="fewer than 2 samples"):
        Skill.fit([demos[0], demos[1][:1]], dt, n_states=1)
    with pytest.raises(ValueError, match="hold interval must have last >= first"):
        certified.rollout("gmm", hold=[(10, 5)])
    with pytest.raises(ValueError, match=r"x0 must have shape \(2,\)"):
        certified.rollout("gmm", x0=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="n_steps must be an integer"):
        certified.rollout("gmm", n_steps=0)


def test_stable_fit_rejects_a_metric_without_a_shared_target():
    rng = np.random.default_rng(1)
    X, H = rng.normal(size=(50, 2)), rng.dirichlet(np.ones(2), size=50)
    with pytest.raises(ValueError, match="shared target"):
        fit_stable_linear_systems(X, -X, H, lyapunov=np.eye(2), target=[None, np.zeros(2)])
    with pytest.raises(ValueError, match="positive definite"):
        fit_stable_linear_systems(X, -X, H, lyapunov=-np.eye(2), target=np.zeros(2))
    with pytest.raises(ValueError, match="step \\* eps"):
        fit_stable_linear_systems(X, -X, H, eps=2.0, step=0.5)
    fit = fit_stable_linear_systems(X, -X, H, target=[None, np.zeros(2)], capture_radius=0.1, step=0.05)
    assert isinstance(fit, LinearSystems) and fit.goal is not None and fit.lyapunov is None


# -- the benchmark's own protocol, on two shapes ----------------------------------------------------


@pytest.mark.parametrize("shape", ["Angle", "BendedLine"])
def test_lasa_protocol_targets_on_two_shapes(shape):
    sys.path.insert(0, str(BENCHMARKS))
    try:
        from bench_lasa import evaluate_shape
    finally:
        sys.path.remove(str(BENCHMARKS))
    result = evaluate_shape((shape, "auto", {"n_states": 6}))
    dmp = result["mechanisms"]["dmp"]["rmse"]
    for name, m in result["mechanisms"].items():
        if name in ("dmp", "promp", "gmr"):
            assert np.isfinite(m["rmse"]) and m["rmse"] > 0, name
            continue
        assert m["arrive_start"] == m["arrive_start_of"] and m["arrive_hold"] == m["arrive_hold_of"], name
        assert m["end_distance_max"] < 0.5 and m["settled"] and not m["cycling"], name
        assert m["moved_goal_end_distance_max"] < 0.5, name
    for name in ("hsmm", "thsmm"):
        assert result["mechanisms"][name]["rmse"] < 2 * dmp, name


def test_the_benchmark_letters_are_drawn_from_rest_to_rest():
    sys.path.insert(0, str(BENCHMARKS))
    try:
        from _letters import NAMES, make_letter
    finally:
        sys.path.remove(str(BENCHMARKS))
    for name in NAMES:
        demos, dt = make_letter(name, n_demos=3)
        again, _ = make_letter(name, n_demos=3)
        assert dt == 0.01 and len(demos) == 3 and all(x.shape == (200, 2) for x in demos), name
        assert all(np.array_equal(x, y) for x, y in zip(demos, again)), name
        for x in demos:
            speed = np.linalg.norm(np.diff(x, axis=0), axis=1) / dt
            assert np.abs(x).max() < 12.0 and speed[[0, -1]].max() < 0.05 * speed.max(), name
    with pytest.raises(ValueError, match="unknown letter 'Q'"):
        make_letter("Q")
