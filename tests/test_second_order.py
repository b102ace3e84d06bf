"""Second-order skills (the paper's footnote 1) and the failure classes of handwriting nobody tuned on.

Small sizes: 4 demonstrations of 100 samples (dt = 0.02 s) of the test shapes of hsmm_drake.shapes.
"""

import numpy as np
import pytest

from hsmm_drake.learning.second_order import fit_second_order_systems, metric_frequency, reference_metric, state_of
from hsmm_drake.learning.stable_ds import contraction_rates, euler_norms
from hsmm_drake.metrics import resampled_rmse
from hsmm_drake.shapes import SHAPES, make_shape
from hsmm_drake.skill import Skill


@pytest.fixture(scope="module")
def skills():
    out = {}
    for name in ("stem", "loop", "crossing"):
        demos, dt = make_shape(name, n_demos=4, n_samples=100, dt=0.02)
        out[name] = (demos, Skill.fit(demos, dt, 6, order=2))
    return out


def span(demos):
    return float(np.linalg.norm(np.ptp(np.vstack(demos), axis=0)))


def test_shapes_are_validated_and_deterministic():
    a, dt = make_shape("stem", n_demos=3, n_samples=50, seed=4)
    b, _ = make_shape("stem", n_demos=3, n_samples=50, seed=4)
    assert dt == 0.01 and len(a) == 3 and all(x.shape == (50, 2) for x in a)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    for name in SHAPES:
        demos, _ = make_shape(name, n_demos=2, n_samples=40)
        for x in demos:                      # each demonstration starts and ends at rest
            v = np.gradient(x, axis=0)
            assert np.linalg.norm(v[0]) < 1e-2 * span(demos) and np.linalg.norm(v[-1]) < 1e-2 * span(demos)
    with pytest.raises(ValueError, match="unknown test shape 'zigzag'"):
        make_shape("zigzag")
    with pytest.raises(ValueError, match="n_samples"):
        make_shape("loop", n_samples=3)


def test_the_stem_is_retraced():
    """The stem goes up and comes back down the same line: the first pass and the way back
    overlap (what a first-order field on position cannot follow with position-only weights)."""
    demos, _ = make_shape("stem", n_demos=1, n_samples=200)
    x = demos[0]
    top = int(np.argmax(x[:, 1]))
    assert np.ptp(x[:top, 0]) < 1.0 and np.ptp(x[top:top + 60, 0]) < 1.5   # both passes on one line
    assert x[top, 1] - x[top + 60, 1] > 0.6 * (x[top, 1] - x[0, 1])


def test_second_order_systems_contract_in_their_metric_and_keep_their_structure(skills):
    demos, skill = skills["stem"]
    sy = skill.systems
    D = 2
    assert sy.order == 2 and sy.n_dims == 4 and sy.metric is not None
    np.testing.assert_array_equal(sy.A[:, :D, :D], 0.0)
    np.testing.assert_array_equal(sy.A[:, :D, D:], np.broadcast_to(np.eye(D), (sy.n_systems, D, D)))
    np.testing.assert_array_equal(sy.b[:, :D], 0.0)
    assert np.all(contraction_rates(sy.A, sy.metric) <= -sy.eps * (1 - 1e-5))
    assert np.all(euler_norms(sy.A, skill.dt, sy.metric) <= 1 - 0.5 * skill.dt * sy.eps)
    goal = np.concatenate([skill.goal, np.zeros(D)])             # the last system rests at the goal
    np.testing.assert_allclose(sy.A[-1] @ goal + sy.b[-1], 0.0, atol=1e-9 * (1 + np.abs(sy.b).max()))


def test_reference_metric_is_a_lyapunov_matrix_of_its_oscillator():
    for omega, scale in ((2.0, 1.0), (7.5, 30.0)):
        P, rate = reference_metric(2, omega, scale)
        F0 = np.array([[0.0, 1.0], [-omega ** 2, -2 * omega]])
        F = np.kron(F0, np.eye(2))
        assert np.all(np.linalg.eigvalsh(P) > 0) and rate < 0
        np.testing.assert_allclose(contraction_rates(F[None], P)[0], rate, rtol=1e-9)


def test_certified_second_order_blend_decreases_V_for_any_convex_weights():
    """A literal check of the certificate: V = (z - z*)^T P (z - z*) decreases along
    sum_i h_i (F_i z + c_i) at random states, for random convex weights."""
    demos, dt = make_shape("hook", n_demos=3, n_samples=80, dt=0.025)
    states = [state_of(x, dt) for x in demos]
    acc = [np.gradient(z[:, 2:], dt, axis=0) for z in states]
    K = 3
    weights = [np.repeat(np.eye(K), [27, 27, 26], axis=0) for _ in demos]
    goal = np.mean([x[-1] for x in demos], axis=0)
    sy = fit_second_order_systems(states, acc, weights, duration=2.0, eps=0.2, target=goal, certified=True, step=dt)
    assert sy.certified and np.allclose(sy.lyapunov, sy.metric)
    rng = np.random.default_rng(0)
    zstar = np.concatenate([goal, np.zeros(2)])
    for _ in range(500):
        z = zstar + rng.normal(scale=[10, 10, 30, 30])
        h = rng.dirichlet(np.ones(K))
        zdot = sum(h[i] * (sy.A[i] @ z + sy.b[i]) for i in range(K))
        e = z - zstar
        V, Vdot = e @ sy.lyapunov @ e, 2 * e @ sy.lyapunov @ zdot
        assert Vdot <= -2 * sy.eps * V * (1 - 1e-6)


@pytest.mark.parametrize("mechanism", ["thsmm", "gmm", "hsmm", "time"])
def test_second_order_rollout_equals_the_drake_diagram_with_a_hold(skills, mechanism):
    from hsmm_drake.scenes.s_shape import reproduce

    _, skill = skills["crossing"]
    X, H = skill.rollout(mechanism, None, 140, hold=[(30, 70)])
    Xd, Hd = reproduce(skill, skill.weighting(mechanism), 140, hold=[(30, 70)])
    np.testing.assert_allclose(Xd, X, atol=1e-12)
    np.testing.assert_allclose(Hd, H, atol=1e-12)
    np.testing.assert_array_equal(X[30:71], np.broadcast_to(X[30], (41, 2)))     # held still


def test_policy_ports_of_a_second_order_skill(skills):
    _, skill = skills["loop"]
    policy = skill.policy("thsmm")
    assert [policy.get_input_port(i).get_name() for i in range(policy.num_input_ports())] == ["position", "velocity"]
    assert {policy.get_output_port(i).get_name() for i in range(policy.num_output_ports())} == \
        {"acceleration_command", "weights"}
    ctx = policy.CreateDefaultContext()
    x, v = skill.start + 0.5, np.array([1.0, -2.0])
    policy.GetInputPort("position").FixValue(ctx, x)
    policy.GetInputPort("velocity").FixValue(ctx, v)
    h = policy.GetOutputPort("weights").Eval(ctx)
    z = np.concatenate([x, v])
    expected = skill.systems.velocity(z, h)[2:]
    np.testing.assert_allclose(policy.GetOutputPort("acceleration_command").Eval(ctx), expected, atol=1e-12)


def test_a_second_order_model_file_round_trips_and_a_broken_structure_is_refused(skills, tmp_path):
    from hsmm_drake.io import ModelFileError

    _, skill = skills["stem"]
    path = skill.save(tmp_path / "stem.npz")
    loaded = Skill.load(path)
    assert loaded.order == 2 and np.array_equal(loaded.time_centres, skill.time_centres)
    for m in ("time", "hsmm", "gmm"):
        np.testing.assert_array_equal(loaded.rollout(m)[0], skill.rollout(m)[0])
    with np.load(path) as f:
        entries = dict(f)
    entries["systems_A"] = entries["systems_A"].copy()
    entries["systems_A"][0, 0, 2] = 0.5                      # no longer xdot = v
    np.savez(tmp_path / "broken.npz", **entries)
    with pytest.raises(ModelFileError, match=r"\[0, I\]"):
        Skill.load(tmp_path / "broken.npz")


# -- the failure classes (issue 20), each as a test that the first implementation failed ----------

def test_retraced_stroke_goes_up_and_comes_back_down(skills):
    """Class 1: the second-order HSMM and tHSMM climb the stem and come back down the same line."""
    demos, skill = skills["stem"]
    top = np.mean([x[:, 1].max() for x in demos])
    for m in ("hsmm", "thsmm"):
        X, _ = skill.rollout(m, demos[0][0], len(demos[0]))
        assert X[:, 1].max() >= top - 0.1 * span(demos)
        assert resampled_rmse(X, demos[0]) <= 0.08 * span(demos)


def test_closed_shape_auto_keeps_a_skill_that_moves(skills):
    """Class 2: the loop starts next to its goal; auto must not keep a skill that stays put."""
    demos, skill = skills["loop"]
    assert skill.fit_report["travel_ratio"][skill.stability] >= 0.6
    assert skill.stability == "via_points"          # the certified one stays put
    assert skill.fit_report["travel_ratio"]["certified"] < 0.6
    for m in ("time", "hsmm", "thsmm"):
        X, _ = skill.rollout(m, demos[0][0], len(demos[0]))
        travelled = np.sum(np.linalg.norm(np.diff(X, axis=0), axis=1))
        assert travelled >= 0.8 * np.sum(np.linalg.norm(np.diff(demos[0], axis=0), axis=1))


def test_closed_shape_first_order_auto_also_moves():
    demos, dt = make_shape("loop", n_demos=4, n_samples=100, dt=0.02)
    skill = Skill.fit(demos, dt, 6, order=1)
    assert skill.stability == "via_points" and skill.fit_report["travel_ratio"]["via_points"] >= 0.6


def test_no_timing_lag_on_the_closed_shape(skills):
    """Class 4: the time-driven reproduction of the loop keeps to the demonstrated timing."""
    demos, skill = skills["loop"]
    for m in ("time", "thsmm"):
        X, _ = skill.rollout(m, demos[0][0], len(demos[0]))
        assert resampled_rmse(X, demos[0]) <= 0.05 * span(demos)


def test_crossing_path_crosses_itself(skills):
    demos, skill = skills["crossing"]
    X, _ = skill.rollout("thsmm", demos[0][0], len(demos[0]))
    assert _self_crossings(X) >= 1 and resampled_rmse(X, demos[0]) <= 0.06 * span(demos)


def test_time_driven_mechanisms_arrive_after_a_hold_of_a_third(skills):
    """Class 5: after a hold of a third of the movement, TIME, tHSMM and HSMM are within 1 % of the
    span from the goal by 3 x the movement's length."""
    for demos, skill in skills.values():
        T = skill.n_steps
        for m in ("time", "thsmm", "hsmm"):
            X, _ = skill.rollout(m, None, 3 * T, hold=[(T // 3, 2 * T // 3)])
            assert np.linalg.norm(X[-1] - skill.goal) <= 0.01 * span(demos), (m, skill.stability)


def test_time_kernels_follow_the_learned_occupancy(skills):
    from hsmm_drake.skill import state_timing

    demos, skill = skills["stem"]
    H = [np.repeat(np.eye(3), [10, 30, 20], axis=0)]
    centres, widths = state_timing(H)
    np.testing.assert_allclose(centres, [5.5, 25.5, 50.5])
    np.testing.assert_allclose(widths, [5.0, 15.0, 10.0])
    w = skill.weighting("time")
    np.testing.assert_allclose(w.centres, skill.time_centres)
    assert np.all(np.diff(skill.time_centres) > 0)


def test_n_states_auto_stops_where_reproduction_stops_improving():
    demos, dt = make_shape("hook", n_demos=4, n_samples=80, dt=0.025)
    skill = Skill.fit(demos, dt, "auto", candidates=(3, 4, 5, 6, 7), order=1)
    table = skill.fit_report["n_states_table"]
    tried = [row["n_states"] for row in table]
    assert tried == [3, 4, 5, 6, 7][:len(tried)] and skill.n_states in tried
    best = min(table, key=lambda r: r.get("rmse", np.inf))
    # the search's best, unless it did not arrive and another candidate did
    assert skill.fit_report.get("n_states_searched", skill.n_states) == best["n_states"]
    scores = [r["rmse"] for r in table]
    # the search went on until two candidates in a row improved on the best by less than 5 %
    stale = [b >= 0.95 * min(scores[:i + 1]) for i, b in enumerate(scores[1:])]
    assert not any(a and b for a, b in zip(stale[:-2], stale[1:-1]))
    assert len(tried) == 5 or stale[-2:] == [True, True]
    with pytest.raises(ValueError, match="n_states must be an integer or one of auto"):
        Skill.fit(demos, dt, "many")


@pytest.mark.parametrize("D, omega, scale", [(1, 0.3, 1.0), (2, 7.3, 2.5), (3, 120.0, 1e-3)])
def test_metric_frequency_inverts_the_reference_metric(D, omega, scale):
    P, _ = reference_metric(D, omega, scale)
    assert metric_frequency(P, D) == pytest.approx(omega, rel=1e-12)


def test_omega_fixes_the_metric_and_is_validated():
    demos, dt = make_shape("hook", n_demos=3, n_samples=60, dt=0.03)
    duration = 59 * dt
    skill = Skill.fit(demos, dt, 4, order=2, omega=6.0 / duration, stability="via_points")
    assert skill.fit_report["omega"] == pytest.approx(6.0 / duration)
    assert metric_frequency(skill.systems.metric, 2) == pytest.approx(6.0 / duration)
    searched = Skill.fit(demos, dt, "auto", candidates=(3, 4), order=2, stability="via_points")
    assert searched.fit_report["omega"] > 0
    with pytest.raises(ValueError, match="omega must be a finite number > 0"):
        Skill.fit(demos, dt, 4, order=2, omega=-1.0)
    with pytest.raises(ValueError, match="omega is the second-order metric's frequency: it needs order=2"):
        Skill.fit(demos, dt, 4, order=1, omega=3.0)


def test_the_default_order_falls_back_to_the_first_where_the_second_cannot_be_learned():
    """Two demonstrations of 12 samples at dt = 0.05 s: no contracting second-order systems fit
    them, so the default learns a first-order skill and says so; order=2 itself raises."""
    t = np.linspace(0.0, 1.0, 12)[:, None]
    demos = [np.hstack([t, np.sin(3 * t)]) + 0.01 * k for k in range(2)]
    with pytest.warns(RuntimeWarning, match="no second-order skill could be learned"):
        skill = Skill.fit(demos, 0.05)
    assert skill.order == 1 and "order_fallback" in skill.fit_report
    with pytest.raises(ValueError, match="second-order fit with Clarabel failed"):
        Skill.fit(demos, 0.05, order=2)
    for bad, match in ((dict(omega=-1.0), "omega must be"), (dict(velocity_spread=0.5), "velocity_spread")):
        with pytest.raises(ValueError, match=match):     # not dropped by the fallback
            Skill.fit(demos, 0.05, **bad)
    longer = [np.hstack([t, np.sin(3 * t)]) for t in [np.linspace(0.0, 1.0, 60)[:, None]] * 2]
    assert Skill.fit([x + 0.01 * k for k, x in enumerate(longer)], 0.02, 4).order == 2


def test_order_is_validated():
    demos, dt = make_shape("hook", n_demos=2, n_samples=40)
    with pytest.raises(ValueError, match="order must be 1"):
        Skill.fit(demos, dt, 3, order=3)
    with pytest.raises(ValueError, match="velocity_spread"):
        Skill.fit(demos, dt, 3, order=2, velocity_spread=0.0)


def _self_crossings(X) -> int:
    """Number of pairs of non-adjacent segments of the polyline X that intersect."""
    P, Q = X[:-1], X[1:]
    count = 0
    for i in range(len(P)):
        a, b = P[i], Q[i]
        c, d = P[i + 2:], Q[i + 2:]
        def orient(p, q, r):
            return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))
        hit = (orient(a, b, c) != orient(a, b, d)) & (orient(c, d, a) != orient(c, d, b))
        count += int(hit.sum())
    return count


def test_certified_skills_arrive_after_a_hold_too():
    """The last system's faster margin holds for certified systems as well (the hook kept its
    certificate and TIME was 1-5 % of the span short after a hold before)."""
    demos, dt = make_shape("hook", n_demos=4, n_samples=100, dt=0.02)
    skill = Skill.fit(demos, dt, 6, stability="certified", order=1)
    assert skill.systems.certified
    assert contraction_rates(skill.systems.A[-1:], skill.systems.lyapunov)[0] <= -3.0 / 2.0 * (1 - 1e-5)
    T = skill.n_steps
    for m in ("time", "thsmm"):
        X, _ = skill.rollout(m, None, 3 * T, hold=[(T // 3, 2 * T // 3)])
        assert np.linalg.norm(X[-1] - skill.goal) <= 0.01 * span(demos), m


def test_the_frequency_is_chosen_by_the_residual_in_physical_units():
    """The constrained fit at each candidate frequency is solved in that frequency's dimensionless
    units; the choice compares their blended residuals of the accelerations in physical units
    (compared in the dimensionless ones, the stiffest metric always won)."""
    from hsmm_drake.learning.second_order import OMEGA_FACTORS, fit_second_order_systems, state_of

    demos, dt = make_shape("hook", n_demos=3, n_samples=80, dt=0.025)
    states = [state_of(x, dt) for x in demos]
    accelerations = [np.gradient(z, dt, axis=0)[:, 2:] for z in states]
    rng = np.random.default_rng(3)
    weights = [rng.dirichlet(np.ones(4), size=len(z)) for z in states]
    duration = 79 * dt
    options = dict(duration=duration, eps=0.4 / duration, step=dt, target=[None] * 3 + [demos[0][-1]])

    def residual(systems):
        total = 0.0
        for z, a, h in zip(states, accelerations, weights):
            f = np.einsum("nk,kij,nj->ni", h, systems.A, z) + h @ systems.b
            total += np.sum((f[:, 2:] - a) ** 2)
        return total

    each = {f: residual(fit_second_order_systems(states, accelerations, weights, omega=f / duration, **options))
            for f in OMEGA_FACTORS}
    chosen = fit_second_order_systems(states, accelerations, weights, **options)
    best = min(each, key=each.get)
    assert metric_frequency(chosen.metric, 2) == pytest.approx(best / duration)
    assert residual(chosen) == pytest.approx(each[best], rel=1e-6)


def test_a_formulation_that_fails_at_the_searched_frequency_is_fitted_at_the_best_other(monkeypatch):
    """The final fit keeps the search's metric frequency; where one formulation cannot be solved
    there (on LASA's BendedLine, Clarabel's NumericalError for the certified systems), it is fitted
    at the best of the candidates instead of the whole skill falling back to the first order."""
    import hsmm_drake.skill as skill_module
    from hsmm_drake.learning.stable_ds import StableFitError

    real = skill_module.fit_second_order_systems
    calls = []

    def fails_certified_at_a_fixed_frequency(*args, certified=False, omega=None, **kwargs):
        calls.append((certified, omega))
        if certified and omega is not None:
            raise StableFitError("second-order fit with Clarabel failed: NumericalError (simulated)")
        return real(*args, certified=certified, omega=omega, **kwargs)

    monkeypatch.setattr(skill_module, "fit_second_order_systems", fails_certified_at_a_fixed_frequency)
    demos, dt = make_shape("hook", n_demos=3, n_samples=60, dt=0.03)
    skill = Skill.fit(demos, dt, "auto", candidates=(3, 4), order=2, banks="shared")
    assert skill.order == 2 and "order_fallback" not in skill.fit_report
    assert (True, None) in calls and any(c and w is not None for c, w in calls)
    with pytest.raises(StableFitError):                    # an omega the user fixed is not overridden
        Skill.fit(demos, dt, 3, order=2, omega=6.0 / (59 * dt), stability="certified", banks="shared")
