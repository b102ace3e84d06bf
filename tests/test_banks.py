"""A bank of linear systems per weighting, fitted to the weights that weighting executes.

Small sizes: 4 demonstrations of 100 samples (dt = 0.02 s) of the crossing test shape, K = 6.
"""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsmm_drake.banks import BANK_MECHANISMS, FREQUENCY_MECHANISMS, executed_weights
from hsmm_drake.io import ModelFileError, load_model, save_model
from hsmm_drake.learning.second_order import fit_second_order_systems, metric_frequency, state_of
from hsmm_drake.learning.stable_ds import contraction_rates
from hsmm_drake.shapes import make_shape
from hsmm_drake.skill import BANK_OMEGA_FACTORS, Skill


@pytest.fixture(scope="module")
def crossing():
    demos, dt = make_shape("crossing", n_demos=4, n_samples=100, dt=0.02)
    return demos, dt, Skill.fit(demos, dt, 6, stability="via_points", banks="per_weighting")


def literal_rollout(skill, name, n_steps):
    """x, v <- x + dt v, v + dt sum_i h_i (A_i z + b_i), with A, b read from the mechanism's bank,
    handed over to the last system within its capture radius (in the metric P)."""
    bank, w, D = skill.banks[name], skill.weighting(name), skill.n_positions
    z, out = np.concatenate([skill.start, np.zeros(D)]), []
    for _ in range(n_steps):
        h = w.step(z)
        out.append(z[:D].copy())
        e = z - bank.goal
        s = np.clip(2.0 * (1.0 - np.sqrt(e @ bank.metric @ e) / bank.capture_radius), 0.0, 1.0)
        h = (1.0 - s) * h + s * np.eye(skill.n_states)[-1]
        f = sum(h[i] * (bank.A[i] @ z + bank.b[i]) for i in range(skill.n_states))
        z = np.concatenate([z[:D] + skill.dt * z[D:], z[D:] + skill.dt * f[D:]])
    return np.array(out)


def test_each_mechanism_drives_its_own_bank(crossing):
    _, _, skill = crossing
    assert set(skill.banks) == set(BANK_MECHANISMS)
    for name in ("gmm", "hmm", "time"):
        X, _ = skill.rollout(name, n_steps=120)
        np.testing.assert_allclose(X, literal_rollout(skill, name, 120), atol=1e-9)
        assert skill.systems_for(name) is skill.banks[name]
        assert skill.systems_for(skill.weighting(name)) is skill.banks[name]
    # a weighting with options, or one the skill has no bank for, drives the shared systems
    assert skill.systems_for(skill.weighting("hsmm", form="paper")) is skill.systems
    assert skill.systems_for("thmm") is skill.systems


def test_a_bank_is_fitted_to_the_weights_its_mechanism_executes(crossing):
    demos, dt, skill = crossing
    states = [state_of(x, dt) for x in demos]
    H = executed_weights(skill, "gmm", states)
    for z, h in zip(states, H):       # the filter along a demonstration, step by step, from a fresh start
        w = skill.weighting("gmm")
        np.testing.assert_allclose(h, np.array([w.step(x) for x in z]), atol=0)
    # the bank is the shared systems' fit (same constraints, same metric frequency) with these weights
    duration = np.mean([len(x) for x in demos]) * dt
    accelerations = [np.gradient(z, dt, axis=0)[:, 2:] for z in states]
    expected = fit_second_order_systems(
        states, accelerations, H, duration=duration, eps=0.4 / duration, step=dt,
        target=[None] * (skill.n_states - 1) + [skill.goal], terminal_eps=3.0 / duration,
        omega=skill.fit_report["omega"])
    np.testing.assert_allclose(skill.banks["gmm"].A, expected.A, atol=1e-9)
    np.testing.assert_allclose(skill.banks["gmm"].b, expected.b, atol=1e-9)


def test_every_bank_keeps_the_guarantees_of_the_shared_systems(crossing):
    _, _, skill = crossing
    sy = skill.systems
    for name, bank in skill.banks.items():
        assert bank.order == 2 and bank.certified == sy.certified
        assert np.all(contraction_rates(bank.A, bank.metric) <= -bank.eps * (1 - 1e-6)), name
        np.testing.assert_allclose(bank.A[-1] @ sy.goal + bank.b[-1], 0.0, atol=1e-9)    # last one on the goal
        assert bank.capture_radius == pytest.approx(sy.capture_radius)
        X, _ = skill.rollout(name, n_steps=4 * skill.n_steps)
        if name not in ("gmm", "hmm"):             # time-driven weights end on the last system
            assert np.linalg.norm(X[-1] - skill.goal) < 1e-3


def test_auto_drives_the_most_accurate_systems_that_arrive():
    demos, dt = make_shape("crossing", n_demos=4, n_samples=100, dt=0.02)
    skill = Skill.fit(demos, dt, 6, stability="via_points")       # order 2: banks="auto"
    report = skill.fit_report["banks"]
    assert set(report) == set(BANK_MECHANISMS)
    assert set(skill.banks) == {name for name, row in report.items() if row["kept"]}
    assert skill.banks, "the crossing shape is where a bank of its own helps the space-driven weightings"
    duration = np.mean([len(x) for x in demos]) * dt
    for name, row in report.items():
        checks = row["arrival_checks"]
        if row["arrives"] and checks.get("shared"):
            assert row["rmse"] <= row["rmse_shared"]        # never worse than shared systems that arrive
        if row["kept"] and "omega" in row:
            bank = skill.banks[name]
            assert metric_frequency(bank.metric, 2) == pytest.approx(row["omega"], rel=1e-9)
            if name not in FREQUENCY_MECHANISMS:
                assert row["omega"] == pytest.approx(skill.fit_report["omega"])
            else:
                assert any(row["omega"] == pytest.approx(f / duration) for f in BANK_OMEGA_FACTORS)
        # the report's number is that of the rollouts of the systems driven
        assert skill.reproduction_check((name,), demos=demos)["rmse"] == pytest.approx(row["rmse"])
    # an own bank kept at its frequency is the shared systems' fit there, with its weights
    name = next(n for n in FREQUENCY_MECHANISMS if report[n]["kept"] and "omega" in report[n]
                and "capture_factor" not in report[n])
    states = [state_of(x, dt) for x in demos]
    expected = fit_second_order_systems(
        states, [np.gradient(z, dt, axis=0)[:, 2:] for z in states], executed_weights(skill, name, states),
        duration=duration, eps=0.4 / duration, step=dt, target=[None] * 5 + [skill.goal],
        terminal_eps=3.0 / duration, omega=report[name]["omega"])
    np.testing.assert_allclose(skill.banks[name].A, expected.A, atol=1e-9)


def _frequency_of(skill, name):
    return metric_frequency(skill.systems_for(name).metric, skill.n_positions)


@pytest.mark.parametrize("arriving", ["all", "lowest only"])
def test_the_frequency_is_climbed_to_the_best_that_arrives(monkeypatch, arriving):
    """A reproduction error least at the fifth frequency: the search from the second and fourth
    (narrowing the bracket round the best) fits four of the six and keeps the fifth; where only
    the lowest frequency arrives, every frequency is fitted and the lowest kept."""
    import hsmm_drake.skill as skill_module

    demos, dt = make_shape("crossing", n_demos=4, n_samples=100, dt=0.02)
    duration = np.mean([len(x) for x in demos]) * dt
    grid = [f / duration for f in BANK_OMEGA_FACTORS]
    fitted = []
    real_fit = skill_module.fit_second_order_systems

    def counting_fit(*args, **kwargs):
        target = kwargs.get("target")
        if not isinstance(target, list) or all(t is None for t in target[:-1]):   # (not a pinned refit)
            fitted.append(kwargs.get("omega"))
        return real_fit(*args, **kwargs)

    def reproduction(self, mechanisms=("gmm",), **kwargs):
        return {"rmse": 1.0 + np.log(_frequency_of(self, mechanisms[0]) / grid[4]) ** 2, "travel_ratio": 1.0}

    def arrival(self, mechanisms=("gmm", "hmm"), **kwargs):
        ok = arriving == "all" or _frequency_of(self, mechanisms[0]) == pytest.approx(grid[0])
        return {"arrived": 1 if ok else 0, "of": 1, "worst": 0.0 if ok else 0.5}

    monkeypatch.setattr(skill_module, "fit_second_order_systems", counting_fit)
    monkeypatch.setattr(Skill, "reproduction_check", reproduction)
    monkeypatch.setattr(Skill, "arrival_check", arrival)
    skill = Skill.fit(demos, dt, 6, stability="via_points")
    for name in FREQUENCY_MECHANISMS:
        row = skill.fit_report["banks"][name]
        assert row["kept"] and row["omega"] == pytest.approx(grid[4 if arriving == "all" else 0])
    tried = [w for w in fitted if w is not None and any(w == pytest.approx(g) for g in grid)]
    per_mechanism = 4 if arriving == "all" else 6
    # (and time and tHSMM, once each at the shared systems' frequency, which is on the grid)
    assert len(tried) == per_mechanism * len(FREQUENCY_MECHANISMS) + 2


def test_banks_option_is_validated_and_first_order_shares_by_default():
    demos, dt = make_shape("hook", n_demos=3, n_samples=60, dt=0.02)
    with pytest.raises(ValueError, match="unknown banks 'each'"):
        Skill.fit(demos, dt, 4, banks="each")
    assert Skill.fit(demos, dt, 4, order=1).banks == {}
    assert Skill.fit(demos, dt, 4, order=2, banks="shared").banks == {}
    first = Skill.fit(demos, dt, 4, order=1, banks="per_weighting")
    assert set(first.banks) == set(BANK_MECHANISMS) and first.banks["gmm"].order == 1
    first = Skill.fit(demos, dt, 4, order=1, banks="auto")       # one metric, no frequency to choose
    assert not any("omega" in row for row in first.fit_report["banks"].values())


def test_moving_the_goal_moves_every_bank_and_the_moved_skill_saves(crossing, tmp_path):
    _, _, skill = crossing
    goal = skill.goal + np.array([2.0, -1.0])
    moved = skill.with_goal(goal)
    assert set(moved.banks) == set(skill.banks)
    for name in ("gmm", "time"):
        X, _ = moved.rollout(name, n_steps=4 * skill.n_steps)
        assert moved.systems_for(name) is moved.banks[name]
        np.testing.assert_allclose(moved.banks[name].goal[:2], goal, atol=1e-12)
        if name == "time":
            assert np.linalg.norm(X[-1] - goal) < 1e-3
    loaded = Skill.load(moved.save(tmp_path / "moved.npz"))        # a rotated metric is still symmetric
    np.testing.assert_array_equal(loaded.rollout("gmm")[0], moved.rollout("gmm")[0])


def test_drake_policy_drives_the_bank(crossing):
    from hsmm_drake.scenes.s_shape import reproduce

    _, _, skill = crossing
    for name in ("gmm", "thsmm"):
        X, H = skill.rollout(name, None, 90, hold=[(20, 40)])
        Xd, Hd = reproduce(skill, name, 90, hold=[(20, 40)])
        np.testing.assert_allclose(Xd, X, atol=1e-12)
        np.testing.assert_allclose(Hd, H, atol=1e-12)


def test_banks_round_trip_through_a_model_file(crossing, tmp_path):
    _, _, skill = crossing
    path = skill.save(tmp_path / "crossing.npz")
    loaded = Skill.load(path)
    assert set(loaded.banks) == set(skill.banks)
    for name in skill.banks:
        np.testing.assert_array_equal(loaded.banks[name].A, skill.banks[name].A)
        np.testing.assert_array_equal(loaded.rollout(name)[0], skill.rollout(name)[0])
    assert len(load_model(path)) == 3                   # the plain reader still returns three parts


def _entries(path):
    with np.load(path) as f:
        return dict(f)


@pytest.mark.parametrize("change, message", [
    (lambda e: e.__setitem__("bank_gmm__systems_b", e["bank_gmm__systems_b"] + [0, 0, 1, 1]),
     "bank gmm: systems_goal is not"),
    (lambda e: e.pop("bank_hmm__systems_eps"), "bank hmm: missing entries: systems_eps"),
    (lambda e: e.__setitem__("bank_time__systems_A", e["bank_time__systems_A"][:, :2]), "bank time: inconsistent shapes"),
    (lambda e: e.__setitem__("version", np.array(2)), r"bank \w+ needs format version 3"),
    (lambda e: e.__setitem__("bank_gmm__systems_A", np.full_like(e["bank_gmm__systems_A"], np.nan)), "bank gmm"),
    (lambda e: e.__setitem__("bank_ghost__systems_A", e["bank_gmm__systems_A"]), "bank_ghost__systems_A"),
])
def test_a_broken_bank_is_refused_with_its_name(crossing, tmp_path, change, message):
    _, _, skill = crossing
    entries = _entries(skill.save(tmp_path / "good.npz"))
    change(entries)
    np.savez(tmp_path / "bad.npz", **entries)
    with pytest.raises(ModelFileError, match=message):
        Skill.load(tmp_path / "bad.npz")


def test_a_bank_with_another_goal_or_without_shared_systems_is_not_written(crossing, tmp_path):
    _, _, skill = crossing
    other = skill.with_goal(skill.goal + 1.0)
    with pytest.raises(ValueError, match="bank gmm: its goal differs"):
        save_model(tmp_path / "x.npz", skill.hsmm, skill.systems, {}, {"gmm": other.banks["gmm"]})
    with pytest.raises(ValueError, match="banks need the shared systems"):
        save_model(tmp_path / "x.npz", skill.hsmm, None, {}, {"gmm": skill.banks["gmm"]})
    with pytest.raises(ValueError, match="unknown bank 'thmm'"):
        save_model(tmp_path / "x.npz", skill.hsmm, skill.systems, {}, {"thmm": skill.banks["gmm"]})
    assert not (tmp_path / "x.npz").exists()


def test_a_mechanism_that_arrives_nowhere_else_gets_certified_systems(monkeypatch):
    """Under "auto", HMM whose own and shared via-point systems both fail to arrive drives
    certified systems fitted to its weights, if they arrive; GMM, which arrives, keeps its choice."""
    check = Skill.arrival_check

    def arrival_check(self, mechanisms=("gmm", "hmm"), **options):
        if "hmm" in mechanisms and not self.systems_for("hmm").certified:
            return {"arrived": 0, "of": 1, "worst": 1.0}          # HMM rests somewhere on the way
        return check(self, mechanisms, **options)

    monkeypatch.setattr(Skill, "arrival_check", arrival_check)
    demos, dt = make_shape("hook", n_demos=4, n_samples=100, dt=0.02)
    skill = Skill.fit(demos, dt, 6, stability="auto")
    assert skill.stability == "via_points"           # (the others keep their via points)
    report = skill.fit_report["banks"]
    assert report["hmm"]["certified"] and skill.banks["hmm"].certified
    assert report["hmm"]["arrives"] and report["gmm"]["arrives"] and "certified" not in report["gmm"]
    assert skill.fit_report["arrives_with_banks"]
    assert np.all(contraction_rates(skill.banks["hmm"].A, skill.banks["hmm"].lyapunov) <= -skill.banks["hmm"].eps * (1 - 1e-6))
    # an explicit formulation is kept as asked
    explicit = Skill.fit(demos, dt, 6, stability="via_points")
    assert not any(bank.certified for bank in explicit.banks.values())
    assert not explicit.fit_report["banks"]["hmm"]["arrives"]
    # on the crossing, certified systems do not follow it: HMM never drives systems that stay put
    demos, dt = make_shape("crossing", n_demos=4, n_samples=100, dt=0.02)
    skill = Skill.fit(demos, dt, 6, stability="auto")
    assert "certified" not in skill.fit_report["banks"]["hmm"]
    assert skill.reproduction_check(("hmm",))["travel_ratio"] >= 0.6


def test_systems_that_rest_short_of_the_goal_are_handed_over_from_farther_out(monkeypatch):
    """A bank whose GMM rollouts rest just outside half its capture ball is kept with its capture
    radius doubled (the first factor that arrives); its matrices are unchanged."""
    demos, dt = make_shape("crossing", n_demos=4, n_samples=100, dt=0.02)
    plain = Skill.fit(demos, dt, 6, stability="via_points", banks="per_weighting")
    radius = plain.banks["gmm"].capture_radius
    check = Skill.arrival_check

    def arrival_check(self, mechanisms=("gmm", "hmm"), **options):
        if "gmm" in mechanisms and self.systems_for("gmm").capture_radius < 1.5 * radius:
            return {"arrived": 0, "of": 1, "worst": 0.02}
        return check(self, mechanisms, **options)

    monkeypatch.setattr(Skill, "arrival_check", arrival_check)
    skill = Skill.fit(demos, dt, 6, stability="via_points", omega=plain.fit_report["omega"])
    row = skill.fit_report["banks"]["gmm"]
    assert row["kept"] and row["arrives"]
    factor = row.get("capture_factor", row.get("shared_capture_factor"))
    assert factor == 2.0
    bank = skill.banks["gmm"]
    assert bank.capture_radius == pytest.approx(2.0 * radius)
    source = plain.banks["gmm"] if "capture_factor" in row else plain.systems
    np.testing.assert_allclose(bank.A, source.A, atol=1e-9)


def test_a_costly_certificate_sends_the_search_to_another_number_of_states(monkeypatch):
    """Where HMM would arrive only with certified systems far less accurate than its via points,
    the search's next candidate whose systems all arrive is taken; with none, the certificate."""
    demos, dt = make_shape("hook", n_demos=3, n_samples=60, dt=0.03)
    scores = {4: 1.0, 5: 1.1, 6: 1.2}
    arriving = {5}

    def fake_reproduction(self, mechanisms=("gmm",), **kwargs):
        certified = self.systems_for(mechanisms[0]).certified
        return {"rmse": 10.0 if certified else scores[self.n_states], "travel_ratio": 1.0}

    def fake_arrival(self, mechanisms=("gmm", "hmm"), **kwargs):
        ok = "hmm" not in mechanisms or self.systems_for("hmm").certified or self.n_states in arriving
        return {"arrived": 10 if ok else 3, "of": 10, "worst": 0.0 if ok else 0.5}

    monkeypatch.setattr(Skill, "reproduction_check", fake_reproduction)
    monkeypatch.setattr(Skill, "arrival_check", fake_arrival)
    skill = Skill.fit(demos, dt, "auto", candidates=(4, 5, 6), order=2)
    assert skill.n_states == 5 and skill.fit_report["n_states_searched"] == 4
    assert not any(bank.certified for bank in skill.banks.values())
    arriving.clear()                                  # no K arrives without it: the certificate
    skill = Skill.fit(demos, dt, "auto", candidates=(4, 5, 6), order=2)
    assert skill.n_states == 4 and skill.banks["hmm"].certified
    assert skill.fit_report["costly_fallbacks"] == ["hmm"]


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 9), st.data())
def test_the_bracket_search_finds_the_least_of_any_unimodal_sequence(n, data):
    from hsmm_drake.banks import bracket_minimum

    low = data.draw(st.integers(0, n - 1))
    steps = data.draw(st.lists(st.floats(0.01, 10.0), min_size=n, max_size=n))
    values = [float(sum(steps[min(i, low) + 1:max(i, low) + 1])) for i in range(n)]   # down to low, then up
    asked = []

    def value(i):
        asked.append(i)
        return values[i]

    assert bracket_minimum(value, n) == low
    assert len(asked) == len(set(asked)) and len(asked) <= n


def test_a_bank_whose_systems_trap_the_point_is_refitted_with_pins_before_a_certificate(monkeypatch):
    """Where no bank arrives because inner systems come to rest inside their own state's region
    (as GMM after a hold on a retraced stem), the bank is refitted with those systems pinned to
    the next system's rest point, and kept instead of certified systems when it arrives."""
    from hsmm_drake.banks import trapping_systems

    check = Skill.arrival_check

    def arrival_check(self, mechanisms=("gmm", "hmm"), **options):
        systems = self.systems_for("gmm")
        if "gmm" in mechanisms and not systems.certified and trapping_systems(self, systems):
            return {"arrived": 0, "of": 1, "worst": 0.5}          # rests at a trapping system
        return check(self, mechanisms, **options)

    monkeypatch.setattr(Skill, "arrival_check", arrival_check)
    demos, dt = make_shape("stem", n_demos=4, n_samples=100, dt=0.02)
    # (at this spread every frequency's bank traps: the case is a real one)
    skill = Skill.fit(demos, dt, 6, stability="auto", velocity_spread=3.0)
    row = skill.fit_report["banks"]["gmm"]
    assert row["arrives"] and row["kept"] and row["pinned"]
    assert "certified" not in row and not skill.banks["gmm"].certified
    assert trapping_systems(skill, skill.systems)           # the shared ones trap
    assert trapping_systems(skill, skill.banks["gmm"]) == []
    # the pinned bank keeps the guarantees of every bank
    rates = contraction_rates(skill.banks["gmm"].A, skill.banks["gmm"].metric)
    assert np.all(rates <= -skill.banks["gmm"].eps * (1 - 1e-6))


@settings(max_examples=50, deadline=None)
@given(st.integers(1, 3), st.sampled_from([1, 2]), st.integers(0, 2 ** 31 - 1))
def test_rest_points_are_where_each_system_stands_still(D, order, seed):
    from hsmm_drake.banks import rest_points
    from hsmm_drake.learning.stable_ds import LinearSystems

    rng = np.random.default_rng(seed)
    K, n = 3, D * order
    A = rng.normal(size=(K, n, n)) - 3.0 * np.eye(n)
    if order == 2:                                    # F = [[0, I], [A_x, A_v]], c = (0, b)
        A[:, :D, :] = 0.0
        A[:, :D, D:] = np.eye(D)
        A[:, D:, :D] -= 2.0 * np.eye(D)
    b = rng.normal(size=(K, n))
    if order == 2:
        b[:, :D] = 0.0
    systems = LinearSystems(A=A, b=b, A_init=A, b_init=b, eps=0.1, solver="Clarabel", order=order)
    x = rest_points(systems)
    assert x.shape == (K, D)
    for i in range(K):
        z = np.concatenate([x[i], np.zeros(n - D)])
        np.testing.assert_allclose(A[i] @ z + b[i], 0.0, atol=1e-8 * (1 + np.abs(b[i]).max()))


def test_the_state_that_follows_is_the_next_one_occupied():
    from hsmm_drake.banks import successors

    demos, dt = make_shape("hook", n_demos=3, n_samples=60, dt=0.03)
    skill = Skill.fit(demos, dt, 4, stability="via_points", banks="shared")
    shuffled = dataclasses.replace(skill, time_centres=np.array([5.0, 40.0, 20.0, 60.0]))
    assert successors(shuffled).tolist() == [2, 3, 1, 3]
    assert successors(dataclasses.replace(skill, time_centres=None)).tolist() == [1, 2, 3, 3]


def test_where_only_far_less_accurate_systems_arrive_the_traps_of_the_best_bank_are_pinned(monkeypatch):
    """Where the own banks trap the point and only the shared systems arrive, but reproduce far
    worse (as GMM from displaced starts on the seed-1 Z of tests/benchmarks/_letters.py: 2.3
    times the best bank's error), the best banks are refitted with their traps pinned and the
    pinned bank is kept: it is more accurate, and it is no costly fallback (something arrived)."""
    from hsmm_drake.banks import trapping_systems

    check, reproduce = Skill.arrival_check, Skill.reproduction_check

    def is_shared(skill):
        return np.array_equal(skill.systems_for("gmm").A, skill.systems.A)

    def arrival_check(self, mechanisms=("gmm", "hmm"), **options):
        if "gmm" in mechanisms and is_shared(self):
            return {"arrived": 1, "of": 1, "worst": 0.0}          # the shared systems arrive
        if "gmm" in mechanisms and trapping_systems(self, self.systems_for("gmm")):
            return {"arrived": 0, "of": 1, "worst": 0.5}          # rests at a trapping system
        return check(self, mechanisms, **options)

    def reproduction_check(self, mechanisms=("gmm",), **options):
        out = dict(reproduce(self, mechanisms, **options))
        if mechanisms == ("gmm",) and is_shared(self):
            out["rmse"] *= 10.0                                   # the shared systems: far less accurate
        return out

    monkeypatch.setattr(Skill, "arrival_check", arrival_check)
    monkeypatch.setattr(Skill, "reproduction_check", reproduction_check)
    demos, dt = make_shape("stem", n_demos=4, n_samples=100, dt=0.02)
    skill = Skill.fit(demos, dt, 6, stability="via_points", velocity_spread=3.0)
    row = skill.fit_report["banks"]["gmm"]
    assert row["arrives"] and row["kept"] and row["pinned"] and not row["costly"]
    assert row["rmse"] < row["rmse_shared"]
    assert trapping_systems(skill, skill.banks["gmm"]) == []
    assert skill.fit_report.get("costly_fallbacks", []) == []


def test_a_skill_far_worse_than_its_search_score_is_confirmed_against_the_next_candidates(monkeypatch):
    """The search ranks K with a looser EM and one metric; where the skill learned in full at the
    chosen K reproduces far worse under a mechanism than the search measured (GMM on the seed-1 E
    of tests/benchmarks/_letters.py: 3.5 mm against 2.0), the next candidates are learned in full
    and the one that arrives with the lowest mean RMSE is kept; where it agrees, nothing more is
    learned."""
    import hsmm_drake.skill as skill_module

    demos, dt = make_shape("hook", n_demos=3, n_samples=60, dt=0.03)
    searched = {4: 1.0, 5: 1.1, 6: 1.2}
    final = {4: {"gmm": 1.0}, 5: {}, 6: {}}          # per K, mechanisms' full-fit RMSE (else 1.2)
    fitted = []
    real_fit = Skill.fit.__func__

    def counting_fit(cls, demos, dt, n_states="auto", **kwargs):
        if not isinstance(n_states, str) and kwargs.get("banks") == "auto":
            fitted.append(n_states)
        return real_fit(cls, demos, dt, n_states, **kwargs)

    def search_scores(skill, demos):
        return {name: searched[skill.n_states] for name in skill_module.AUTO_STATE_MECHANISMS}

    def reproduction(self, mechanisms=("gmm",), **kwargs):
        return {"rmse": final[self.n_states].get(mechanisms[0], 1.2), "travel_ratio": 1.0}

    monkeypatch.setattr(Skill, "fit", classmethod(counting_fit))
    monkeypatch.setattr(skill_module, "_search_scores", search_scores)
    monkeypatch.setattr(Skill, "reproduction_check", reproduction)
    monkeypatch.setattr(Skill, "arrival_check", lambda self, *a, **k: {"arrived": 1, "of": 1, "worst": 0.0})
    skill = Skill.fit(demos, dt, "auto", candidates=(4, 5, 6), order=2)
    assert skill.n_states == 4 and "n_states_confirmed" not in skill.fit_report and fitted == []

    final[4]["gmm"] = 10.0                           # far beyond what the search measured (1.0)
    final[6] = {name: 1.1 for name in skill_module.AUTO_STATE_MECHANISMS}
    skill = Skill.fit(demos, dt, "auto", candidates=(4, 5, 6), order=2)
    assert fitted == [5, 6] and skill.n_states == 6
    compared = skill.fit_report["n_states_confirmed"]
    assert [row["n_states"] for row in compared] == [4, 5, 6] and compared[0]["worse"] == ["gmm"]
    assert compared[0]["rmse"] == pytest.approx((10.0 + 4 * 1.2) / 5)
    assert skill.fit_report["n_states_searched"] == 4
    assert [row["n_states"] for row in skill.fit_report["n_states_table"]] == [4, 5, 6]
