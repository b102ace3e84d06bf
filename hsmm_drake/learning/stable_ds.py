"""Fit K stable linear dynamical systems to demonstrations (Calinon et al., IROS 2011, Sec. III).

A movement is encoded as the blend ``xdot = sum_i h_i (A_i x + b_i)`` of K linear systems
whose weights ``h_i`` come from a GMM/HMM/HSMM-family filter. Every ``A_i`` contracts at rate
``eps`` in a metric P: ``A_i^T P + P A_i <= -2 eps P``. With P = I (the default) this is the
paper's criterion, ``(A_i + A_i^T)/2 <= -eps I`` (SEDS-like). A learned P (see
:mod:`hsmm_drake.learning.lyapunov`) with one shared attractor x* makes
``V = (x - x*)^T P (x - x*)`` a Lyapunov function of the blend for **any** convex weights:
``dV/dt = 2 sum_i h_i e^T P A_i e <= -2 eps V`` with ``e = x - x*``, so every weighting, and any
hold, converges to x*.

Attractors (argument ``target``): each system is either free (``b_i`` fitted) or pinned to a
point t_i (``b_i = -A_i t_i``, so t_i is its equilibrium). One point for all systems is the
shared-target form; a list with ``None`` for free systems and a point for the last one is the
via-point form with its end pinned to the goal.

The fit is a convex quadratic program with one small linear matrix inequality (LMI) per
system, solved with Drake's ``MathematicalProgram`` (Clarabel by default, or SCS). It is
initialised, as in the paper, by a per-state weighted least-squares solution.

Numerical conditioning (results are the same optimum, only the solver's view changes):
    * The cost is divided by the number of samples ``N`` and by the mean squared velocity
      ``s_v^2`` (``s_v = sqrt(mean(xdot**2))``), so its value is O(1) whether data are in mm or m.
    * Positions enter as ``u = (x - mu) / s_v`` (units of time, ``mu`` the data centre). A free
      system's offset is optimised as its dimensionless velocity at the centre,
      ``v_i = (A_i mu + b_i) / s_v``; a pinned system has no offset variable (``b_i = -A_i t_i``
      holds to floating-point precision). ``A_i`` itself is optimised unscaled so the LMI is
      exactly ``-(A_i^T P + P A_i) - 2 eps P >= 0``.
    * The residual decouples over the output dimension d, so the Hessian is ``I_D (x) G`` with
      one Gram matrix G of the weighted features, assembled numerically (no symbolic costs).
    * A tiny ridge (1e-12 of the mean Hessian diagonal) keeps the problem strictly convex when
      a state carries no weight; its bias is far below the solver tolerances.

Guarantee check and projection:
    After solving, the result is verified, not assumed. If the solver did not report success,
    :class:`StableFitError` is raised. The contraction rate of ``A_i`` in the metric P is the
    largest eigenvalue of ``L^-1 (A_i^T P + P A_i) L^-T / 2`` (``P = L L^T``; with P = I the
    largest eigenvalue of sym(A_i)). If it exceeds ``-eps`` by at most a solver tolerance
    (``_PROJECTION_TOL_REL * (eps + ||.||_2)``, first-order solvers such as SCS land there),
    ``A_i`` is shifted by the needed multiple of the identity, ``A_i <- A_i - s I`` (which shifts
    the rate by exactly -s in any metric), and ``b_i <- b_i + s c_i`` (``c_i`` = its attractor if
    pinned, else the data centre) so that the field is unchanged at ``c_i``; the result is then
    re-checked. Larger violations raise :class:`StableFitError`. Returned systems therefore
    satisfy the margin, and a pinned system keeps its attractor exactly.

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

import dataclasses
import functools
import logging
import math
import warnings
from dataclasses import dataclass
from typing import Sequence, Union

import numpy as np

from .._kernels import blend_velocity, metric_distance2

__all__ = [
    "FORMULATIONS",
    "SOLVERS",
    "LinearSystems",
    "StableFitError",
    "contraction_rates",
    "fit_stable_linear_systems",
]

_LOG = logging.getLogger(__name__)

#: Valid values of the ``formulation`` argument.
FORMULATIONS = ("blended", "per_state")
#: Valid values of the ``solver`` argument (Drake solvers accepting quadratic cost + LMIs).
SOLVERS = ("clarabel", "scs")

# Final re-check (after any projection): rate <= -eps * (1 - _EIG_TOL_REL).
_EIG_TOL_REL = 1e-6
# Violations up to this fraction of (eps + ||.||_2) are treated as solver tolerance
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
        A: (K, D, D) system matrices; each contracts at rate ``eps`` in the metric ``lyapunov``
            (the identity when None): ``A_i^T P + P A_i <= -2 eps P``.
        b: (K, D) offsets.
        A_init: (K, D, D) unconstrained per-state weighted least-squares solution (the paper's
            initialisation; pinned systems satisfy ``b_init_i = -A_init_i t_i`` too).
        b_init: (K, D) offsets of the least-squares solution.
        eps: Stability margin (contraction rate, 1/time) used for the constraint.
        solver: Name of the Drake solver used, e.g. ``"Clarabel"`` or ``"SCS"``.
        goal: (D,) the point the movement ends at, the equilibrium of the last system (and of
            every system when certified), or None when the last system is free.
        lyapunov: (D, D) symmetric positive definite P of the certificate
            ``V = (x - goal)^T P (x - goal)``, or None (no certificate; P = I for the margin).
        capture_radius: Within this distance of ``goal`` the blend hands over to the last
            system (see :meth:`blend_weights`); 0 disables it.
        capture_arming: True: the capture acts only once the state has been at least
            :attr:`arming_radius` (twice the capture radius) from the goal, so a movement that
            starts close to its own goal (a closed shape) leaves before it is handed over
            (and is released from the last system until then, :meth:`velocity_into`); False:
            from the start.
        step: the Euler step (s) at which the discrete map ``x + step * (A_i x + b_i)``
            contracts too, ``||I + step A_i||_P <= 1 - step * eps``, or None (not required).
        metric: (D, D) the metric in which every system contracts and the capture radius is
            measured, when it is not the identity and not the certificate (second-order
            systems: :mod:`hsmm_drake.learning.second_order`); None: ``lyapunov`` or I.
        order: 1 (the state is the position) or 2 (the state is (position, velocity), D even,
            every ``A_i = [[0, I], [.]]`` and ``b_i = (0, .)``).
    """

    A: np.ndarray
    b: np.ndarray
    A_init: np.ndarray
    b_init: np.ndarray
    eps: float
    solver: str
    goal: np.ndarray | None = None
    lyapunov: np.ndarray | None = None
    capture_radius: float = 0.0
    step: float | None = None
    metric: np.ndarray | None = None
    order: int = 1
    capture_arming: bool = False

    def __post_init__(self):
        K, D = np.shape(self.b)
        object.__setattr__(self, "_rows", np.ascontiguousarray(np.reshape(self.A, (K * D, D)), dtype=float))
        goal = np.zeros(D) if self.goal is None else self.goal
        object.__setattr__(self, "_goal", np.ascontiguousarray(goal, dtype=float))
        M = self.contraction_metric
        object.__setattr__(self, "_metric", np.ascontiguousarray(np.eye(D) if M is None else M, dtype=float))

    @property
    def contraction_metric(self) -> np.ndarray | None:
        """The P every system contracts in: ``lyapunov``, else ``metric``, else None (identity)."""
        return self.lyapunov if self.lyapunov is not None else self.metric

    @property
    def arming_radius(self) -> float:
        """The distance from the goal (in the capture's metric) the state must have reached
        before an arming capture acts: twice the capture radius; 0 when the capture acts from
        the start."""
        return 2.0 * self.capture_radius if self.capture_arming else 0.0

    def arms_at(self, x: np.ndarray) -> bool:
        """Whether the state x is far enough from the goal to arm the capture
        (:attr:`arming_radius`; always, when the capture does not arm)."""
        r = self.arming_radius
        return r <= 0.0 or metric_distance2(x, self._goal, self._metric) >= r * r

    @property
    def n_positions(self) -> int:
        """Number of position coordinates (D for first order, D / 2 for second order)."""
        return self.n_dims // self.order

    @property
    def n_systems(self) -> int:
        """Number of systems K."""
        return int(self.A.shape[0])

    @property
    def n_dims(self) -> int:
        """State dimension D."""
        return int(self.A.shape[1])

    @property
    def certified(self) -> bool:
        """True when every system shares ``goal`` and contracts in the metric ``lyapunov``."""
        return self.lyapunov is not None

    def blend_weights(self, x: np.ndarray, h: np.ndarray) -> np.ndarray:
        """The weights the blend applies at x: ``h``, handed over to the last system near the goal.

        With ``capture_radius = r > 0`` and d = ||x - goal||, the weights become
        ``(1 - s) h + s e_K`` with ``s = clip(2 (r - d) / r, 0, 1)``: unchanged beyond r, the last
        system alone within r/2. The last system contracts towards the goal, so the ball of radius
        r/2 around it is forward invariant and every trajectory that enters it arrives, whatever
        the weighting. Convex weights stay convex, so a certificate is unaffected. With
        ``capture_arming`` these are the weights once the capture is armed.
        """
        r = self.capture_radius
        if r <= 0.0:
            return h
        e = x - self.goal
        d = math.sqrt(max(0.0, float(e @ self._metric @ e)))
        if d >= r:
            return h
        s = min(1.0, 2.0 * (r - d) / r)
        out = (1.0 - s) * h
        out[-1] += s
        return out

    def velocity_into(self, x: np.ndarray, h: np.ndarray, out: np.ndarray, armed: bool = True) -> bool:
        """Writes the blended velocity at one point (x (D,), h (K,), with the capture of
        :meth:`blend_weights` when ``armed``, else the release) into ``out`` (D,); returns False if
        x or h is not finite or a weight is negative (beyond rounding). No shape checks: the
        per-step path, one compiled kernel (``hsmm_drake._kernels.blend_velocity``).

        The release is the capture's mirror before an arming capture is armed: within the radius
        the last system's weight goes to the others, in proportion to theirs (to the first when
        they have none), ``s`` as in :meth:`blend_weights`; a movement that starts at its goal is
        not held there by the system that ends it.

        The Drake bank and :meth:`hsmm_drake.skill.Skill.rollout` both come here, so the numpy
        reproduction and the diagram agree bit for bit.
        """
        return blend_velocity(self._rows, self.b, self._goal, self._metric, self.capture_radius, not armed,
                              x, h, out)

    def velocity_into_function(self, armed: bool = True):
        """:meth:`velocity_into` as a function ``f(x, h, out) -> bool`` bound to these systems
        (captured, or released when ``armed`` is False) without a Python frame of its own (the
        Drake bank's per-step call)."""
        return functools.partial(blend_velocity, self._rows, self.b, self._goal, self._metric, self.capture_radius,
                                 not armed)

    def velocity_one(self, x: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Blended velocity at one point (:meth:`velocity_into`, without the check)."""
        out = np.empty(self.b.shape[1])
        self.velocity_into(x, h, out)
        return out

    def velocity(self, x: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Blended velocity ``sum_i h_i (A_i x + b_i)`` (with the capture of :meth:`blend_weights`).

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
        if self.capture_radius > 0:
            H = np.array([self.blend_weights(xn, hn.copy()) for xn, hn in zip(X, H)])
        f = np.einsum("kde,ne->nkd", self.A, X) + self.b[None]  # (N, K, D) per-system fields
        v = np.einsum("nk,nkd->nd", H, f)
        return v[0] if single else v

    def max_symmetric_eigenvalues(self) -> np.ndarray:
        """(K,) largest eigenvalue of ``(A_i + A_i^T)/2`` for each system (the Euclidean rate)."""
        return _max_sym_eig(self.A)

    def contraction_rates(self) -> np.ndarray:
        """(K,) contraction rate of each system in its certificate's metric (<= -eps)."""
        return contraction_rates(self.A, self.contraction_metric)

    def step_norms(self, step: float | None = None) -> np.ndarray:
        """(K,) norm of the Euler map ``I + step A_i`` in the metric (< 1: it contracts)."""
        step = self.step if step is None else step
        if step is None:
            raise ValueError("no Euler step given and none certified")
        return euler_norms(self.A, step, self.contraction_metric)

    def lyapunov_derivative(self, x: np.ndarray, h: np.ndarray) -> np.ndarray:
        """dV/dt of the certificate along the blend at points x (N, D) with weights h (N, K)."""
        if not self.certified:
            raise ValueError("these systems carry no Lyapunov certificate (lyapunov is None)")
        e = np.atleast_2d(x) - self.goal
        return 2.0 * np.einsum("ni,ij,nj->n", e, self.lyapunov, self.velocity(np.atleast_2d(x), np.atleast_2d(h)))

    def transformed(self, R: np.ndarray, sigma: float, centre=None, shift=None) -> "LinearSystems":
        """The systems carried by the similarity ``x -> c + sigma R (x - c)`` (or by a ``shift``).

        The new field is ``S f(S^-1 (x - c) + c)`` with S = sigma R: ``A_i <- R A_i R^T``, the
        attractors and goal move with the map, the metric P becomes ``R P R^T`` (the contraction
        rates are unchanged) and the capture radius scales by sigma.
        """
        R = np.asarray(R, dtype=float)
        if shift is not None:
            shift = np.asarray(shift, dtype=float)
            b = self.b - np.einsum("kij,j->ki", self.A, shift)
            goal = None if self.goal is None else self.goal + shift
            return dataclasses.replace(self, b=b, b_init=self.b_init - np.einsum("kij,j->ki", self.A_init, shift),
                                       goal=goal)
        c = np.asarray(centre, dtype=float)

        def carry(A, b):
            A2 = np.einsum("ij,kjl,ml->kim", R, A, R)
            return A2, sigma * (b + A @ c) @ R.T - A2 @ c

        A, b = carry(self.A, self.b)
        A_init, b_init = carry(self.A_init, self.b_init)
        goal = None if self.goal is None else c + sigma * R @ (self.goal - c)
        def congruent(P):               # R P R^T, exactly symmetric (a model file checks it)
            Q = R @ P @ R.T
            return 0.5 * (Q + Q.T)

        P = None if self.lyapunov is None else congruent(self.lyapunov)
        M = None if self.metric is None else congruent(self.metric)
        return dataclasses.replace(self, A=A, b=b, A_init=A_init, b_init=b_init, goal=goal, lyapunov=P, metric=M,
                                   capture_radius=sigma * self.capture_radius)

    def with_offsets(self, b: np.ndarray, goal: np.ndarray | None) -> "LinearSystems":
        """The same matrices with new offsets and goal (the certificate's P and margin are kept)."""
        b = np.asarray(b, dtype=float)
        if b.shape != self.b.shape:
            raise ValueError(f"b must have shape {self.b.shape}, got {b.shape}")
        return dataclasses.replace(self, b=b, goal=None if goal is None else np.array(goal, dtype=float))


# --------------------------------------------------------------------------------------------
# Public entry point
# --------------------------------------------------------------------------------------------


def fit_stable_linear_systems(
    positions: ArrayOrList,
    velocities: ArrayOrList,
    weights: ArrayOrList,
    *,
    eps: float = 1e-3,
    target=None,
    lyapunov: np.ndarray | None = None,
    capture_radius: float = 0.0,
    step: float | None = None,
    formulation: str = "blended",
    solver: str = "clarabel",
    terminal_eps: float | None = None,
) -> LinearSystems:
    """Fit K linear systems with ``A_i^T P + P A_i <= -2 eps P`` to demonstrations.

    Args:
        positions: (N, D) array, or a list of (N_m, D) arrays, one per demonstration.
        velocities: Same structure and shapes as ``positions``.
        weights: (N, K) array or list of (N_m, K) arrays of non-negative state weights
            (e.g. HMM/HSMM posteriors).
        eps: Stability margin (> 0), the contraction rate of every system in the metric P.
        target: The systems' attractors. None: every ``b_i`` free. A (D,) point x*: every
            system pinned to it (``b_i = -A_i x*``). A (K, D) array: system i pinned to row i.
            A sequence of K entries, each None (free) or a (D,) point: mixed, e.g. free systems
            with the last one pinned to the goal.
        lyapunov: Optional (D, D) symmetric positive definite P of a common Lyapunov function
            ``V = (x - x*)^T P (x - x*)``; needs ``target`` to be one shared point x*. Without
            it the metric is the identity (the paper's constraint on sym(A_i)).
        capture_radius: Stored in the result (see :meth:`LinearSystems.blend_weights`); needs
            the last system to be pinned.
        step: Optional Euler step (s) of the reproduction ``x_{n+1} = x_n + step * f(x_n)``.
            The continuous margin does not make that map stable (a stiff A_i with
            ``step * |lambda| > 2`` diverges), so with a step every system also satisfies
            ``||I + step A_i||_P <= 1 - step * eps`` (an LMI of size 2D; verified after solving to
            ``1 - step * eps / 2``); then the discrete blend contracts in P for any convex weights.
        formulation: ``"blended"`` minimises ``sum_n ||sum_i h_in (A_i x_n + b_i) - xdot_n||^2``
            (the field actually executed); ``"per_state"`` minimises
            ``sum_i sum_n h_in^2 ||A_i x_n + b_i - xdot_n||^2`` (decoupled per system).
        solver: ``"clarabel"`` (default) or ``"scs"``.
        terminal_eps: a larger margin (>= eps) for the last system only, so that a movement that
            was held or pushed far from its path, and is handed to the last system, still
            arrives quickly; None: eps. The stored ``eps`` stays the common margin.

    Returns:
        The fitted :class:`LinearSystems` (with the least-squares initialisation attached). Its
        ``goal`` is the shared or the last system's attractor (None if the last system is free).

    Raises:
        ValueError: On invalid inputs (non-finite values, mismatched shapes, negative weights,
            ``eps <= 0``, wrong target size, a metric that is not symmetric positive definite or
            without a shared target, too few samples, unknown formulation/solver).
        StableFitError: If the solver fails or the stability margin is not met.
    """
    X, Y, H = _validate_demos(positions, velocities, weights)
    K, D = H.shape[1], X.shape[1]
    eps = _validate_eps(eps)
    targets = _validate_target(target, D, K)
    metric = _validate_lyapunov(lyapunov, D, targets)
    capture_radius = _validate_capture(capture_radius, targets)
    step = _validate_step(step, eps)
    formulation = _validate_choice(formulation, FORMULATIONS, "formulation")
    solver = _validate_choice(solver, SOLVERS, "solver")

    data = _prepare(X, Y, H, targets)
    z_init = _weighted_least_squares(data)
    A_init, b_init = _unscale(z_init, data)
    terminal = eps if terminal_eps is None else max(eps, _validate_eps(terminal_eps))
    if step is not None and step * terminal >= 1:
        terminal = eps
    prog, z = _build_program(data, formulation, eps, metric, step, terminal)
    result, solver_name = _solve(prog, z, z_init, solver)
    A, b = _unscale(np.asarray(result.GetSolution(z)), data)
    A, b = _verify_stability(A, b, eps, result, solver_name, data.centres, metric)
    _verify_step(A, step, eps, metric if lyapunov is not None else None, solver_name, result)
    goal = None if targets[-1] is None else targets[-1].copy()
    return LinearSystems(A=A, b=b, A_init=A_init, b_init=b_init, eps=eps, solver=solver_name, goal=goal,
                         lyapunov=None if lyapunov is None else metric.copy(), capture_radius=capture_radius,
                         step=step)


def contraction_rates(A: np.ndarray, lyapunov: np.ndarray | None = None) -> np.ndarray:
    """(K,) largest eigenvalue of ``L^-1 (A_i^T P + P A_i) L^-T / 2`` with ``P = L L^T``.

    This is the rate at which ``V = e^T P e`` contracts along ``edot = A_i e``:
    ``dV/dt <= 2 rate V``. With P = None (the identity) it is the largest eigenvalue of sym(A_i).
    """
    A = np.asarray(A, dtype=float)
    if lyapunov is None:
        return _max_sym_eig(A)
    return _max_sym_eig(_in_metric(A, lyapunov))


def euler_norms(A: np.ndarray, step: float, lyapunov: np.ndarray | None = None) -> np.ndarray:
    """(K,) P-norm of the Euler maps ``I + step A_i`` (spectral norm of ``L^T (I + step A_i) L^-T``)."""
    M = np.eye(np.shape(A)[-1]) + step * np.asarray(A, dtype=float)
    if lyapunov is not None:
        M = _in_metric(M, lyapunov)
    return np.linalg.norm(M, ord=2, axis=(1, 2))


def _in_metric(A: np.ndarray, lyapunov: np.ndarray) -> np.ndarray:
    """L^T A L^-T with P = L L^T: A in coordinates where V = e^T P e is the squared norm."""
    L = np.linalg.cholesky(lyapunov)
    return L.T @ A @ np.linalg.inv(L.T)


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
    if isinstance(eps, bool) or not isinstance(eps, (int, float, np.integer, np.floating)):
        raise TypeError(f"eps must be a number, got {type(eps).__name__} {eps!r}")
    eps = float(eps)
    if not np.isfinite(eps) or eps <= 0:
        raise ValueError(f"eps must be a finite positive margin, got {eps}")
    return eps


def _point(value, D: int, where: str) -> np.ndarray:
    p = np.asarray(value, dtype=float)
    if p.shape != (D,):
        raise ValueError(f"{where} must have shape ({D},), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{where} contains NaN or inf")
    return p


def _validate_target(target, D: int, K: int) -> list[np.ndarray | None]:
    """The attractor of every system: a list of K (D,) points or None (free)."""
    if target is None:
        return [None] * K
    if isinstance(target, np.ndarray) or not isinstance(target, (list, tuple)) or not any(
            t is None for t in target):
        t = np.asarray(target, dtype=float)
        if t.shape not in ((D,), (K, D)):
            raise ValueError(f"target must have shape ({D},) or ({K}, {D}), got shape {np.shape(target)}")
        if not np.all(np.isfinite(t)):
            raise ValueError("target contains NaN or inf")
        return [t.copy() for _ in range(K)] if t.ndim == 1 else [row.copy() for row in t]
    if len(target) != K:
        raise ValueError(f"target must list one attractor (or None) per system: {K} entries, got {len(target)}")
    return [None if t is None else _point(t, D, f"target[{i}]") for i, t in enumerate(target)]


def _shared_target(targets) -> np.ndarray | None:
    first = targets[0]
    if first is None or any(t is None or not np.array_equal(t, first) for t in targets):
        return None
    return first


def _validate_lyapunov(lyapunov, D: int, targets) -> np.ndarray:
    """The metric P (identity when None), symmetric positive definite, with a shared target."""
    if lyapunov is None:
        return np.eye(D)
    P = np.asarray(lyapunov, dtype=float)
    if P.shape != (D, D):
        raise ValueError(f"lyapunov must have shape ({D}, {D}), got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise ValueError("lyapunov contains NaN or inf")
    if not np.allclose(P, P.T, rtol=1e-10, atol=1e-12 * np.abs(P).max()):
        raise ValueError("lyapunov must be symmetric")
    P = 0.5 * (P + P.T)
    lam = np.linalg.eigvalsh(P)
    if not lam[0] > 1e-12 * lam[-1]:
        raise ValueError(f"lyapunov must be positive definite (eigenvalues {lam.tolist()})")
    if _shared_target(targets) is None:
        raise ValueError("a lyapunov metric certifies the blend only with one shared target x* for every system")
    return P


def _validate_capture(radius, targets) -> float:
    if isinstance(radius, bool) or not isinstance(radius, (int, float, np.integer, np.floating)):
        raise TypeError(f"capture_radius must be a number, got {type(radius).__name__} {radius!r}")
    radius = float(radius)
    if not math.isfinite(radius) or radius < 0:
        raise ValueError(f"capture_radius must be a finite number >= 0, got {radius!r}")
    if radius > 0 and targets[-1] is None:
        raise ValueError("capture_radius needs the last system pinned to the goal (a target for it)")
    return radius


def _validate_step(step, eps) -> float | None:
    if step is None:
        return None
    if isinstance(step, bool) or not isinstance(step, (int, float, np.integer, np.floating)):
        raise TypeError(f"step must be a number of seconds or None, got {type(step).__name__} {step!r}")
    step = float(step)
    if not math.isfinite(step) or step <= 0:
        raise ValueError(f"step must be a finite number of seconds > 0, got {step!r}")
    if step * eps >= 1:
        raise ValueError(f"step * eps = {step * eps:g} must be < 1 (the Euler map cannot contract faster)")
    return step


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
    """Scaled regression data (module docstring): ``y_n ~ sum_i h_ni W_i phi_i(n)``.

    The unknowns of output dimension d are the columns' coefficients ``z[d, c]``; column c
    belongs to system ``owner[c]``. A free system has the columns [u (D), 1], a pinned one
    [u - u*_i (D)]; ``offset[i]`` is the first column of system i.
    """

    columns: np.ndarray  # (N, C) h_ni phi_i(n)_f
    features: list  # per system (N, F_i) phi_i
    y: np.ndarray  # (N, D) velocities / s_v
    H: np.ndarray  # (N, K) weights
    mu: np.ndarray  # (D,) data centre
    s_v: float  # velocity scale
    targets: list  # per system (D,) or None
    offset: np.ndarray  # (K + 1,) column offsets
    centres: np.ndarray  # (K, D) where a projection leaves each field unchanged


def _prepare(X: np.ndarray, Y: np.ndarray, H: np.ndarray, targets) -> _Data:
    """Centre and scale the data (see module docstring, "Numerical conditioning")."""
    mu = X.mean(axis=0)
    s_v = float(np.sqrt(np.mean(Y**2)))
    if not s_v > 0:
        s_v = 1.0  # all velocities are zero: any scale works
    U = (X - mu) / s_v
    ones = np.ones((X.shape[0], 1))
    features = [np.hstack([U, ones]) if t is None else U - (t - mu) / s_v for t in targets]
    offset = np.concatenate([[0], np.cumsum([f.shape[1] for f in features])])
    columns = np.hstack([H[:, [i]] * f for i, f in enumerate(features)])
    centres = np.array([mu if t is None else t for t in targets])
    return _Data(columns=columns, features=features, y=Y / s_v, H=H, mu=mu, s_v=s_v, targets=targets,
                 offset=offset, centres=centres)


def _unscale(z: np.ndarray, data: _Data) -> tuple[np.ndarray, np.ndarray]:
    """Map the scaled unknowns z (D * C,) back to A (K, D, D) and b (K, D)."""
    D = data.y.shape[1]
    Z = np.asarray(z, dtype=float).reshape(D, -1)
    K = len(data.targets)
    A = np.empty((K, D, D))
    b = np.empty((K, D))
    for i, t in enumerate(data.targets):
        o = data.offset[i]
        A[i] = Z[:, o:o + D]
        b[i] = data.s_v * Z[:, o + D] - A[i] @ data.mu if t is None else -A[i] @ t
    return A, b


def _ridge(diag: np.ndarray) -> float:
    """Tiny ridge relative to the mean of a Hessian diagonal."""
    return _RIDGE_REL * float(np.mean(diag)) + _RIDGE_ABS


def _per_state_gram(data: _Data, i: int) -> tuple[np.ndarray, np.ndarray]:
    """G_i = phi_i^T diag(h_i^2) phi_i / N (F_i, F_i) and g_i = phi_i^T diag(h_i^2) y / N (F_i, D)."""
    N = data.y.shape[0]
    w = data.H[:, i] ** 2
    phi = data.features[i]
    return (phi * w[:, None]).T @ phi / N, (phi * w[:, None]).T @ data.y / N


def _weighted_least_squares(data: _Data) -> np.ndarray:
    """Per-state weighted LS (the paper's initialisation) in scaled form, z (D * C,)."""
    D = data.y.shape[1]
    Z = np.empty((D, data.offset[-1]))
    for i in range(len(data.targets)):
        G, g = _per_state_gram(data, i)
        G[np.diag_indices_from(G)] += _ridge(np.diag(G))
        Z[:, data.offset[i]:data.offset[i + 1]] = np.linalg.solve(G, g).T
    return Z.reshape(-1)


def _quadratic_cost(data: _Data, formulation: str) -> tuple[np.ndarray, np.ndarray, float]:
    """Return (Q, c, k) with cost ``0.5 z^T Q z + c^T z + k`` and z ordered by (d, column).

    The cost equals ``(1/N) sum_n ||r_n||^2 / s_v^2``; the Hessian is ``I_D (x) G``.
    """
    N, D = data.y.shape
    C = data.offset[-1]
    if formulation == "blended":
        G = data.columns.T @ data.columns / N
        g = data.columns.T @ data.y / N  # (C, D)
    else:
        G = np.zeros((C, C))
        g = np.empty((C, D))
        for i in range(len(data.targets)):
            s = slice(data.offset[i], data.offset[i + 1])
            G[s, s], g[s] = _per_state_gram(data, i)
    G[np.diag_indices(C)] += _ridge(np.diag(G))
    Q = np.kron(np.eye(D), G)
    c = -2.0 * g.T.reshape(-1)
    k = float(np.sum(data.y**2) / N)
    return 2.0 * Q, c, k


# --------------------------------------------------------------------------------------------
# Drake program
# --------------------------------------------------------------------------------------------


def _build_program(data: _Data, formulation: str, eps: float, metric: np.ndarray, step: float | None = None,
                   terminal_eps: float | None = None):
    """Build the MathematicalProgram; return it and the vector of decision variables z. The last
    system's margin is ``terminal_eps`` (default eps)."""
    from pydrake.solvers import MathematicalProgram

    D = data.y.shape[1]
    C = data.offset[-1]
    prog = MathematicalProgram()
    z = prog.NewContinuousVariables(D * C, "z")
    Z = z.reshape(D, C)
    K = len(data.targets)
    for i in range(K):
        A = Z[:, data.offset[i]:data.offset[i] + D]
        rate = terminal_eps if i == K - 1 and terminal_eps is not None else eps
        # numpy's object-dtype loops report spurious FP flags raised inside Drake's symbolic
        # operators ("invalid value encountered in add"); nothing numeric happens here.
        with np.errstate(invalid="ignore"):
            lmi = -(A.T @ metric + metric @ A) - 2.0 * rate * metric
            prog.AddLinearMatrixInequalityConstraint(lmi)
            if step is not None:
                # ||I + step A||_P <= rho  <=>  [[rho P, M^T P], [P M, rho P]] >= 0, M = I + step A
                rho = 1.0 - step * rate
                PM = metric @ (np.eye(D) + step * A)
                prog.AddLinearMatrixInequalityConstraint(np.block([[rho * metric, PM.T], [PM, rho * metric]]))
    Q, c, k = _quadratic_cost(data, formulation)
    prog.AddQuadraticCost(Q, c, k, z, is_convex=True)
    return prog, z


def _make_solver(solver: str):
    """Return the Drake solver object and its options for a validated solver key."""
    from pydrake.solvers import ClarabelSolver, ScsSolver, SolverOptions

    cls, settings = (ScsSolver, _SCS_OPTIONS) if solver == "scs" else (ClarabelSolver, _CLARABEL_OPTIONS)
    options = SolverOptions()
    for key, val in settings.items():
        options.SetOption(cls.id(), key, val)
    return cls(), options


def _solve(prog, z: np.ndarray, z_init: np.ndarray, solver: str):
    """Solve the program from the LS initial guess; return (result, solver name)."""
    drake_solver, options = _make_solver(solver)
    name = drake_solver.SolverName()
    if not (drake_solver.available() and drake_solver.enabled()):
        raise StableFitError(f"solver {name} is not available/enabled in this Drake build")
    from .solve_together import solve

    result = solve(drake_solver, prog, z, z_init, options)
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
    A: np.ndarray, b: np.ndarray, eps: float, result, solver_name: str, centre: np.ndarray,
    metric: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Check success and the margin; project tolerance-level violations (module docstring)."""
    if not result.is_success():
        raise StableFitError(f"stable fit with solver {solver_name} failed: {_status_text(result)}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        raise StableFitError(f"solver {solver_name} returned non-finite values ({_status_text(result)})")
    lyapunov = None if metric is None or np.array_equal(metric, np.eye(len(metric))) else metric
    At = A if lyapunov is None else _in_metric(A, lyapunov)
    eig = np.linalg.eigvalsh(0.5 * (At + np.swapaxes(At, -1, -2)))
    lam = eig[:, -1]
    excess = lam + eps  # > 0 means the margin is not met
    scale = eps + np.abs(eig).max(axis=1)  # eps + ||.||_2
    bad = np.flatnonzero(excess > _PROJECTION_TOL_REL * scale)
    if bad.size:
        raise StableFitError(_violation_message(solver_name, result, bad, lam, excess, eps))
    A, b = A.copy(), b.copy()
    for i in np.flatnonzero(excess > 0):
        # Shift to the margin, a few ulps inside; keep the field unchanged at the centre.
        shift = excess[i] + 1e-9 * eps + 8 * np.finfo(float).eps * scale[i]
        A[i] -= shift * np.eye(A.shape[1])
        b[i] += shift * (centre if centre.ndim == 1 else centre[i])
        _LOG.info("system %d: projected by %.3g (solver %s tolerance)", i, shift, solver_name)
    lam = contraction_rates(A, lyapunov)
    bad = np.flatnonzero(lam > -eps * (1 - _EIG_TOL_REL))
    if bad.size:
        raise StableFitError(_violation_message(solver_name, result, bad, lam, lam + eps, eps))
    return A, b


def _verify_step(A, step, eps, lyapunov, solver_name, result) -> None:
    """The Euler maps contract, checked as ||I + step A_i||_P <= 1 - step eps / 2: the program asks
    for 1 - step eps, and an interior-point solver lands within a small fraction of that margin."""
    if step is None:
        return
    norms = euler_norms(A, step, lyapunov)
    bad = np.flatnonzero(norms > 1.0 - 0.5 * step * eps)
    if bad.size:
        items = ", ".join(f"system {i}: {norms[i]:.9g}" for i in bad)
        raise StableFitError(f"stable fit with solver {solver_name} ({_status_text(result)}) violates the Euler "
                             f"contraction ||I + step A_i|| <= 1 - step eps / 2 = {1 - 0.5 * step * eps:.9g}: {items}")


def _violation_message(solver_name, result, bad, lam, excess, eps) -> str:
    """Describe which systems violate the margin and by how much."""
    items = ", ".join(f"system {i}: max eig {lam[i]:.6g} exceeds -eps by {excess[i]:.3g}" for i in bad)
    return (
        f"stable fit with solver {solver_name} ({_status_text(result)}) violates "
        f"the contraction margin rate_i <= -eps = {-eps:.6g}: {items}"
    )
