"""Arrival: Skill.arrival_check against a literal loop, the certified systems' capture of the goal,
and how stability="auto" weighs arrival (issue 20: every mechanism arrives, no skill stays put)."""

import dataclasses

import numpy as np
import pytest

from hsmm_drake.shapes import make_shape
from hsmm_drake.skill import Skill


def span(demos):
    return float(np.linalg.norm(np.ptp(np.vstack(demos), axis=0)))


@pytest.fixture(scope="module")
def hook():
    demos, dt = make_shape("hook", n_demos=4, n_samples=80, dt=0.025)
    return demos, Skill.fit(demos, dt, 6, stability="certified", order=2)


def _literal_end_distances(skill, demos, mechanisms, horizon=3.0):
    """The end distance over the span of every rollout the check is documented to run."""
    s = span(demos)
    angles = 2 * np.pi * np.arange(8) / 8
    starts = [x[0] for x in demos] + [skill.start + 0.25 * s * np.array([np.cos(a), np.sin(a)]) for a in angles]
    steps, T = int(round(horizon * skill.n_steps)), skill.n_steps
    out = []
    for m in mechanisms:
        ends = [skill.rollout(m, x0, steps)[0][-1] for x0 in starts]
        ends.append(skill.rollout(m, None, steps, hold=[(T // 3, 2 * T // 3)])[0][-1])    # held a third
        out += [float(np.linalg.norm(x - skill.goal)) / s for x in ends]
    return out


def test_arrival_check_counts_what_a_literal_loop_counts(hook, tmp_path):
    demos, skill = hook
    distances = _literal_end_distances(skill, demos, ("gmm", "hmm"))
    report = skill.arrival_check(demos=demos, tolerance=10.0)           # nothing fails: every rollout runs
    assert report["arrived"] == report["of"] == len(distances)
    strict = skill.arrival_check(demos=demos, tolerance=0.0)            # the first rollout fails
    assert strict["arrived"] == 0 and strict["of"] == len(distances)
    assert strict["worst"] == pytest.approx(distances[0])              # (no early stop at tolerance 0)
    for tolerance in (0.01, 1e-3, 1e-4):           # stopping early inside the capture ball is sound
        check = skill.arrival_check(demos=demos, tolerance=tolerance)
        assert (check["arrived"] == check["of"]) == (max(distances) <= tolerance)
    skill.save(tmp_path / "hook.npz")
    with pytest.raises(ValueError, match="keeps no demonstrations"):
        Skill.load(tmp_path / "hook.npz").arrival_check()


def test_certified_systems_hand_over_to_the_last_one_near_the_goal(hook):
    """The capture ball (radius r in P) lies inside the Euclidean ball of capture x span, and inside
    r / 2 the blend is the last system alone, whatever the weights."""
    demos, skill = hook
    systems = skill.systems
    assert systems.certified and systems.capture_radius > 0.0
    D = skill.n_positions
    block = systems.contraction_metric[:D, :D]
    assert systems.capture_radius / np.sqrt(np.linalg.eigvalsh(block)[0]) <= 0.05 * span(demos) * (1 + 1e-9)
    rng = np.random.default_rng(0)
    for _ in range(20):
        e = rng.normal(size=systems.n_dims)
        e *= 0.4 * systems.capture_radius / np.sqrt(e @ systems.contraction_metric @ e)
        h = rng.dirichlet(np.ones(skill.n_states))
        w = systems.blend_weights(systems.goal + e, h)
        np.testing.assert_allclose(w, np.eye(skill.n_states)[-1], atol=1e-12)


def test_certified_gmm_and_hmm_arrive_from_every_start():
    """With the handover, certified skills arrive within 1 % of the span by 3 x the movement's
    length also under the spatial weightings: without it, their slow common margin leaves them 3 %
    of the span short on this LASA shape."""
    from hsmm_drake.data import load_lasa

    demos, dt = load_lasa("Multi_Models_1", n_samples=100)
    # the stiffest candidate metric and the wider velocity spread: where the slow margin needs the handover
    skill = Skill.fit(demos, dt, 6, stability="certified", order=2, omega=24.0 / (100 * dt), velocity_spread=3.0)
    assert max(_literal_end_distances(skill, demos, ("gmm", "hmm"))) <= 0.01
    slow = dataclasses.replace(skill.systems, capture_radius=0.0)
    skill.systems = slow
    assert max(_literal_end_distances(skill, demos, ("gmm", "hmm"))) > 0.01     # the case is a real one


@pytest.mark.parametrize("arrives, errors, chosen", [
    ({"certified": False, "via_points": True}, (1.0, 1.0), "via_points"),      # certified within tolerance but stuck
    ({"certified": True, "via_points": False}, (1.4, 1.0), "certified"),       # within tolerance squared
    ({"certified": True, "via_points": False}, (2.0, 1.0), "via_points"),      # beyond it: accuracy wins
    ({"certified": True, "via_points": True}, (1.4, 1.0), "via_points"),       # both arrive: the usual rule
    ({"certified": True, "via_points": True}, (1.1, 1.0), "certified"),
])
def test_auto_weighs_arrival(monkeypatch, arrives, errors, chosen):
    """The decision of stability="auto" given each candidate's arrival and training error
    (both candidates follow the demonstrations here)."""
    demos, dt = make_shape("hook", n_demos=3, n_samples=60, dt=0.03)

    def fake_arrival(self, *args, **kwargs):
        ok = arrives[self.stability]
        return {"arrived": 10 if ok else 3, "of": 10, "worst": 0.0 if ok else 0.5}

    def fake_reproduction(self, *args, **kwargs):
        return {"rmse": errors[0] if self.stability == "certified" else errors[1], "travel_ratio": 1.0}

    monkeypatch.setattr(Skill, "arrival_check", fake_arrival)
    monkeypatch.setattr(Skill, "reproduction_check", fake_reproduction)
    skill = Skill.fit(demos, dt, 4, order=1)
    assert skill.stability == chosen
    assert skill.fit_report["arrives"]["via_points"] == arrives["via_points"]


def test_auto_takes_another_number_of_states_when_the_skill_does_not_arrive(monkeypatch):
    """When no formulation of the searched K arrives, the next best candidate (within
    auto_tolerance of the best score) that does is kept, and the report says so."""
    demos, dt = make_shape("hook", n_demos=3, n_samples=60, dt=0.03)
    scores = {4: 1.0, 5: 1.1, 6: 1.2}

    def fake_reproduction(self, *args, **kwargs):
        return {"rmse": scores[self.n_states], "travel_ratio": 1.0}

    def fake_arrival(self, *args, **kwargs):
        ok = self.n_states == 5
        return {"arrived": 10 if ok else 3, "of": 10, "worst": 0.0 if ok else 0.5}

    monkeypatch.setattr(Skill, "reproduction_check", fake_reproduction)
    monkeypatch.setattr(Skill, "arrival_check", fake_arrival)
    skill = Skill.fit(demos, dt, "auto", candidates=(4, 5, 6), order=1)
    report = skill.fit_report
    assert [row["n_states"] for row in report["n_states_table"]] == [4, 5, 6]
    assert report["n_states_searched"] == 4 and skill.n_states == 5
    assert report["n_states_for_arrival"] == [{"n_states": 5, "stability": skill.stability, "arrives": True}]
    scores[5] = 1.3                                  # beyond auto_tolerance of the best: not tried
    skill = Skill.fit(demos, dt, "auto", candidates=(4, 5, 6), order=1)
    tried = skill.fit_report["n_states_for_arrival"]
    assert skill.n_states == 4 and [(row["n_states"], row["arrives"]) for row in tried] == [(6, False)]


def test_with_banks_certified_systems_for_all_are_not_bought_with_arrival(monkeypatch):
    """With a set of systems per weighting, via-point systems that do not arrive do not give every
    weighting the certified systems: the mechanisms that do not arrive get certified systems of
    their own instead (tests/test_banks.py), and the shared ones stay the more accurate."""
    demos, dt = make_shape("hook", n_demos=3, n_samples=60, dt=0.03)

    def fake_arrival(self, *args, **kwargs):
        ok = self.stability == "certified"
        return {"arrived": 10 if ok else 3, "of": 10, "worst": 0.0 if ok else 0.5}

    def fake_reproduction(self, *args, **kwargs):
        return {"rmse": 1.4 if self.stability == "certified" else 1.0, "travel_ratio": 1.0}

    monkeypatch.setattr(Skill, "arrival_check", fake_arrival)
    monkeypatch.setattr(Skill, "reproduction_check", fake_reproduction)
    assert Skill.fit(demos, dt, 4, order=2, banks="shared").stability == "certified"
    assert Skill.fit(demos, dt, 4, order=2, banks="auto").stability == "via_points"


def _nearly_closed_circle(n_demos=4, n=100, gap=0.01, seed=0):
    """Circles drawn from rest to rest that end ``gap`` of a turn short of where they started:
    the start is about 2 % of the span from the goal, inside the usual capture radius (5 %)."""
    rng = np.random.default_rng(seed)
    demos = []
    for _ in range(n_demos):
        s = np.linspace(0.0, 1.0, n)
        phase = (1 - gap) * 2 * np.pi * (3 * s ** 2 - 2 * s ** 3)       # at rest at both ends
        r = 10.0 * (1 + 0.02 * rng.uniform(-1, 1))
        demos.append(np.column_stack([r * np.sin(phase), r * (1 - np.cos(phase))]))
    return demos, 0.02


def test_a_closed_shape_that_starts_near_its_goal_is_not_held_there():
    """The handover to the last system must not catch a movement at its start: with the start
    inside the usual capture radius, every mechanism stayed put. A capture wider than half the
    metric distance of the nearest start now arms (it acts once the point has been twice its
    radius from the goal), so every mechanism travels the circle."""
    from hsmm_drake.banks import capture_limit

    demos, dt = _nearly_closed_circle()
    assert np.linalg.norm(demos[0][0] - demos[0][-1]) < 0.05 * span(demos)
    skill = Skill.fit(demos, dt, 6, order=2)
    starts = [x[0] for x in demos] + [skill.start]
    for name in ("time", "gmm", "hmm", "hsmm", "thsmm"):
        systems = skill.systems_for(name)
        assert systems.capture_arming or systems.capture_radius <= capture_limit(systems, starts) * (1 + 1e-12)
        assert skill.reproduction_check((name,))["travel_ratio"] >= 0.6, name
    assert skill.systems.capture_arming
    for name in ("time", "thsmm"):
        assert skill.reproduction_check((name,))["rmse"] < 0.1 * span(demos), name


@pytest.fixture(scope="module")
def closed_circle():
    """Circles that end 0.3 % of a turn short of their start (0.6 % of the span from it)."""
    demos, dt = _nearly_closed_circle(gap=0.003)
    return demos, Skill.fit(demos, dt, 6, order=2)


def test_gmm_arrives_on_a_closed_shape_once_the_capture_arms(closed_circle):
    """GMM cannot tell a closed shape's end from its start: both at rest, nearly at the goal. A
    capture that acts from the start either holds the point at its start (the usual radius) or,
    shrunk to leave the start out, is too small to stop the point coming round again (GMM arrived
    in 0 of 13 rollouts). The arming capture does both: every rollout travels and arrives."""
    from hsmm_drake.banks import capture_limit

    demos, skill = closed_circle
    systems = skill.systems_for("gmm")
    assert systems.capture_arming
    assert systems.capture_radius > capture_limit(systems, [x[0] for x in demos] + [skill.start])
    check = skill.arrival_check(("gmm",))
    assert check["arrived"] == check["of"] == 13
    assert skill.reproduction_check(("gmm",))["travel_ratio"] > 0.9
    steps = 3 * skill.n_steps
    free = np.zeros(steps + 1, dtype=bool)

    def last_and_travel(sy):
        """(largest distance from the goal over the last movement's length, path length), over the span"""
        X, _ = skill._integrate(skill._filter("gmm"), skill.start.copy(), steps, free, systems=sy)
        return (float(np.linalg.norm(X[-skill.n_steps:] - skill.goal, axis=1).max()) / span(demos),
                float(np.sum(np.linalg.norm(np.diff(X, axis=0), axis=1))) / span(demos))

    assert last_and_travel(systems)[0] < 0.01
    assert last_and_travel(dataclasses.replace(systems, capture_arming=False))[1] < 0.05      # held at the start
    limited = dataclasses.replace(systems, capture_arming=False,
                                  capture_radius=capture_limit(systems, [x[0] for x in demos] + [skill.start]))
    assert last_and_travel(limited)[0] > 0.3                                                 # comes round again


def test_gmm_follows_a_shape_that_ends_exactly_at_its_start():
    """Where the end at rest is the start, GMM's weights at the start are those at the end; the
    last system, whose rest point is the goal, held the point there (travel 0). Until the capture
    is armed, the release hands the last system's weight to the others near the goal, so the
    movement leaves, comes round and is captured."""
    demos, dt = _nearly_closed_circle(gap=0.0)
    skill = Skill.fit(demos, dt, 6, order=2)
    assert skill.systems_for("gmm").capture_arming
    check = skill.reproduction_check(("gmm",))
    assert check["travel_ratio"] > 0.9 and check["rmse"] < 0.05 * span(demos)
    arrival = skill.arrival_check(("gmm",))
    assert arrival["arrived"] == arrival["of"]


def test_an_arming_capture_is_the_same_in_the_drake_diagram_and_in_a_model_file(closed_circle, tmp_path,
                                                                                 monkeypatch):
    """Rollout (compiled and Python loop) = diagram step for step with the latch (the bank's
    discrete state), across the arming and the capture at the end, held or not; the model file
    keeps the flag."""
    from hsmm_drake import _rollout_kernel
    from hsmm_drake.scenes.s_shape import reproduce

    _, skill = closed_circle
    steps = 2 * skill.n_steps
    for name, hold in (("gmm", ()), ("hsmm", [(30, 60)])):
        X, H = reproduce(skill, skill.weighting(name), steps, hold)
        for compiled in (True, False):
            monkeypatch.setattr(_rollout_kernel, "ENABLED", compiled)
            Xn, Hn = skill.rollout(skill.weighting(name), n_steps=steps, hold=hold)
            np.testing.assert_array_equal(Xn, X)
            np.testing.assert_array_equal(Hn, H)
    monkeypatch.setattr(_rollout_kernel, "ENABLED", True)
    loaded = Skill.load(skill.save(tmp_path / "closed.npz"))
    assert loaded.systems.capture_arming and all(sy.capture_arming for sy in loaded.banks.values())
    np.testing.assert_array_equal(loaded.rollout("gmm", n_steps=steps)[0], skill.rollout("gmm", n_steps=steps)[0])


def test_the_capture_limit_is_half_the_metric_distance_of_the_nearest_start():
    from hsmm_drake.banks import capture_limit
    from hsmm_drake.learning.stable_ds import LinearSystems

    A = np.tile(-np.eye(4), (2, 1, 1))
    M = np.diag([4.0, 1.0, 9.0, 9.0])
    systems = LinearSystems(A=A, b=np.zeros((2, 4)), A_init=A, b_init=np.zeros((2, 4)), eps=0.1, solver="Clarabel",
                            goal=np.array([1.0, 1.0, 0.0, 0.0]), metric=M, order=2)
    # (velocities are zero at a start: only the position block counts)
    assert capture_limit(systems, [[2.0, 1.0], [1.0, 4.0]]) == pytest.approx(0.5 * 2.0)
    assert capture_limit(dataclasses.replace(systems, goal=None), [[2.0, 1.0]]) == np.inf
