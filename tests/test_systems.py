"""Drake systems of the 2-D experiment against their formulas."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from hsmm_drake.systems.bank import LinearSystemBank
from hsmm_drake.systems.point_plant import KinematicPointPlant
from hsmm_drake.systems.weighter import HsmmWeighter
from hsmm_drake.weighting import MECHANISMS, make_weighting

from helpers import left_right_hsmm


def _options(name):
    return {"generalized": {"w1": 0.5, "w2": 0.8}, "timespace": {"time": 0.5}}.get(name, {})


def test_bank_output_is_the_blended_field():
    rng = np.random.default_rng(0)
    A, b = rng.normal(size=(4, 3, 3)), rng.normal(size=(4, 3))
    bank = LinearSystemBank(A, b)
    ctx = bank.CreateDefaultContext()
    x, h = rng.normal(size=3), rng.dirichlet(np.ones(4))
    bank.GetInputPort("position").FixValue(ctx, x)
    bank.GetInputPort("weights").FixValue(ctx, h)
    expected = sum(h[i] * (A[i] @ x + b[i]) for i in range(4))
    np.testing.assert_allclose(bank.GetOutputPort("velocity_command").Eval(ctx), expected, atol=1e-12)
    assert bank.HasDirectFeedthrough(0, 0) and bank.HasDirectFeedthrough(1, 0)


def _literal_release(h, s):
    """The release written out: the last weight shrinks by (1 - s), the others grow in proportion
    to theirs by what it lost (the first takes it when they hold nothing)."""
    K = len(h)
    if K == 1 or s == 0.0:
        return h
    lost, others = s * h[-1], h[:-1].sum()
    out = np.array(h, dtype=float)
    out[-1] = h[-1] - lost
    if others > 1e-12:
        out[:-1] = h[:-1] + lost * h[:-1] / others
    else:
        out[0] += lost
    return out


def test_compiled_blend_equals_numpy_and_the_literal_capture_formula():
    """blend_velocity (numba) = blend_velocity_numpy = sum_i h'_i (A_i x + b_i), h' the weights
    handed over to the last system within the capture radius (measured in a metric M: the identity or
    a random SPD matrix), or with the release away from it, on random cases inside and beyond it
    (weights on the last system alone among them)."""
    from hsmm_drake._kernels import blend_velocity, blend_velocity_numpy
    rng = np.random.default_rng(3)
    for case in range(400):
        K, D = rng.integers(1, 6), rng.integers(1, 4)
        A, b = rng.normal(size=(K, D, D)), rng.normal(size=(K, D))
        goal, radius = rng.normal(size=D), float(rng.choice([0.0, rng.uniform(0.1, 2.0)]))
        x, h = goal + rng.normal(size=D), rng.dirichlet(np.ones(K)) if case % 7 else np.eye(K)[-1]
        G = rng.normal(size=(D, D))
        M = np.eye(D) if rng.random() < 0.5 else G @ G.T + 0.1 * np.eye(D)
        d = np.sqrt((x - goal) @ M @ (x - goal))
        s = min(1.0, max(0.0, 2 * (radius - d) / radius)) if radius else 0.0
        release = bool(case % 2)
        blended = _literal_release(h, s) if release else (1 - s) * h + s * np.eye(K)[-1]
        expected = sum(blended[i] * (A[i] @ x + b[i]) for i in range(K))
        for kernel in (blend_velocity, blend_velocity_numpy):
            out = np.empty(D)
            assert kernel(A.reshape(K * D, D), b, goal, M, radius, release, x, h.copy(), out)
            np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-12)
    for bad_x, bad_h in (([np.nan], [1.0]), ([0.0], [np.inf]), ([0.0], [-1e-6])):
        for kernel in (blend_velocity, blend_velocity_numpy):
            assert not kernel(np.ones((1, 1)), np.zeros((1, 1)), np.zeros(1), np.eye(1), 0.0, False,
                              np.array(bad_x), np.array(bad_h), np.empty(1))


def test_the_arming_distance_is_the_metric_distance():
    from hsmm_drake._kernels import metric_distance2, metric_distance2_numpy
    rng = np.random.default_rng(4)
    for _ in range(50):
        D = int(rng.integers(1, 5))
        G = rng.normal(size=(D, D))
        M, x, g = G @ G.T + 0.1 * np.eye(D), rng.normal(size=D), rng.normal(size=D)
        for kernel in (metric_distance2, metric_distance2_numpy):
            assert kernel(x, g, M) == pytest.approx((x - g) @ M @ (x - g), rel=1e-12)


def test_an_arming_bank_captures_only_once_the_point_has_been_twice_the_radius_away():
    """The bank's latch, stepped by hand: inside the ball from the start, the weights are released
    from the last system; once the position has been 2 r from the goal (and the periodic update
    has seen it), the capture acts inside r as without arming; initialization clears the latch."""
    from pydrake.systems.analysis import Simulator

    rng = np.random.default_rng(5)
    K, D, r = 3, 2, 0.5
    goal = np.array([1.0, -1.0])
    A = np.stack([-np.eye(D) * (k + 1) for k in range(K)])
    b = rng.normal(size=(K, D))
    b[-1] = -A[-1] @ goal
    h = np.array([0.5, 0.3, 0.2])
    plain = LinearSystemBank(A, b, goal, r)
    bank = LinearSystemBank(A, b, goal, r, capture_arming=True, period=0.01)
    near, far = goal + [0.1, 0.0], goal + [2.5 * r, 0.0]

    def command(system, context, x):
        system.GetInputPort("position").FixValue(context, x)
        system.GetInputPort("weights").FixValue(context, h)
        return system.GetOutputPort("velocity_command").Eval(context).copy()

    s = min(1.0, 2.0 * (r - 0.1) / r)
    uncaptured = sum(_literal_release(h, s)[i] * (A[i] @ near + b[i]) for i in range(K))     # released
    simulator = Simulator(bank)
    context = simulator.get_mutable_context()
    bank.GetInputPort("position").FixValue(context, near)
    bank.GetInputPort("weights").FixValue(context, h)
    simulator.Initialize()
    simulator.AdvanceTo(0.05)                       # five updates inside the ball: still not armed
    np.testing.assert_allclose(command(bank, context, near), uncaptured, rtol=1e-12)
    np.testing.assert_allclose(command(bank, context, far), command(plain, plain.CreateDefaultContext(), far))
    simulator.AdvanceTo(0.06)                       # an update sees the point far away: armed
    captured = command(plain, plain.CreateDefaultContext(), near)
    np.testing.assert_allclose(command(bank, context, near), captured, rtol=1e-12)
    assert not np.allclose(captured, uncaptured)
    simulator.Initialize()                          # a new run starts disarmed
    np.testing.assert_allclose(command(bank, context, near), uncaptured, rtol=1e-12)
    with pytest.raises(ValueError, match="needs the loop's period"):
        LinearSystemBank(A, b, goal, r, capture_arming=True)
    with pytest.raises(ValueError, match="capture_arming needs a capture_radius"):
        LinearSystemBank(A, b, goal, 0.0, capture_arming=True, period=0.01)


def test_bank_rejects_mismatched_sizes():
    with pytest.raises(ValueError, match="b must have shape \\(4, 3\\)"):
        LinearSystemBank(np.zeros((4, 3, 3)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="A must have shape \\(K, D, D\\)"):
        LinearSystemBank(np.zeros((4, 3, 2)), np.zeros((4, 3)))


def _weighter_case(name, seed, sampled):
    """(weighter, its simulator initialized at X[0], port, X, reference weights of X)."""
    model = left_right_hsmm(K=3)
    X = model.sample(random_state=seed)[0][:20]
    weighter = HsmmWeighter(make_weighting(name, model, **_options(name)), period=0.01, sampled=sampled)
    reference = make_weighting(name, model, **_options(name)).run(X)
    sim = Simulator(weighter)
    port = weighter.GetInputPort("position")
    port.FixValue(sim.get_mutable_context(), X[0])
    sim.Initialize()
    return weighter, sim, port, X, reference


@pytest.mark.parametrize("name", MECHANISMS)
def test_weighter_output_is_the_filter_step_and_updates_commit_it(name):
    weighter, sim, port, X, reference = _weighter_case(name, seed=0, sampled=False)
    assert weighter.get_input_port().size() == 2 and weighter.get_output_port().size() == 3
    assert weighter.HasDirectFeedthrough(0, 0)
    ctx = sim.get_mutable_context()
    for n, x in enumerate(X):
        port.FixValue(ctx, x)
        np.testing.assert_allclose(weighter.GetOutputPort("weights").Eval(ctx), reference[n], atol=1e-14)
        sim.AdvanceTo((n + 1) * 0.01)           # the periodic update at n * 0.01 commits step n


@pytest.mark.parametrize("name", MECHANISMS)
def test_sampled_weighter_holds_the_step_of_each_update(name):
    weighter, sim, port, X, reference = _weighter_case(name, seed=1, sampled=True)
    assert not weighter.HasDirectFeedthrough(0, 0)
    ctx = sim.get_mutable_context()
    np.testing.assert_allclose(weighter.GetOutputPort("weights").Eval(ctx), reference[0], atol=1e-14)
    for n, x in enumerate(X):
        port.FixValue(ctx, x)
        sim.AdvanceTo((n + 0.5) * 0.01)         # the update at n * 0.01 takes x_n
        np.testing.assert_allclose(weighter.GetOutputPort("weights").Eval(ctx), reference[n], atol=1e-14)
        port.FixValue(ctx, X[0] + 5.0)          # a position between updates changes nothing
        np.testing.assert_allclose(weighter.GetOutputPort("weights").Eval(ctx), reference[n], atol=1e-14)


def test_weighter_rejects_positions_of_the_wrong_size():
    weighter = HsmmWeighter(make_weighting("hsmm", left_right_hsmm()), period=0.01)
    builder = DiagramBuilder()
    builder.AddSystem(weighter)
    from pydrake.systems.primitives import ConstantVectorSource
    src = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    with pytest.raises(RuntimeError, match="[Mm]ismatched"):
        builder.Connect(src.get_output_port(), weighter.get_input_port())
    with pytest.raises(ValueError, match="period must be > 0"):
        HsmmWeighter(make_weighting("gmm", left_right_hsmm()), period=0.0)


def test_point_plant_integrates_and_holds():
    plant = KinematicPointPlant([1.0, 2.0], dt=0.1, hold_intervals=[(3, 4)])
    builder = DiagramBuilder()
    builder.AddSystem(plant)
    from pydrake.systems.primitives import ConstantVectorSource
    src = builder.AddSystem(ConstantVectorSource(np.array([1.0, -1.0])))
    builder.Connect(src.get_output_port(), plant.get_input_port())
    log = LogVectorOutput(plant.get_output_port(), builder, 0.1)
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(0.65)
    X = log.FindLog(sim.get_context()).data().T
    # steps 1, 2 move; 3, 4 are held; 5, 6 move
    expected_x = 1.0 + 0.1 * np.array([0, 1, 2, 2, 2, 3, 4])
    np.testing.assert_allclose(X[:, 0], expected_x, atol=1e-12)
    assert not plant.HasDirectFeedthrough(0, 0)
    with pytest.raises(ValueError, match="hold interval"):
        KinematicPointPlant([0.0], 0.1, [(5, 2)])


@pytest.mark.parametrize("name", ["hsmm", "gmm", "generalized"])
def test_closed_loop_diagram_equals_a_plain_numpy_loop(name):
    from hsmm_drake.learning.stable_ds import LinearSystems
    from hsmm_drake.scenes.s_shape import reproduce
    from hsmm_drake.skill import Skill
    model = left_right_hsmm(K=3)
    A = np.array([-2.0 * np.eye(2)] * 3)
    b = -np.einsum("kij,kj->ki", A, model.means_)
    systems = LinearSystems(A=A, b=b, A_init=A, b_init=b, eps=1e-3, solver="test")
    skill = Skill(model, systems, 0.05, model.means_[0] + 0.3, 60)
    X, H = reproduce(skill, make_weighting(name, model, **_options(name)), 60, [(10, 20)])
    w = make_weighting(name, model, **_options(name))
    x = model.means_[0] + 0.3
    for n in range(1, 61):            # the reference loop follows the diagram's own states
        h = w.step(X[n - 1])
        np.testing.assert_allclose(X[n - 1], x, rtol=1e-12, atol=1e-14)   # the compiled blend sums
        np.testing.assert_allclose(H[n - 1], h, rtol=1e-12, atol=1e-14)   # in another order
        if not 10 <= n <= 20:
            x = X[n - 1] + 0.05 * (h @ (A @ X[n - 1] + b))


def test_systems_name_the_port_that_receives_a_non_finite_value():
    from pydrake.systems.analysis import Simulator
    from hsmm_drake.systems.point_plant import KinematicPointPlant
    bank = LinearSystemBank(-np.eye(2)[None], np.zeros((1, 2)))
    context = bank.CreateDefaultContext()
    bank.GetInputPort("position").FixValue(context, [np.nan, 0.0])
    bank.GetInputPort("weights").FixValue(context, [1.0])
    with pytest.raises(ValueError, match="'position' must be finite"):
        bank.GetOutputPort("velocity_command").Eval(context)
    bank.GetInputPort("position").FixValue(context, [0.0, 0.0])
    bank.GetInputPort("weights").FixValue(context, [-1.0])
    with pytest.raises(ValueError, match="non-negative"):
        bank.GetOutputPort("velocity_command").Eval(context)
    plant = KinematicPointPlant([0.0, 0.0], 0.1)
    simulator = Simulator(plant)
    plant.GetInputPort("velocity_command").FixValue(simulator.get_mutable_context(), [np.inf, 0.0])
    with pytest.raises(ValueError, match="'velocity_command' is not finite"):
        simulator.AdvanceTo(0.5)
    for bad, match in (({"A": np.zeros((0, 2, 2)), "b": np.zeros((0, 2))}, "K, D >= 1"),
                       ({"A": np.full((1, 2, 2), np.nan), "b": np.zeros((1, 2))}, "A contains NaN")):
        with pytest.raises(ValueError, match=match):
            LinearSystemBank(**bad)
    with pytest.raises(TypeError, match="dt must be a real number"):
        KinematicPointPlant([0.0], "0.1")
