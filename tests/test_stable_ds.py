"""Tests for hsmm_drake.learning.stable_ds (stable linear-system fit, Calinon et al. 2011)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsmm_drake.learning import stable_ds as sd
from hsmm_drake.learning.stable_ds import (
    LinearSystems,
    StableFitError,
    fit_stable_linear_systems,
)

# --------------------------------------------------------------------------------------------
# Data helpers (independent of the module under test)
# --------------------------------------------------------------------------------------------


def softmax_weights(X: np.ndarray, centres: np.ndarray, sigma: float) -> np.ndarray:
    """Smooth normalised RBF (softmax) weights of positions X (N, D) around centres (K, D)."""
    logits = -((X[:, None, :] - centres[None]) ** 2).sum(-1) / (2 * sigma**2)
    w = np.exp(logits - logits.max(axis=1, keepdims=True))
    return w / w.sum(axis=1, keepdims=True)


def random_systems(rng, K: int, D: int, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Random A_i with max eig(sym(A_i)) = -margin exactly (margin < 0 gives unstable A_i)."""
    A = []
    for _ in range(K):
        M = rng.normal(size=(D, D))
        A.append(M - (np.linalg.eigvalsh(0.5 * (M + M.T))[-1] + margin) * np.eye(D))
    return np.array(A), rng.normal(size=(K, D))


def blend(A: np.ndarray, b: np.ndarray, X: np.ndarray, H: np.ndarray) -> np.ndarray:
    """sum_i h_ni (A_i x_n + b_i), written with explicit loops as an independent reference."""
    Y = np.zeros_like(X)
    for i in range(A.shape[0]):
        Y += H[:, [i]] * (X @ A[i].T + b[i])
    return Y


def make_data(seed=0, K=4, D=2, N=600, margin=0.5, sigma=0.2, noise=0.0):
    """Scattered positions, softmax weights and blended velocities of known systems."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, size=(N, D))
    H = softmax_weights(X, rng.uniform(-1, 1, size=(K, D)), sigma)
    A, b = random_systems(rng, K, D, margin)
    Y = blend(A, b, X, H) + noise * rng.normal(size=(N, D))
    return X, Y, H, A, b


def blended_cost(A, b, X, Y, H) -> float:
    return float(np.sum((blend(A, b, X, H) - Y) ** 2))


def per_state_cost(A, b, X, Y, H) -> float:
    return float(sum(np.sum(H[:, [i]] ** 2 * (X @ A[i].T + b[i] - Y) ** 2) for i in range(A.shape[0])))


def blended_least_squares(X, Y, H) -> tuple[np.ndarray, np.ndarray]:
    """Unconstrained minimiser of the blended cost via np.linalg.lstsq on the full design matrix."""
    N, D = X.shape
    K = H.shape[1]
    Xa = np.hstack([X, np.ones((N, 1))])
    Phi = (H[:, :, None] * Xa[:, None, :]).reshape(N, K * (D + 1))
    W = np.linalg.lstsq(Phi, Y, rcond=None)[0].reshape(K, D + 1, D)  # W[i, f, d]
    return np.transpose(W[:, :D, :], (0, 2, 1)), W[:, D, :]


def max_sym_eig(A: np.ndarray) -> np.ndarray:
    return np.array([np.linalg.eigvalsh(0.5 * (a + a.T)).max() for a in A])


# --------------------------------------------------------------------------------------------
# Recovery
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("solver", ["clarabel", "scs"])
def test_blended_recovers_true_stable_systems(solver):
    X, Y, H, A, b = make_data(seed=1, margin=0.5)
    fit = fit_stable_linear_systems(X, Y, H, eps=1e-3, solver=solver)
    np.testing.assert_allclose(fit.A, A, atol=1e-4)
    np.testing.assert_allclose(fit.b, b, atol=1e-4)
    assert np.all(fit.max_symmetric_eigenvalues() <= -1e-3)


def test_both_formulations_recover_truth_with_one_hot_weights():
    rng = np.random.default_rng(2)
    K, D, N = 3, 2, 450
    X = rng.uniform(-1, 1, size=(N, D))
    H = np.eye(K)[np.arange(N) % K]  # hard segmentation: both costs coincide
    A, b = random_systems(rng, K, D, margin=0.3)
    Y = blend(A, b, X, H)
    for formulation in ("blended", "per_state"):
        fit = fit_stable_linear_systems(X, Y, H, formulation=formulation)
        np.testing.assert_allclose(fit.A, A, atol=1e-6)
        np.testing.assert_allclose(fit.b, b, atol=1e-6)


def test_per_state_recovers_shared_system_with_soft_weights():
    X, _, H, A, b = make_data(seed=3, K=3, margin=0.4, sigma=0.5)
    Y = X @ A[0].T + b[0]  # every state sees the same system
    fit = fit_stable_linear_systems(X, Y, H, formulation="per_state")
    for i in range(3):
        np.testing.assert_allclose(fit.A[i], A[0], atol=1e-6)
        np.testing.assert_allclose(fit.b[i], b[0], atol=1e-6)
    np.testing.assert_allclose(fit.A_init, fit.A, atol=1e-6)  # constraint inactive


def test_list_of_demos_of_different_lengths_equals_stacked_data():
    X, Y, H, _, _ = make_data(seed=4, noise=0.01)
    cut = [0, 250, 600]
    parts = [slice(cut[j], cut[j + 1]) for j in range(2)]
    fit_list = fit_stable_linear_systems([X[s] for s in parts], [Y[s] for s in parts], [H[s] for s in parts])
    fit_one = fit_stable_linear_systems(X, Y, H)
    np.testing.assert_allclose(fit_list.A, fit_one.A, atol=1e-9)
    np.testing.assert_allclose(fit_list.b, fit_one.b, atol=1e-9)


@pytest.mark.parametrize("formulation", ["blended", "per_state"])
def test_unit_invariance_mm_versus_m(formulation):
    X, Y, H, _, _ = make_data(seed=5, margin=-0.3, noise=0.01)
    fit_m = fit_stable_linear_systems(X, Y, H, formulation=formulation)
    fit_mm = fit_stable_linear_systems(1e3 * X, 1e3 * Y, H, formulation=formulation)
    np.testing.assert_allclose(fit_mm.A, fit_m.A, atol=1e-4)  # parameter accuracy ~ solver tolerance
    np.testing.assert_allclose(fit_mm.b, 1e3 * fit_m.b, atol=1e-1)
    cost = blended_cost if formulation == "blended" else per_state_cost
    assert cost(fit_mm.A, fit_mm.b, 1e3 * X, 1e3 * Y, H) == pytest.approx(1e6 * cost(fit_m.A, fit_m.b, X, Y, H), rel=1e-8)


# --------------------------------------------------------------------------------------------
# Active constraint and closed form
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("formulation", ["blended", "per_state"])
def test_active_constraint_on_unstable_data(formulation):
    eps = 1e-2
    X, Y, H, A, b = make_data(seed=6, margin=-0.5, noise=0.01)
    assert np.all(max_sym_eig(A) > 0)
    fit = fit_stable_linear_systems(X, Y, H, eps=eps, formulation=formulation)
    assert np.any(max_sym_eig(fit.A_init) > 0)
    lam = fit.max_symmetric_eigenvalues()
    assert np.all(lam <= -eps)
    assert np.any(np.isclose(lam, -eps, atol=1e-5))  # at least one LMI is active
    if formulation == "blended":
        A_ls, b_ls = blended_least_squares(X, Y, H)
        assert max_sym_eig(A_ls).max() > 0
        assert blended_cost(fit.A, fit.b, X, Y, H) >= blended_cost(A_ls, b_ls, X, Y, H)
    else:
        assert per_state_cost(fit.A, fit.b, X, Y, H) >= per_state_cost(fit.A_init, fit.b_init, X, Y, H)


def closed_form_1d(x, y, h, eps, formulation):
    """Constrained optimum of the K=1, D=1 problem: weighted LS, then clip a to -eps and refit b."""
    if formulation == "blended":  # residual h (a x + b) - y
        F, t = np.stack([h * x, h], 1), y
    else:  # residual h (a x + b - y)
        F, t = np.stack([h * x, h], 1), h * y
    a, b0 = np.linalg.lstsq(F, t, rcond=None)[0]
    if a <= -eps:
        return a, b0
    a = -eps
    r = t - a * F[:, 0]
    return a, float(F[:, 1] @ r / (F[:, 1] @ F[:, 1]))


@pytest.mark.parametrize("formulation", ["blended", "per_state"])
@pytest.mark.parametrize("slope", [0.7, -0.4])
def test_k1_d1_matches_closed_form(formulation, slope):
    rng = np.random.default_rng(7)
    N, eps = 300, 1e-2
    x = rng.uniform(-2, 3, size=N)
    h = rng.uniform(0.2, 1.0, size=N)
    y = slope * x + 0.5 + 0.05 * rng.normal(size=N)
    fit = fit_stable_linear_systems(x[:, None], y[:, None], h[:, None], eps=eps, formulation=formulation)
    a, b = closed_form_1d(x, y, h, eps, formulation)
    assert fit.A[0, 0, 0] == pytest.approx(a, abs=1e-6)
    assert fit.b[0, 0] == pytest.approx(b, abs=1e-6)
    assert fit.A[0, 0, 0] <= -eps


# --------------------------------------------------------------------------------------------
# Target-centred option
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("formulation", ["blended", "per_state"])
def test_target_centred_fit_has_shared_attractor_and_lyapunov_decrease(formulation):
    eps = 5e-2
    X, Y, H, _, _ = make_data(seed=8, K=5, D=3, margin=-0.2, noise=0.05)
    target = np.array([0.3, -0.2, 0.1])
    fit = fit_stable_linear_systems(X, Y, H, eps=eps, target=target, formulation=formulation)
    np.testing.assert_allclose(np.einsum("kde,e->kd", fit.A, target) + fit.b, 0.0, atol=1e-8)
    np.testing.assert_allclose(np.einsum("kde,e->kd", fit.A_init, target) + fit.b_init, 0.0, atol=1e-8)
    rng = np.random.default_rng(9)
    P = rng.normal(scale=2.0, size=(500, 3))
    W = rng.dirichlet(np.ones(5), size=500)  # random convex weights, independent of x
    e = P - target
    Vdot = 2 * np.sum(e * fit.velocity(P, W), axis=1)
    assert np.all(Vdot < 0)
    assert np.all(Vdot <= -2 * eps * np.sum(e**2, axis=1) * (1 - 1e-9))


# --------------------------------------------------------------------------------------------
# Solvers
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("formulation", ["blended", "per_state"])
def test_clarabel_and_scs_agree(formulation):
    X, Y, H, _, _ = make_data(seed=10, margin=-0.5, noise=0.01)
    fc = fit_stable_linear_systems(X, Y, H, solver="clarabel", formulation=formulation)
    fs = fit_stable_linear_systems(X, Y, H, solver="SCS", formulation=formulation)
    assert fc.solver == "Clarabel" and fs.solver == "SCS"
    np.testing.assert_allclose(fs.A, fc.A, atol=1e-3)
    np.testing.assert_allclose(fs.b, fc.b, atol=1e-3)
    assert np.all(fs.max_symmetric_eigenvalues() <= -fs.eps)


def path_demo(K=6, n=600):
    """One noisy S-like 2-D path with time-based softmax weights (ill-conditioned blended fit)."""
    rng = np.random.default_rng(15)
    t = np.linspace(0.0, 1.0, n)
    x = np.stack([np.sin(np.pi * t), np.sin(2 * np.pi * t)], 1) * (1 - t[:, None])
    xd = np.gradient(x, t, axis=0) + 0.01 * rng.normal(size=x.shape)
    logits = -((t[:, None] - np.linspace(0, 1, K)[None]) ** 2) / (2 * (0.6 / K) ** 2)
    H = np.exp(logits - logits.max(axis=1, keepdims=True))
    return x, xd, H / H.sum(axis=1, keepdims=True)


@pytest.mark.parametrize("formulation", ["blended", "per_state"])
def test_clarabel_reaches_the_optimum_on_ill_conditioned_path_data(formulation):
    X, Y, H = path_demo()
    cost = blended_cost if formulation == "blended" else per_state_cost
    fc = fit_stable_linear_systems(X, Y, H, formulation=formulation)
    fs = fit_stable_linear_systems(X, Y, H, formulation=formulation, solver="scs")
    assert cost(fc.A, fc.b, X, Y, H) <= cost(fs.A, fs.b, X, Y, H) * (1 + 1e-6)
    # A feasible competitor: the LS init shifted into the constraint set.
    shift = np.maximum(max_sym_eig(fc.A_init) + fc.eps, 0.0)
    A_feas = fc.A_init - shift[:, None, None] * np.eye(2)
    assert cost(fc.A, fc.b, X, Y, H) <= cost(A_feas, fc.b_init, X, Y, H)


def test_solver_failure_raises_stable_fit_error_naming_solver(monkeypatch):
    X, Y, H, _, _ = make_data(seed=11, margin=-0.5)
    monkeypatch.setattr(sd, "_CLARABEL_OPTIONS", {"max_iter": 1})
    with pytest.raises(StableFitError, match=r"Clarabel.*kIterationLimit"):
        fit_stable_linear_systems(X, Y, H)
    monkeypatch.setattr(sd, "_SCS_OPTIONS", {"max_iters": 1})
    with pytest.raises(StableFitError, match="SCS"):
        fit_stable_linear_systems(X, Y, H, solver="scs")


def _successful_result():
    from pydrake.solvers import MathematicalProgram, Solve

    prog = MathematicalProgram()
    prog.NewContinuousVariables(1, "x")
    return Solve(prog)


def test_margin_violation_raises_stable_fit_error_naming_systems():
    A = np.stack([-np.eye(2), np.array([[0.5, 0.0], [0.0, -1.0]])])
    with pytest.raises(StableFitError, match=r"solver Clarabel.*system 1: max eig 0\.5"):
        sd._verify_stability(A, np.zeros((2, 2)), 1e-3, _successful_result(), "Clarabel", np.zeros(2))


def test_tolerance_level_violation_is_projected():
    eps = 1e-3
    A = np.array([[[-eps + 1e-9, 0.2], [-0.2, -0.5]]])
    b = np.array([[0.1, 0.2]])
    centre = np.array([1.0, -2.0])
    A2, b2 = sd._verify_stability(A, b, eps, _successful_result(), "SCS", centre)
    assert max_sym_eig(A2).max() <= -eps
    np.testing.assert_allclose(A2[0] @ centre + b2[0], A[0] @ centre + b[0], atol=1e-14)
    np.testing.assert_allclose(A2[0] - A[0], -(A[0, 0, 0] - A2[0, 0, 0]) * np.eye(2), atol=1e-15)


# --------------------------------------------------------------------------------------------
# Input validation
# --------------------------------------------------------------------------------------------


def _good(N=50, D=2, K=3, seed=12):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(N, D)), rng.normal(size=(N, D)), rng.dirichlet(np.ones(K), size=N)


def _with(arr, idx, value):
    out = arr.copy()
    out[idx] = value
    return out


X0, Y0, H0 = _good()
BAD_INPUTS = [
    ((_with(X0, (3, 1), np.nan), Y0, H0), {}, r"positions\[0\] contains NaN or inf"),
    ((X0, _with(Y0, (0, 0), np.inf), H0), {}, r"velocities\[0\] contains NaN or inf"),
    ((X0, Y0, _with(H0, (5, 2), np.nan)), {}, r"weights\[0\] contains NaN or inf"),
    ((X0, Y0[:-1], H0), {}, "mismatched number of samples"),
    ((X0, Y0, H0[:-2]), {}, "mismatched number of samples"),
    (([X0, X0[:, :1]], [Y0, Y0[:, :1]], [H0, H0]), {}, "demonstration 1: mismatched dimension D"),
    ((X0, Y0[:, :1], H0), {}, "mismatched dimension D"),
    ((X0, Y0, _with(H0, (4, 0), -0.1)), {}, "negative entries"),
    (([X0, X0], [Y0, Y0], [H0, H0[:, :2]]), {}, "weights have K=2 columns, expected K=3"),
    (([X0, X0], [Y0, Y0], [H0]), {}, "number of demonstrations differs"),
    ((X0, Y0, H0), {"eps": 0.0}, "eps must be a finite positive"),
    ((X0, Y0, H0), {"eps": -1e-3}, "eps must be a finite positive"),
    ((X0, Y0, H0), {"target": np.zeros(3)}, "target must have shape \\(2,\\) or \\(3, 2\\)"),
    ((X0, Y0, H0), {"target": np.array([0.0, np.nan])}, "target contains NaN"),
    ((X0[:2], Y0[:2], H0[:2]), {}, "too few samples"),
    (([], [], []), {}, "empty list"),
    ((X0, Y0, H0), {"solver": "csdp"}, "unknown solver 'csdp'; valid names are clarabel, scs"),
    ((X0, Y0, H0), {"formulation": "joint"}, "unknown formulation 'joint'; valid names are blended, per_state"),
    ((X0[:, 0], Y0, H0), {}, r"positions\[0\] must be 2-D"),
    ((X0, Y0, np.zeros((50, 0))), {}, "at least one column"),
]


@pytest.mark.parametrize(("args", "kwargs", "match"), BAD_INPUTS)
def test_bad_inputs_raise_value_error(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        fit_stable_linear_systems(*args, **kwargs)


def test_underdetermined_fit_warns():
    X, Y, H = _good(N=10, D=2, K=4)  # 10 < K (D + 1) = 12
    with pytest.warns(UserWarning, match="under-determined"):
        fit = fit_stable_linear_systems(X, Y, H)
    assert np.all(fit.max_symmetric_eigenvalues() <= -fit.eps)


# --------------------------------------------------------------------------------------------
# LinearSystems behaviour
# --------------------------------------------------------------------------------------------


def test_linear_systems_velocity_and_properties():
    X, Y, H, _, _ = make_data(seed=13, K=3, D=2, N=200, noise=0.01)
    fit = fit_stable_linear_systems(X, Y, H)
    assert isinstance(fit, LinearSystems)
    assert (fit.n_systems, fit.n_dims) == (3, 2)
    assert fit.A.shape == fit.A_init.shape == (3, 2, 2) and fit.b.shape == fit.b_init.shape == (3, 2)
    np.testing.assert_allclose(fit.velocity(X, H), blend(fit.A, fit.b, X, H), atol=1e-12)
    np.testing.assert_allclose(fit.velocity(X[7], H[7]), blend(fit.A, fit.b, X[7:8], H[7:8])[0], atol=1e-12)
    np.testing.assert_allclose(fit.max_symmetric_eigenvalues(), max_sym_eig(fit.A), atol=1e-12)
    with pytest.raises(ValueError, match="h must have shape"):
        fit.velocity(X, H[:, :2])
    with pytest.raises(ValueError, match="both be 1-D or both 2-D"):
        fit.velocity(X[0], H)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fit.eps = 1.0  # type: ignore[misc]


def test_fit_is_fast_enough():
    X, Y, H, _, _ = make_data(seed=14, K=6, D=2, N=1000, margin=-0.2, noise=0.01)
    fit_stable_linear_systems(X, Y, H)  # warm-up
    t0 = time.perf_counter()
    fit_stable_linear_systems(X, Y, H)
    assert time.perf_counter() - t0 < 1.0  # target 0.2 s; generous bound against slow CI


# --------------------------------------------------------------------------------------------
# Property test
# --------------------------------------------------------------------------------------------


@pytest.mark.filterwarnings("ignore:few samples")
@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    K=st.integers(1, 4),
    D=st.integers(1, 3),
    N=st.integers(15, 80),
    log_eps=st.floats(-4, 0),
    log_scale=st.integers(-3, 3),
    formulation=st.sampled_from(["blended", "per_state"]),
    use_target=st.booleans(),
)
def test_property_every_system_meets_the_margin(seed, K, D, N, log_eps, log_scale, formulation, use_target):
    rng = np.random.default_rng(seed)
    scale = 10.0**log_scale
    X = scale * rng.normal(size=(N, D))
    Y = scale * rng.normal(size=(N, D)) + X @ rng.normal(scale=3, size=(D, D)).T
    H = rng.dirichlet(np.full(K, 0.3), size=N)
    eps = 10.0**log_eps
    target = scale * rng.normal(size=D) if use_target else None
    fit = fit_stable_linear_systems(X, Y, H, eps=eps, target=target, formulation=formulation)
    assert np.all(fit.max_symmetric_eigenvalues() <= -eps)
    assert np.all(max_sym_eig(fit.A) <= -eps * (1 - 1e-9))


def test_per_system_targets_make_each_system_contract_to_its_own_point():
    rng = np.random.default_rng(11)
    K, D, N = 3, 2, 400
    targets = rng.normal(size=(K, D))
    X = rng.normal(size=(N, D))
    H = rng.dirichlet(np.ones(K), size=N)
    A_true = np.array([-(1.5 + i) * np.eye(D) for i in range(K)])
    Y = np.einsum("nk,kij,nkj->ni", H, A_true, X[:, None, :] - targets[None])
    for formulation in ("blended", "per_state"):
        fit = fit_stable_linear_systems(X, Y, H, target=targets, eps=0.5, formulation=formulation)
        np.testing.assert_allclose(np.einsum("kij,kj->ki", fit.A, targets) + fit.b, 0.0, atol=1e-9)
        assert np.all(fit.max_symmetric_eigenvalues() <= -0.5 * (1 - 1e-6))
        if formulation == "blended":
            np.testing.assert_allclose(fit.A, A_true, atol=1e-4)
