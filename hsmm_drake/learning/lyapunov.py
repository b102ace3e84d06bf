"""A common quadratic Lyapunov function for demonstrations: V(x) = (x - x*)^T P (x - x*).

A blend of linear systems that all contract towards x* in the metric P (``A_i^T P + P A_i <=
-2 eps P``) decreases V for any convex weights (see :mod:`hsmm_drake.learning.stable_ds`). Such
a blend can only follow demonstrations along which V decreases, so P is chosen from the data
first, as LPV-DS does (Figueroa and Billard, 2018): the demonstrated velocities should descend V.

The estimate is convex. With e_n = x_n - x*, the normalised descent of sample n,
``c_n(P) = e_n^T P xdot_n / (|e_n| |xdot_n|)``, is linear in P; the program minimises the mean
hinge ``max(0, c_n + margin)`` over symmetric P with ``P >= min_eig I`` and ``trace P = D`` (the
scale of P is irrelevant), an LP with one small semidefinite constraint, solved by Clarabel
through Drake's ``MathematicalProgram``. The margin asks for a robust descent, not a tangent one.
Samples within ``exclude_radius`` (a fraction of the largest |e_n|) of x*, or slower than 1e-3 of
the fastest, carry no direction and are left out.

A common quadratic V "exists for the data" when the best P leaves no sample ascending
(``violation_fraction == 0``). It cannot when a demonstration crosses itself or moves away from
the goal in every quadratic sense for a while.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LyapunovEstimate", "estimate_lyapunov_matrix"]


@dataclass(frozen=True)
class LyapunovEstimate:
    """The metric P and how well the demonstrations descend V = (x - x*)^T P (x - x*).

    Attributes:
        P: (D, D) symmetric positive definite, trace D.
        goal: (D,) the attractor x*.
        violation_fraction: fraction of the used samples whose velocity ascends V (c_n > 0).
        worst_descent: the largest normalised c_n (> 0 means some sample ascends).
        n_samples: number of samples used.
    """

    P: np.ndarray
    goal: np.ndarray
    violation_fraction: float
    worst_descent: float
    n_samples: int

    @property
    def exists(self) -> bool:
        """True when every used sample descends V (a common quadratic V exists for the data)."""
        return self.violation_fraction == 0.0


def estimate_lyapunov_matrix(positions, velocities, goal, *, margin: float = 0.05, min_eig: float = 0.01,
                             exclude_radius: float = 0.02, max_samples: int = 4000) -> LyapunovEstimate:
    """The P that makes the demonstrated velocities descend V = (x - x*)^T P (x - x*) the most.

    Args:
        positions: (N, D) array or list of (N_m, D) arrays.
        velocities: the same structure: the demonstrated velocities.
        goal: (D,) x*.
        margin: the hinge asks each sample for c_n <= -margin (0 <= margin < 1).
        min_eig: P >= min_eig I with trace P = D bounds its condition number by D / min_eig.
        exclude_radius: samples closer to x* than this fraction of the farthest one are left out.
        max_samples: evenly thinned to at most this many samples (the LP's size).

    Returns:
        A :class:`LyapunovEstimate`.

    Raises:
        ValueError: on bad shapes, NaN, out-of-range options, or no usable sample.
        RuntimeError: if the solver fails.
    """
    X = _stack(positions, "positions")
    V = _stack(velocities, "velocities")
    if X.shape != V.shape:
        raise ValueError(f"positions and velocities have different shapes {X.shape} and {V.shape}")
    D = X.shape[1]
    goal = np.asarray(goal, dtype=float)
    if goal.shape != (D,) or not np.all(np.isfinite(goal)):
        raise ValueError(f"goal must be a finite vector of shape ({D},), got {goal!r}")
    for name, value, low, high in (("margin", margin, 0.0, 1.0), ("min_eig", min_eig, 0.0, 1.0),
                                   ("exclude_radius", exclude_radius, 0.0, 1.0)):
        if not (isinstance(value, (int, float)) and not isinstance(value, bool) and low <= value < high):
            raise ValueError(f"{name} must be a number in [{low}, {high}), got {value!r}")
    if min_eig <= 0:
        raise ValueError(f"min_eig must be > 0, got {min_eig!r}")
    E, U = _directions(X - goal, V, exclude_radius, max_samples)
    P = _solve(E, U, margin, min_eig)
    c = np.einsum("ni,ij,nj->n", E, P, U)
    return LyapunovEstimate(P=P, goal=goal.copy(), violation_fraction=float(np.mean(c > 0)),
                            worst_descent=float(c.max()), n_samples=len(c))


def _stack(arrays, name) -> np.ndarray:
    if isinstance(arrays, np.ndarray):
        arrays = [arrays]
    out = [np.asarray(a, dtype=float) for a in arrays]
    if not out or any(a.ndim != 2 for a in out) or len({a.shape[1] for a in out}) != 1:
        raise ValueError(f"{name} must be an (N, D) array or a list of (N_m, D) arrays of one D")
    X = np.vstack(out)
    if not np.all(np.isfinite(X)):
        raise ValueError(f"{name} contain NaN or inf")
    return X


def _directions(E, V, exclude_radius, max_samples):
    """Unit offsets from the goal and unit velocities of the samples that carry a direction."""
    ne = np.linalg.norm(E, axis=1)
    nv = np.linalg.norm(V, axis=1)
    keep = (ne > exclude_radius * ne.max()) & (nv > 1e-3 * nv.max()) & (ne > 0) & (nv > 0)
    if not np.any(keep):
        raise ValueError("no sample is both away from the goal and moving: nothing to estimate P from")
    idx = np.flatnonzero(keep)
    if len(idx) > max_samples:
        idx = idx[np.linspace(0, len(idx) - 1, max_samples).astype(int)]
    return E[idx] / ne[idx, None], V[idx] / nv[idx, None]


def _solve(E, U, margin, min_eig) -> np.ndarray:
    from pydrake.solvers import ClarabelSolver, MathematicalProgram

    n, D = E.shape
    prog = MathematicalProgram()
    P = prog.NewSymmetricContinuousVariables(D, "P")
    t = prog.NewContinuousVariables(n, "t")
    upper = [(i, j) for i in range(D) for j in range(i, D)]
    p = np.array([P[i, j] for i, j in upper])
    outer = 0.5 * (np.einsum("ni,nj->nij", E, U) + np.einsum("ni,nj->nij", U, E))   # c_n = <outer_n, P>
    coeff = np.stack([outer[:, i, j] * (1.0 if i == j else 2.0) for i, j in upper], axis=1)
    # t_n >= c_n(P) + margin, t_n >= 0
    prog.AddLinearConstraint(np.hstack([-coeff, np.eye(n)]), np.full(n, margin), np.full(n, np.inf),
                             np.concatenate([p, t]))
    prog.AddBoundingBoxConstraint(0.0, np.inf, t)
    with np.errstate(invalid="ignore"):
        prog.AddLinearMatrixInequalityConstraint(P - min_eig * np.eye(D))
    prog.AddLinearEqualityConstraint(np.array([[1.0 if i == j else 0.0 for i, j in upper]]), [float(D)], p)
    prog.AddLinearCost(np.full(n, 1.0 / n), t)
    result = ClarabelSolver().Solve(prog)
    if not result.is_success():
        raise RuntimeError(f"Lyapunov metric estimate failed: {result.get_solution_result()}")
    value = np.asarray(result.GetSolution(P), dtype=float)
    value = 0.5 * (value + value.T)
    lam, vec = np.linalg.eigh(value)        # the solver's tolerance can leave eigenvalues just below min_eig
    return (vec * np.maximum(lam, min_eig)) @ vec.T
