"""Second-order linear systems on the state z = (x, v) (the paper's footnote 1).

Each system drives the acceleration, ``vdot = A_i z + b_i`` with A_i (D, 2D), so on the full state

    zdot = F_i z + c_i,   F_i = [[0, I], [A_i]],   c_i = (0, b_i).

The blend ``zdot = sum_i h_i (F_i z + c_i)`` is eq. (1) on z: a point can pass the same place
twice in opposite directions (a retraced stroke) and follow a speed profile, which a first-order
field on x cannot.

Stability. One metric P on the full state is fixed before the fit: the Lyapunov matrix of a
reference critically damped oscillator of natural frequency ``omega`` (``xddot = -omega^2 x -
2 omega xdot``, per coordinate). Every system is then fitted under the LMI
``F_i^T P + P F_i <= -2 eps P`` (and, with an Euler step, ``||I + step F_i||_P <= 1 - step eps``),
linear in A_i because P is fixed. So every system, and every convex blend of them with weights
that do not depend on z, contracts in P; with all systems pinned to the goal z* = (x*, 0),
``V = (z - z*)^T P (z - z*)`` decreases along the blend for **any** convex weights (the certified
formulation). The frequency is chosen from a few candidates by the constrained fit's cost.

A system pinned to a point t has ``b_i = -A_i[:, :D] t``: its equilibrium is (t, 0). The fit is
the same convex program as :mod:`hsmm_drake.learning.stable_ds` (blended residual of the
accelerations, per-state least squares as the initial guess), in dimensionless units: positions
over their scale s, time over 1 / omega.
"""

from __future__ import annotations


import functools
import math

import numpy as np

from .solve_together import raise_unexpected, run_together
from .stable_ds import (
    FORMULATIONS,
    SOLVERS,
    LinearSystems,
    StableFitError,
    _Data,
    _quadratic_cost,
    _solve,
    _status_text,
    _validate_choice,
    _validate_eps,
    _validate_target,
    _weighted_least_squares,
    contraction_rates,
    euler_norms,
)

__all__ = ["fit_second_order_systems", "metric_frequency", "reference_metric", "state_of", "OMEGA_FACTORS"]

#: Candidate reference frequencies, in units of 1 / (mean demonstration duration).
OMEGA_FACTORS = (6.0, 12.0, 24.0)
_MARGIN_TOL = 1e-6


def state_of(positions: np.ndarray, dt: float) -> np.ndarray:
    """(N, 2D) the state (x, v) of a sampled path, v by central differences (np.gradient)."""
    x = np.asarray(positions, dtype=float)
    v = np.gradient(x, dt, axis=0) if len(x) > 1 else np.zeros_like(x)
    return np.hstack([x, v])


@functools.lru_cache(maxsize=1)
def _reference_p0() -> np.ndarray:
    """P0 solving ``F0^T P0 + P0 F0 = -I`` for F0 = [[0, 1], [-1, -2]]."""
    from scipy.linalg import solve_continuous_lyapunov

    F0 = np.array([[0.0, 1.0], [-1.0, -2.0]])
    return solve_continuous_lyapunov(F0.T, -np.eye(2))


def reference_metric(D: int, omega: float, scale: float = 1.0) -> tuple[np.ndarray, float]:
    """P (2D, 2D) and its rate: the Lyapunov matrix of ``xddot = -omega^2 x - 2 omega xdot``.

    In dimensionless coordinates (x / scale, v / (omega scale)) and time omega t, the oscillator is
    F0 = [[0, 1], [-1, -2]]; P0 solves ``F0^T P0 + P0 F0 = -I``. The returned rate is how fast V
    contracts along the reference in physical time: ``F^T P + P F <= 2 rate P`` with rate < 0.
    """
    F0 = np.array([[0.0, 1.0], [-1.0, -2.0]])
    P0 = _reference_p0()
    T = np.diag([1.0 / scale, 1.0 / (omega * scale)])
    P = np.kron(T @ P0 @ T, np.eye(D))
    L = np.linalg.cholesky(P0)
    M = L.T @ F0 @ np.linalg.inv(L.T)
    rate = omega * float(np.linalg.eigvalsh(0.5 * (M + M.T))[-1])
    return 0.5 * (P + P.T), rate


def metric_frequency(P: np.ndarray, D: int) -> float:
    """The omega of :func:`reference_metric` that gave P (2D, 2D): its position and velocity
    blocks differ by omega^2 times those of the dimensionless P0."""
    P0 = _reference_p0()
    return float(math.sqrt(P[0, 0] / P[D, D] * P0[1, 1] / P0[0, 0]))


def full_matrices(A: np.ndarray) -> np.ndarray:
    """(K, 2D, 2D) F_i = [[0, I], [A_i]] from the acceleration rows A (K, D, 2D)."""
    K, D, _ = A.shape
    F = np.zeros((K, 2 * D, 2 * D))
    F[:, :D, D:] = np.eye(D)
    F[:, D:, :] = A
    return F


def fit_second_order_systems(states, accelerations, weights, *, omega: float | None = None, duration: float,
                             eps: float, target=None, certified: bool = False, capture_radius: float = 0.0,
                             step: float | None = None, formulation: str = "blended",
                             solver: str = "clarabel", terminal_eps: float | None = None) -> LinearSystems:
    """Fit K second-order systems ``vdot = A_i z + b_i`` that contract in one metric P.

    Args:
        states: list of (N_m, 2D) arrays z = (x, v).
        accelerations: list of (N_m, D) arrays, the demonstrated accelerations.
        weights: list of (N_m, K) state weights.
        omega: the reference frequency (1/s) of the metric; None: the best of
            ``OMEGA_FACTORS / duration`` by the constrained cost.
        duration: the demonstrations' mean duration (s), the unit of the candidate frequencies.
        eps: contraction margin (1/s) in P.
        target: None (every system free), a (D,) goal for all, or K entries None / (D,) point.
        certified: all systems share the goal and P is stored as their certificate.
        capture_radius: the blend hands over to the last system within this P-distance of the goal.
        step: Euler step (s) at which every map ``I + step F_i`` contracts in P too.
        terminal_eps: a larger margin for the last system (as in
            :func:`~hsmm_drake.learning.stable_ds.fit_stable_linear_systems`).

    Returns:
        :class:`LinearSystems` on the full state (A (K, 2D, 2D), b (K, 2D)), with ``metric`` P.
    """
    Z = [np.asarray(z, dtype=float) for z in states]
    Y = [np.asarray(a, dtype=float) for a in accelerations]
    H = [np.asarray(h, dtype=float) for h in weights]
    if not (len(Z) == len(Y) == len(H)) or not Z:
        raise ValueError("states, accelerations and weights must list the same demonstrations")
    D2 = Z[0].shape[1]
    if D2 % 2:
        raise ValueError(f"a second-order state has an even number of columns (x, v), got {D2}")
    D, K = D2 // 2, H[0].shape[1]
    Zs, Ys, Hs = np.vstack(Z), np.vstack(Y), np.vstack(H)
    if Ys.shape[1] != D or Hs.shape[0] != Zs.shape[0] or Ys.shape[0] != Zs.shape[0]:
        raise ValueError(f"shapes do not match: states {Zs.shape}, accelerations {Ys.shape}, weights {Hs.shape}")
    if not (np.all(np.isfinite(Zs)) and np.all(np.isfinite(Ys)) and np.all(np.isfinite(Hs))):
        raise ValueError("states, accelerations and weights must be finite")
    eps = _validate_eps(eps)
    targets = _validate_target(target, D, K)
    formulation = _validate_choice(formulation, FORMULATIONS, "formulation")
    solver = _validate_choice(solver, SOLVERS, "solver")
    if certified and (targets[0] is None or any(t is None or not np.array_equal(t, targets[0]) for t in targets)):
        raise ValueError("certified second-order systems need one shared target")
    if capture_radius and targets[-1] is None:
        raise ValueError("capture_radius needs the last system pinned to the goal")
    omegas = [float(omega)] if omega is not None else [f / duration for f in OMEGA_FACTORS]
    margin = eps if terminal_eps is None else max(eps, terminal_eps)
    fits = run_together([functools.partial(_fit_at, Zs, Ys, Hs, D, targets, w, eps, step, formulation, solver,
                                           margin) for w in omegas])
    best = None
    for w, fit in zip(omegas, raise_unexpected(fits, StableFitError)):
        if isinstance(fit, StableFitError):
            if omega is not None or w == omegas[-1] and best is None:
                raise fit
            continue
        if best is None or fit[2] < best[2]:
            best = fit
    A, b, cost, P, A0, b0 = best
    goal = None if targets[-1] is None else np.concatenate([targets[-1], np.zeros(D)])
    return LinearSystems(A=A, b=b, A_init=A0, b_init=b0, eps=eps, solver="Clarabel" if solver == "clarabel" else "SCS",
                         goal=goal, lyapunov=P.copy() if certified else None, capture_radius=float(capture_radius),
                         step=step, metric=P.copy(), order=2)


def _fit_at(Z, Y, H, D, targets, omega, eps, step, formulation, solver, terminal_eps):
    """One constrained fit at reference frequency omega: (F, c, cost, P, F_init, c_init)."""
    mu = Z[:, :D].mean(axis=0)
    scale = float(np.sqrt(np.mean(np.sum((Z[:, :D] - mu) ** 2, axis=1)))) or 1.0
    tau = 1.0 / omega
    P, _ = reference_metric(D, omega, scale)
    U = (Z[:, :D] - mu) / scale
    W = Z[:, D:] * tau / scale
    y = Y * tau * tau / scale
    ones = np.ones((len(Z), 1))
    features = [np.hstack([U, W, ones]) if t is None else np.hstack([U - (t - mu) / scale, W]) for t in targets]
    offset = np.concatenate([[0], np.cumsum([f.shape[1] for f in features])])
    columns = np.hstack([H[:, [i]] * f for i, f in enumerate(features)])
    data = _Data(columns=columns, features=features, y=y, H=H, mu=mu, s_v=1.0, targets=targets, offset=offset,
                 centres=np.zeros((len(targets), D)))
    z0 = _weighted_least_squares(data)
    Q, lin, k = _quadratic_cost(data, formulation)
    prog, z = _program(data, D, (Q, lin, k), eps * tau, None if step is None else step / tau, terminal_eps * tau)
    result, name = _solve(prog, z, z0, solver)
    if not result.is_success():
        raise StableFitError(f"second-order fit with {name} failed: {_status_text(result)}")
    sol = np.asarray(result.GetSolution(z))
    F, c = _unscale(sol, data, D, mu, scale, tau)
    F0, c0 = _unscale(z0, data, D, mu, scale, tau)
    F, c = _verify(F, c, P, eps, step, name, result, targets, D)
    # the cost is in the dimensionless accelerations y = a tau^2 / scale; in physical units it is
    # comparable between frequencies
    cost = float(0.5 * sol @ Q @ sol + lin @ sol + k) * (scale * omega * omega) ** 2
    return F, c, cost, P, F0, c0


def _program(data: _Data, D: int, cost, eps: float, step: float | None, terminal_eps: float):
    """The program in dimensionless units: F~ = [[0, I], [A~]] contracts in P0 (x) I; ``cost`` is
    the (Q, c, k) of :func:`_quadratic_cost`."""
    from pydrake.solvers import MathematicalProgram
    from scipy.linalg import solve_continuous_lyapunov

    P0 = solve_continuous_lyapunov(np.array([[0.0, -1.0], [1.0, -2.0]]), -np.eye(2))
    P = np.kron(P0, np.eye(D))
    C = data.offset[-1]
    prog = MathematicalProgram()
    z = prog.NewContinuousVariables(D * C, "z")
    Zv = z.reshape(D, C)
    top = np.zeros((2 * D, 2 * D))
    top[:D, D:] = np.eye(D)
    # F = top + sum_rc A[r, c] E_rc, E_rc the unit matrix at (D + r, c): each LMI is affine in the
    # entries of A, given by its constant and one coefficient matrix per entry
    units = [np.outer(np.eye(2 * D)[D + r], np.eye(2 * D)[c]) for r in range(D) for c in range(2 * D)]
    contraction = [-(E.T @ P + P @ E) for E in units]
    zero = np.zeros_like(P)
    stepped = [] if step is None else [np.block([[zero, (step * P @ E).T], [step * P @ E, zero]]) for E in units]
    K = len(data.targets)
    for i in range(K):
        o = data.offset[i]
        rate = terminal_eps if i == K - 1 else eps
        if step is not None and step * rate >= 1:
            rate = eps
        entries = Zv[:, o:o + 2 * D].reshape(-1)
        prog.AddLinearMatrixInequalityConstraint([-(top.T @ P + P @ top) - 2.0 * rate * P] + contraction, entries)
        if step is not None:
            rho = 1.0 - step * rate
            PM = P @ (np.eye(2 * D) + step * top)
            prog.AddLinearMatrixInequalityConstraint([np.block([[rho * P, PM.T], [PM, rho * P]])] + stepped, entries)
    prog.AddQuadraticCost(*cost, z, is_convex=True)
    return prog, z


def _unscale(sol, data: _Data, D: int, mu, scale: float, tau: float):
    """Dimensionless unknowns -> F (K, 2D, 2D), c (K, 2D) in physical units."""
    Zm = np.asarray(sol, dtype=float).reshape(D, -1)
    K = len(data.targets)
    A = np.empty((K, D, 2 * D))
    b = np.empty((K, D))
    for i, t in enumerate(data.targets):
        o = data.offset[i]
        Ax = Zm[:, o:o + D] / (tau * tau)
        Av = Zm[:, o + D:o + 2 * D] / tau
        A[i] = np.hstack([Ax, Av])
        b[i] = scale * Zm[:, o + 2 * D] / (tau * tau) - Ax @ mu if t is None else -Ax @ t
    c = np.zeros((K, 2 * D))
    c[:, D:] = b
    return full_matrices(A), c


def _verify(F, c, P, eps, step, name, result, targets, D):
    """The margin in P, checked from eigenvalues; a tolerance-level excess is damped away
    (``A_i <- A_i - s [0, I]``, more damping, which keeps every equilibrium)."""
    if not (np.all(np.isfinite(F)) and np.all(np.isfinite(c))):
        raise StableFitError(f"{name} returned non-finite values ({_status_text(result)})")
    rates = contraction_rates(F, P)
    for i in np.flatnonzero(rates > -eps * (1 - _MARGIN_TOL)):
        if rates[i] > -eps + 1e-4 * (eps + abs(rates[i])):
            raise StableFitError(f"second-order system {i} contracts at {rates[i]:.6g} > -eps = {-eps:.6g} "
                                 f"({name}, {_status_text(result)})")
        F[i, D:, D:] -= 1e-3 * eps * np.eye(D)
    rates = contraction_rates(F, P)
    if np.any(rates > -eps * (1 - 10 * _MARGIN_TOL)):
        raise StableFitError(f"second-order systems miss the margin -eps = {-eps:.6g}: rates {rates.tolist()}")
    if step is not None:
        norms = euler_norms(F, step, P)
        if np.any(norms > 1.0 - 0.5 * step * eps):
            raise StableFitError(f"second-order Euler maps do not contract: norms {norms.tolist()}")
    return F, c
