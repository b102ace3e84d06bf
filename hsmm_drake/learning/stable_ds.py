"""Fit K stable linear dynamical systems to demonstrations (Calinon et al., IROS 2011, Sec. III).

A movement is encoded as the blend ``xdot = sum_i h_i (A_i x + b_i)`` of K linear systems
whose weights ``h_i`` come from a GMM/HMM/HSMM-family filter. Each ``A_i`` is constrained to
have a negative-definite symmetric part, ``(A_i + A_i^T)/2 <= -eps * I``, so that each system
contracts at rate ``eps`` (SEDS-like criterion of the paper).

The fit is a convex quadratic program with one small linear matrix inequality (LMI) per
system, solved with Drake's ``MathematicalProgram`` (Clarabel by default, or SCS). It is
initialised, as in the paper, by a per-state weighted least-squares solution.

Numerical conditioning (results are the same optimum, only the solver's view changes):
    * The cost is divided by the number of samples ``N`` and by the mean squared velocity
      ``s_v^2`` (``s_v = sqrt(mean(xdot**2))``), so its value is O(1) whether data are in mm or m.
    * The offset is not optimised as ``b_i`` directly but as the dimensionless velocity of
      system i at the data centre ``mu``: ``v_i = (A_i mu + b_i) / s_v``; the position feature is
      ``u = (x - mu) / s_v`` (units of time). Then every Hessian entry of the cost is independent
      of the length unit; ``b_i = s_v v_i - A_i mu`` is recovered afterwards. ``A_i`` itself is
      optimised unscaled so the LMI is exactly ``-(A_i + A_i^T) - 2 eps I >= 0``.
    * With a ``target`` x*, the offset is substituted out (``b_i = -A_i x*``), so only ``A_i``
      are decision variables and ``A_i x* + b_i = 0`` holds to floating-point precision.
    * A tiny ridge (1e-12 of the mean Hessian diagonal) keeps the problem strictly convex when
      a state carries no weight; its bias is far below the solver tolerances.

Guarantee check and projection:
    After solving, the result is verified, not assumed. If the solver did not report success,
    :class:`StableFitError` is raised. If some ``max eig(sym(A_i))`` exceeds ``-eps`` by at most
    a solver tolerance (``_PROJECTION_TOL_REL * (eps + ||sym(A_i)||_2)``, first-order solvers such
    as SCS typically land there), ``A_i`` is shifted by the needed multiple of the identity,
    ``A_i <- A_i - s I``, and ``b_i <- b_i + s c`` (``c`` = target if given, else the data centre)
    so that the field is unchanged at ``c``; the result is then re-checked. Larger violations
    raise :class:`StableFitError`. Returned systems therefore satisfy ``max eig <= -eps``.

Solver settings:
    Clarabel runs with tighter gaps and a much smaller static KKT regularisation than its
    defaults (see ``_CLARABEL_OPTIONS``): the blended cost can be very ill-conditioned, and the
    defaults then stop early ("AlmostSolved") far from the optimum. SCS runs with
    ``eps_abs = eps_rel = 1e-7``; it is slower and less accurate and usually needs the projection.

Sample-count policy:
    Fewer than ``D + 1`` samples in total (the unknowns of one output row of one affine system)
    raise ``ValueError``; fewer than ``K * (D + 1)`` samples emit a ``UserWarning`` because the
    fit is then under-determined and relies on the ridge (and on the LMI) for a unique answer.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass
from typing import Sequence, Union

import numpy as np

__all__ = [
    "FORMULATIONS",
    "SOLVERS",
    "LinearSystems",
    "StableFitError",
    "fit_stable_linear_systems",
]

_LOG = logging.getLogger(__name__)

#: Valid values of the ``formulation`` argument.
FORMULATIONS = ("blended", "per_state")
#: Valid values of the ``solver`` argument (Drake solvers accepting quadratic cost + LMIs).
SOLVERS = ("clarabel", "scs")

# Final re-check (after any projection): max eig(sym(A_i)) <= -eps * (1 - _EIG_TOL_REL).
_EIG_TOL_REL = 1e-6
# Violations up to this fraction of (eps + ||sym(A_i)||_2) are treated as solver tolerance
# and projected away; anything larger is an error.
_PROJECTION_TOL_REL = 1e-4
# Relative ridge added to normal equations / Hessian (fraction of the mean diagonal).
_RIDGE_REL = 1e-12
_RIDGE_ABS = 1e-14
# Clarabel settings. The blended cost is very flat along some parameter directions (overlapping
# weights, demonstrations along a path: Hessian condition numbers of 1e11 occur), so:
#   * gaps of 1e-10 instead of 1e-8 (default leaves visible parameter error; ~3 more iterations);
#   * static KKT regularisation 1e-14 instead of 1e-8 plus tight iterative refinement: with the
#     default, Clarabel stops "AlmostSolved" with a cost up to 2x (!) the optimum on such data;
#     with these settings it matched the best of several solvers to 1e-8 relative and was faster.
# SCS is first order; its defaults are tightened so that it lands close to Clarabel.
_CLARABEL_OPTIONS = {
    "tol_gap_abs": 1e-10,
    "tol_gap_rel": 1e-10,
    "tol_feas": 1e-10,
    "static_regularization_constant": 1e-14,
    "iterative_refinement_reltol": 1e-16,
    "iterative_refinement_abstol": 1e-16,
}
_SCS_OPTIONS = {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 200_000}

ArrayOrList = Union[np.ndarray, Sequence[np.ndarray]]


class StableFitError(RuntimeError):
    """The constrained fit failed or its result violates the stability margin."""


@dataclass(frozen=True)
class LinearSystems:
    """K linear systems ``xdot = A_i x + b_i`` blended by weights ``h_i``.

    Attributes:
        A: (K, D, D) system matrices with ``max eig((A_i + A_i^T)/2) <= -eps``.
        b: (K, D) offsets.
        A_init: (K, D, D) unconstrained per-state weighted least-squares solution (the paper's
            initialisation; with a target it satisfies ``b_init_i = -A_init_i x*``).
        b_init: (K, D) offsets of the least-squares solution.
        eps: Stability margin used for the constraint.
        solver: Name of the Drake solver used, e.g. ``"Clarabel"`` or ``"SCS"``.
    """

    A: np.ndarray
    b: np.ndarray
    A_init: np.ndarray
    b_init: np.ndarray
    eps: float
    solver: str

    @property
    def n_systems(self) -> int:
        """Number of systems K."""
        return int(self.A.shape[0])

    @property
    def n_dims(self) -> int:
        """State dimension D."""
        return int(self.A.shape[1])

    def velocity(self, x: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Blended velocity ``sum_i h_i (A_i x + b_i)``.

        Args:
            x: Position, (D,) or (N, D).
            h: Weights, (K,) or (N, K) (not renormalised).

        Returns:
            (D,) for a single point, else (N, D).

        Raises:
            ValueError: If the shapes do not match the systems.
        """
        x = np.asarray(x, dtype=float)
        h = np.asarray(h, dtype=float)
        K, D = self.n_systems, self.n_dims
        single = x.ndim == 1
        if single != (h.ndim == 1):
            raise ValueError(f"x and h must both be 1-D or both 2-D, got shapes {x.shape}, {h.shape}")
        X, H = np.atleast_2d(x), np.atleast_2d(h)
        if X.ndim != 2 or X.shape[1] != D:
            raise ValueError(f"x must have shape (D,) or (N, D) with D={D}, got {x.shape}")
        if H.ndim != 2 or H.shape != (X.shape[0], K):
            raise ValueError(f"h must have shape (K,) or (N, K) with K={K} and N={X.shape[0]}, got {h.shape}")
        f = np.einsum("kde,ne->nkd", self.A, X) + self.b[None]  # (N, K, D) per-system fields
        v = np.einsum("nk,nkd->nd", H, f)
        return v[0] if single else v

    def max_symmetric_eigenvalues(self) -> np.ndarray:
        """(K,) largest eigenvalue of ``(A_i + A_i^T)/2`` for each system."""
        return _max_sym_eig(self.A)


# --------------------------------------------------------------------------------------------
# Public entry point
# --------------------------------------------------------------------------------------------


def fit_stable_linear_systems(
    positions: ArrayOrList,
    velocities: ArrayOrList,
    weights: ArrayOrList,
    *,
    eps: float = 1e-3,
    target: np.ndarray | None = None,
    formulation: str = "blended",
    solver: str = "clarabel",
) -> LinearSystems:
    """Fit K linear systems with ``(A_i + A_i^T)/2 <= -eps I`` to demonstrations.

    Args:
        positions: (N, D) array, or a list of (N_m, D) arrays, one per demonstration.
        velocities: Same structure and shapes as ``positions``.
        weights: (N, K) array or list of (N_m, K) arrays of non-negative state weights
            (e.g. HMM/HSMM posteriors).
        eps: Stability margin (> 0): ``max eig((A_i + A_i^T)/2) <= -eps``.
        target: Optional (D,) attractor x*. If given, ``b_i = -A_i x*`` for every i, so
            ``V = ||x - x*||^2`` decreases along the blend for any convex weights. A (K, D)
            array gives every system its own attractor, ``b_i = -A_i x*_i`` (via points of a
            sequence; each system then contracts towards its own point).
        formulation: ``"blended"`` minimises ``sum_n ||sum_i h_in (A_i x_n + b_i) - xdot_n||^2``
            (the field actually executed); ``"per_state"`` minimises
            ``sum_i sum_n h_in^2 ||A_i x_n + b_i - xdot_n||^2`` (decoupled per system).
        solver: ``"clarabel"`` (default) or ``"scs"``.

    Returns:
        The fitted :class:`LinearSystems` (with the least-squares initialisation attached).

    Raises:
        ValueError: On invalid inputs (non-finite values, mismatched shapes, negative weights,
            ``eps <= 0``, wrong target size, too few samples, unknown formulation/solver).
        StableFitError: If the solver fails or the stability margin is not met.
    """
    X, Y, H = _validate_demos(positions, velocities, weights)
    eps = _validate_eps(eps)
    target = _validate_target(target, X.shape[1], H.shape[1])
    formulation = _validate_choice(formulation, FORMULATIONS, "formulation")
    solver = _validate_choice(solver, SOLVERS, "solver")

    data = _prepare(X, Y, H, target)
    W_init = _weighted_least_squares(data)
    A_init, b_init = _unscale(W_init, data)
    prog, z = _build_program(data, formulation, eps)
    result, solver_name = _solve(prog, z, W_init, solver)
    A, b = _unscale(np.asarray(result.GetSolution(z.reshape(-1))).reshape(W_init.shape), data)
    A, b = _verify_stability(A, b, eps, result, solver_name, data.centre)
    return LinearSystems(A=A, b=b, A_init=A_init, b_init=b_init, eps=eps, solver=solver_name)


# --------------------------------------------------------------------------------------------
# Input validation
# --------------------------------------------------------------------------------------------


def _as_list(arrays: ArrayOrList, name: str) -> list[np.ndarray]:
    """Return the demonstrations of one argument as a list of 2-D float arrays."""
    if isinstance(arrays, np.ndarray):
        arrays = [arrays]
    elif isinstance(arrays, (list, tuple)):
        if len(arrays) == 0:
            raise ValueError(f"{name} is an empty list: at least one demonstration is required")
    else:
        raise ValueError(f"{name} must be an array or a list of arrays, got {type(arrays).__name__}")
    out = []
    for m, a in enumerate(arrays):
        a = np.asarray(a, dtype=float)
        if a.ndim != 2:
            raise ValueError(f"{name}[{m}] must be 2-D (samples x columns), got shape {a.shape}")
        if a.shape[0] == 0:
            raise ValueError(f"{name}[{m}] has no samples")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}[{m}] contains NaN or inf")
        out.append(a)
    return out


def _validate_demos(
    positions: ArrayOrList, velocities: ArrayOrList, weights: ArrayOrList
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Check the demonstrations and stack them into (N, D), (N, D), (N, K) arrays."""
    P = _as_list(positions, "positions")
    V = _as_list(velocities, "velocities")
    W = _as_list(weights, "weights")
    if not len(P) == len(V) == len(W):
        raise ValueError(
            f"number of demonstrations differs: positions {len(P)}, velocities {len(V)}, weights {len(W)}"
        )
    D, K = P[0].shape[1], W[0].shape[1]
    if K == 0:
        raise ValueError("weights must have at least one column (K >= 1)")
    for m, (p, v, w) in enumerate(zip(P, V, W)):
        if not p.shape[0] == v.shape[0] == w.shape[0]:
            raise ValueError(
                f"demonstration {m}: mismatched number of samples N "
                f"(positions {p.shape[0]}, velocities {v.shape[0]}, weights {w.shape[0]})"
            )
        if p.shape[1] != D or v.shape[1] != D:
            raise ValueError(
                f"demonstration {m}: mismatched dimension D (positions {p.shape[1]}, "
                f"velocities {v.shape[1]}, expected D={D} from demonstration 0)"
            )
        if w.shape[1] != K:
            raise ValueError(f"demonstration {m}: weights have K={w.shape[1]} columns, expected K={K}")
        if np.any(w < 0):
            raise ValueError(f"demonstration {m}: weights have negative entries (min {w.min():.3g})")
    X, Y, H = np.vstack(P), np.vstack(V), np.vstack(W)
    _check_sample_count(X.shape[0], D, K)
    return X, Y, H


def _check_sample_count(N: int, D: int, K: int) -> None:
    """Error below D + 1 samples, warn below K (D + 1) (under-determined, ridge-resolved)."""
    if N < D + 1:
        raise ValueError(f"too few samples: N={N} < D+1={D + 1} needed to fit even one affine system")
    if N < K * (D + 1):
        warnings.warn(
            f"few samples: N={N} < K*(D+1)={K * (D + 1)}; the fit is under-determined and "
            "resolved by a tiny ridge",
            UserWarning,
            stacklevel=3,
        )


def _validate_eps(eps: float) -> float:
    """Return eps as a float, requiring a finite positive value."""
    eps = float(eps)
    if not np.isfinite(eps) or eps <= 0:
        raise ValueError(f"eps must be a finite positive margin, got {eps}")
    return eps


def _validate_target(target: np.ndarray | None, D: int, K: int) -> np.ndarray | None:
    """Return the target as a (D,) shared or (K, D) per-system float array (or None)."""
    if target is None:
        return None
    t = np.asarray(target, dtype=float)
    if t.shape not in ((D,), (K, D)):
        raise ValueError(f"target must have shape ({D},) or ({K}, {D}), got shape {np.shape(target)}")
    if not np.all(np.isfinite(t)):
        raise ValueError("target contains NaN or inf")
    return t


def _validate_choice(value: str, valid: tuple[str, ...], name: str) -> str:
    """Normalise a string option and check it is one of ``valid``."""
    key = str(value).lower()
    if key not in valid:
        raise ValueError(f"unknown {name} {value!r}; valid names are {', '.join(valid)}")
    return key


# --------------------------------------------------------------------------------------------
# Scaled data, least squares and cost assembly
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Data:
    """Scaled regression data: residual ``sum_i h_ni W_i phi_n - y_n`` (see module docstring)."""

    phi: np.ndarray  # (N, F) features [u, 1] or u - u*; (N, K, F) u - u*_i with per-system targets
    y: np.ndarray  # (N, D) velocities / s_v
    H: np.ndarray  # (N, K) weights
    mu: np.ndarray  # (D,) data centre
    s_v: float  # velocity scale
    target: np.ndarray | None  # (D,) or None
    centre: np.ndarray  # point where a projection leaves the field unchanged

    @property
    def shape(self) -> tuple[int, int, int]:
        """(K, D, F): W has this shape."""
        return self.H.shape[1], self.y.shape[1], self.phi.shape[-1]


def _prepare(X: np.ndarray, Y: np.ndarray, H: np.ndarray, target: np.ndarray | None) -> _Data:
    """Centre and scale the data (see module docstring, "Numerical conditioning")."""
    mu = X.mean(axis=0)
    s_v = float(np.sqrt(np.mean(Y**2)))
    if not s_v > 0:
        s_v = 1.0  # all velocities are zero: any scale works
    U = (X - mu) / s_v
    if target is None:
        phi = np.hstack([U, np.ones((X.shape[0], 1))])
        centre = mu
    elif target.ndim == 1:
        phi = U - (target - mu) / s_v
        centre = target
    else:
        phi = U[:, None, :] - (target - mu)[None, :, :] / s_v
        centre = target
    return _Data(phi=phi, y=Y / s_v, H=H, mu=mu, s_v=s_v, target=target, centre=centre)


def _unscale(W: np.ndarray, data: _Data) -> tuple[np.ndarray, np.ndarray]:
    """Map scaled parameters W (K, D, F) back to A (K, D, D) and b (K, D)."""
    D = data.y.shape[1]
    A = np.array(W[:, :, :D])
    if data.target is None:
        b = data.s_v * W[:, :, D] - A @ data.mu
    else:
        b = -np.einsum("kij,kj->ki", A, np.broadcast_to(data.target, (A.shape[0], D)))
    return A, b


def _ridge(diag: np.ndarray) -> float:
    """Tiny ridge relative to the mean of a Hessian diagonal."""
    return _RIDGE_REL * float(np.mean(diag)) + _RIDGE_ABS


def _per_state_normal_equations(data: _Data) -> tuple[np.ndarray, np.ndarray]:
    """G_i = phi^T diag(h_i^2) phi / N (K, F, F) and g_i = phi^T diag(h_i^2) y / N (K, F, D)."""
    N = data.phi.shape[0]
    H2 = data.H**2
    if data.phi.ndim == 2:
        G = np.einsum("nk,nf,nl->kfl", H2, data.phi, data.phi, optimize=True) / N
        g = np.einsum("nk,nf,nd->kfd", H2, data.phi, data.y, optimize=True) / N
    else:
        G = np.einsum("nk,nkf,nkl->kfl", H2, data.phi, data.phi, optimize=True) / N
        g = np.einsum("nk,nkf,nd->kfd", H2, data.phi, data.y, optimize=True) / N
    return G, g


def _weighted_least_squares(data: _Data) -> np.ndarray:
    """Per-state weighted LS (the paper's initialisation) in scaled form, W (K, D, F)."""
    G, g = _per_state_normal_equations(data)
    K, D, F = data.shape
    W = np.empty((K, D, F))
    for i in range(K):
        Gi = G[i] + _ridge(np.diag(G[i])) * np.eye(F)
        W[i] = np.linalg.solve(Gi, g[i]).T
    return W


def _quadratic_cost(data: _Data, formulation: str) -> tuple[np.ndarray, np.ndarray, float]:
    """Return (Q, c, k) with cost ``0.5 z^T Q z + c^T z + k`` and z = vec(W) over (i, d, f).

    The cost equals ``(1/N) sum_n ||r_n||^2 / s_v^2``. For both formulations the residual
    decouples over the output dimension d, so Q is assembled from (K F x K F) Gram blocks.
    """
    K, D, F = data.shape
    N = data.phi.shape[0]
    eye_d = np.eye(D)
    if formulation == "blended":
        phi = data.phi if data.phi.ndim == 3 else data.phi[:, None, :]
        Psi = (data.H[:, :, None] * phi).reshape(N, K * F)  # h_ni phi_nif
        G = (Psi.T @ Psi / N).reshape(K, F, K, F)
        g = (Psi.T @ data.y / N).reshape(K, F, D)
        Qh = np.einsum("ifkl,de->idfkel", G, eye_d)
    else:
        G, g = _per_state_normal_equations(data)
        Qh = np.einsum("ifl,ik,de->idfkel", G, np.eye(K), eye_d)
    n = K * D * F
    Qh = Qh.reshape(n, n)
    Qh[np.diag_indices(n)] += _ridge(np.diag(Qh))
    c = -2.0 * np.transpose(g, (0, 2, 1)).reshape(n)  # reorder (i, f, d) -> (i, d, f)
    k = float(np.sum(data.y**2) / N)
    return 2.0 * Qh, c, k


# --------------------------------------------------------------------------------------------
# Drake program
# --------------------------------------------------------------------------------------------


def _build_program(data: _Data, formulation: str, eps: float):
    """Build the MathematicalProgram; return it and the (K, D, F) array of decision variables."""
    from pydrake.solvers import MathematicalProgram

    K, D, F = data.shape
    prog = MathematicalProgram()
    z = np.empty((K, D, F), dtype=object)
    margin = 2.0 * eps * np.eye(D)  # LMI on A + A^T: a margin eps on sym(A) needs 2 eps
    for i in range(K):
        A = prog.NewContinuousVariables(D, D, f"A{i}")
        z[i, :, :D] = A
        if data.target is None:
            z[i, :, D] = prog.NewContinuousVariables(D, f"v{i}")  # scaled centre velocity
        # numpy's object-dtype loops report spurious FP flags raised inside Drake's symbolic
        # operators ("invalid value encountered in add"); nothing numeric happens here.
        with np.errstate(invalid="ignore"):
            lmi = -(A + A.T) - margin
        prog.AddLinearMatrixInequalityConstraint(lmi)
    Q, c, k = _quadratic_cost(data, formulation)
    prog.AddQuadraticCost(Q, c, k, z.reshape(-1), is_convex=True)
    return prog, z


def _make_solver(solver: str):
    """Return the Drake solver object and its options for a validated solver key."""
    from pydrake.solvers import ClarabelSolver, ScsSolver, SolverOptions

    cls, settings = (ScsSolver, _SCS_OPTIONS) if solver == "scs" else (ClarabelSolver, _CLARABEL_OPTIONS)
    options = SolverOptions()
    for key, val in settings.items():
        options.SetOption(cls.id(), key, val)
    return cls(), options


def _solve(prog, z: np.ndarray, W_init: np.ndarray, solver: str):
    """Solve the program from the LS initial guess; return (result, solver name)."""
    drake_solver, options = _make_solver(solver)
    name = drake_solver.SolverName()
    if not (drake_solver.available() and drake_solver.enabled()):
        raise StableFitError(f"solver {name} is not available/enabled in this Drake build")
    prog.SetInitialGuess(z.reshape(-1), W_init.reshape(-1))
    result = drake_solver.Solve(prog, None, options)
    return result, result.get_solver_id().name() or name


# --------------------------------------------------------------------------------------------
# Guarantee check
# --------------------------------------------------------------------------------------------


def _max_sym_eig(A: np.ndarray) -> np.ndarray:
    """(K,) largest eigenvalue of the symmetric parts of A (K, D, D)."""
    S = 0.5 * (A + np.swapaxes(A, -1, -2))
    return np.linalg.eigvalsh(S)[:, -1]


def _status_text(result) -> str:
    """Solution result plus the solver-specific status, for error messages."""
    try:
        details = result.get_solver_details()
        status = getattr(details, "status", getattr(details, "scs_status", "n/a"))
    except RuntimeError:  # details not set (e.g. program not solved by a conic solver)
        status = "n/a"
    return f"solution result {result.get_solution_result()}, solver status {status!r}"


def _verify_stability(
    A: np.ndarray, b: np.ndarray, eps: float, result, solver_name: str, centre: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Check success and the margin; project tolerance-level violations (module docstring)."""
    if not result.is_success():
        raise StableFitError(f"stable fit with solver {solver_name} failed: {_status_text(result)}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        raise StableFitError(f"solver {solver_name} returned non-finite values ({_status_text(result)})")
    eig = np.linalg.eigvalsh(0.5 * (A + np.swapaxes(A, -1, -2)))
    lam = eig[:, -1]
    excess = lam + eps  # > 0 means the margin is not met
    scale = eps + np.abs(eig).max(axis=1)  # eps + ||sym(A_i)||_2
    bad = np.flatnonzero(excess > _PROJECTION_TOL_REL * scale)
    if bad.size:
        raise StableFitError(_violation_message(solver_name, result, bad, lam, excess, eps))
    A, b = A.copy(), b.copy()
    for i in np.flatnonzero(excess > 0):
        # Shift to the margin, a few ulps inside; keep the field unchanged at `centre`.
        shift = excess[i] + 1e-9 * eps + 8 * np.finfo(float).eps * scale[i]
        A[i] -= shift * np.eye(A.shape[1])
        b[i] += shift * (centre if centre.ndim == 1 else centre[i])
        _LOG.info("system %d: projected by %.3g (solver %s tolerance)", i, shift, solver_name)
    lam = _max_sym_eig(A)
    bad = np.flatnonzero(lam > -eps * (1 - _EIG_TOL_REL))
    if bad.size:
        raise StableFitError(_violation_message(solver_name, result, bad, lam, lam + eps, eps))
    return A, b


def _violation_message(solver_name, result, bad, lam, excess, eps) -> str:
    """Describe which systems violate the margin and by how much."""
    items = ", ".join(f"system {i}: max eig {lam[i]:.6g} exceeds -eps by {excess[i]:.3g}" for i in bad)
    return (
        f"stable fit with solver {solver_name} ({_status_text(result)}) violates "
        f"max eig((A_i + A_i^T)/2) <= -eps = {-eps:.6g}: {items}"
    )
