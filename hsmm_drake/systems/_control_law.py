"""The torque of CartesianCompliantController's control law from one arm state, as one kernel.

The law is written out in hsmm_drake/systems/controller.py. Like hsmm_drake/_kernels.py, it
exists twice: a loop version compiled by numba (one call of a few microseconds instead of some
twenty numpy and LAPACK calls) and a numpy/LAPACK version (the fallback without numba, and the
cross-check of the tests). HSMM_DRAKE_NO_NUMBA=1 forces the numpy version.

Arguments of both (n joints; arrays float64, C-contiguous):
    J (6, n)       spatial Jacobian [J_w; J_v] of the end-effector point, in world
    M (n, n)       mass matrix (used only by the null-space term)
    tau_ff (n)     -tau_g + C v - d_j v (the state-only part)
    R, R_d (9,)    end-effector orientation and its target, row-major 3 x 3
    q, q0, v (n)   positions, posture target, velocities
    u, a_ff (3)    velocity command and clipped feed-forward acceleration
    gains (11,)    [m, k_v, F_max, k_R, d_R, k_q, d_q, use_orientation, use_null_space, a, b]
                   (a, b: the speed governor's fractions of the velocity limits; b = 0: no governor)
    effort (n)     symmetric torque limits
    speed_limit (n) joint velocity limits (> 0 where the governor is on)
Returns tau (n). Raises ValueError if M or J M^-1 J^T is not positive definite.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

from .._kernels import HAVE_NUMBA

LAMBDA_DAMPING = 1e-6
"""Added to the diagonal of J M^-1 J^T: damps its inverse near singularities."""


def _wrench(J, R, R_d, v, u, a_ff, gains):
    """[torque; force] in world from the translation and orientation terms."""
    V = J @ v
    wrench = np.zeros(6)
    m, k_v, f_max, k_R, d_R = gains[0], gains[1], gains[2], gains[3], gains[4]
    if m > 0:
        force = m * (a_ff + k_v * (u - V[3:]))
        norm = math.sqrt(force @ force)
        wrench[3:] = force if norm <= f_max else force * (f_max / norm)
    if gains[7] > 0:
        S = R_d.reshape(3, 3) @ R.reshape(3, 3).T
        e_R = 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])
        wrench[:3] = k_R * e_R - d_R * V[:3]
    return wrench


def _govern(tau, v, gains, effort, speed_limit):
    """The speed governor: tau_i -> (1 - s_i) tau_i - s_i sign(v_i) effort_i, with
    s_i = clip((|v_i| / speed_limit_i - a) / (b - a), 0, 1) (in place; b = 0: unchanged)."""
    low, high = gains[9], gains[10]
    if high > 0.0:
        for i in range(tau.shape[0]):
            s = (abs(v[i]) / speed_limit[i] - low) / (high - low)
            if s > 0.0:
                s = min(s, 1.0)
                tau[i] = (1.0 - s) * tau[i] - s * math.copysign(effort[i], v[i])
    return tau


def _govern_numpy(tau, v, gains, effort, speed_limit):
    low, high = gains[9], gains[10]
    if high > 0.0:
        s = np.clip((np.abs(v) / speed_limit - low) / (high - low), 0.0, 1.0)
        tau = (1.0 - s) * tau - s * np.sign(v) * effort
    return tau


def compliant_torque_numpy(J, M, tau_ff, R, R_d, q, q0, v, u, a_ff, gains, effort, speed_limit):
    tau = tau_ff + J.T @ _wrench_numpy(J, R, R_d, v, u, a_ff, gains)
    if gains[8] > 0:
        tau0 = gains[5] * (q0 - q) - gains[6] * v
        M_chol, info = lapack.dpotrf(M)
        if info != 0:
            raise ValueError("mass matrix is not positive definite")
        M_inv_JT, _ = lapack.dpotrs(M_chol, J.T)
        Lambda_inv = J @ M_inv_JT + LAMBDA_DAMPING * np.eye(6)
        L_chol, info = lapack.dpotrf(Lambda_inv)
        if info != 0:
            raise ValueError("J M^-1 J^T is not positive definite")
        y, _ = lapack.dpotrs(L_chol, J @ lapack.dpotrs(M_chol, tau0)[0])
        tau = tau + tau0 - J.T @ y
    return _govern_numpy(np.minimum(np.maximum(tau, -effort), effort), v, gains, effort, speed_limit)


_wrench_numpy = _wrench


def _cholesky_loops(A):
    """Lower factor L with L L^T = A; an empty array if A is not positive definite."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return np.zeros((0, 0))
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    return L


def _cholesky_solve_loops(L, b):
    """x with L L^T x = b, b of shape (n,) or (n, m)."""
    x = b.copy()
    n = L.shape[0]
    for i in range(n):                       # L z = b
        for k in range(i):
            x[i] -= L[i, k] * x[k]
        x[i] /= L[i, i]
    for i in range(n - 1, -1, -1):           # L^T x = z
        for k in range(i + 1, n):
            x[i] -= L[k, i] * x[k]
        x[i] /= L[i, i]
    return x


def _compliant_torque_loops(J, M, tau_ff, R, R_d, q, q0, v, u, a_ff, gains, effort, speed_limit):
    tau = tau_ff + J.T @ _wrench(J, R, R_d, v, u, a_ff, gains)
    if gains[8] > 0:
        tau0 = gains[5] * (q0 - q) - gains[6] * v
        M_chol = _cholesky_loops(M)
        if M_chol.shape[0] == 0:
            raise ValueError("mass matrix is not positive definite")
        M_inv_JT = _cholesky_solve_loops(M_chol, np.ascontiguousarray(J.T))
        Lambda_inv = J @ M_inv_JT
        for i in range(6):
            Lambda_inv[i, i] += LAMBDA_DAMPING
        L_chol = _cholesky_loops(Lambda_inv)
        if L_chol.shape[0] == 0:
            raise ValueError("J M^-1 J^T is not positive definite")
        y = _cholesky_solve_loops(L_chol, J @ _cholesky_solve_loops(M_chol, tau0))
        tau = tau + tau0 - J.T @ y
    return _govern(np.minimum(np.maximum(tau, -effort), effort), v, gains, effort, speed_limit)


if HAVE_NUMBA:
    from numba import njit

    _wrench = njit(cache=True)(_wrench)
    _cholesky_loops = njit(cache=True)(_cholesky_loops)
    _cholesky_solve_loops = njit(cache=True)(_cholesky_solve_loops)
    _govern = njit(cache=True)(_govern)
    compliant_torque = njit(cache=True)(_compliant_torque_loops)
else:   # pragma: no cover - exercised only without numba
    compliant_torque = compliant_torque_numpy
