"""Multivariate Gaussian helpers with precomputed factors (log-pdf of K states at once)."""

from __future__ import annotations

import numpy as np

from .._kernels import log_gauss

LOG_2PI = np.log(2.0 * np.pi)


def regularized_covariance(X: np.ndarray, weights: np.ndarray, mean: np.ndarray, floor: float) -> np.ndarray:
    """Weighted covariance sum_n w_n (x_n - mean)(x_n - mean)^T / sum_n w_n + floor * I."""
    diff = X - mean
    total = weights.sum()
    cov = (weights[:, None] * diff).T @ diff / total
    cov = 0.5 * (cov + cov.T)
    return cov + floor * np.eye(X.shape[1])


def data_scale(X: np.ndarray) -> float:
    """The data's own variance scale: trace(Cov(X)) / D of the pooled samples (units^2).

    Constant data has no spread; its mean square is used then (and 1 for data that is all zero),
    so the scale is still proportional to the units of X.
    """
    X = np.asarray(X, dtype=float)
    scale = float(np.trace(np.atleast_2d(np.cov(X, rowvar=False, bias=True)))) / X.shape[1] if len(X) > 1 else 0.0
    if not scale > 1e-300:
        scale = float(np.mean(X * X))
    return scale if scale > 1e-300 else 1.0


def covariance_floor(X: np.ndarray, reg: float, reg_scale: float | None) -> float:
    """What every covariance gets on its diagonal: reg x data_scale(X), or reg x reg_scale when given.

    With ``reg_scale=None`` the floor is relative: the same data in other units (x 1e-6 or x 1e6)
    gets the floor in those units, so EM learns the same states. ``reg_scale=1.0`` makes ``reg``
    an absolute value in the data's units^2.
    """
    return float(reg) * (data_scale(X) if reg_scale is None else float(reg_scale))


def check_gaussians(means, covars) -> tuple[np.ndarray, np.ndarray]:
    means = np.asarray(means, dtype=float)
    covars = np.asarray(covars, dtype=float)
    if means.ndim != 2:
        raise ValueError(f"means must have shape (K, D), got {means.shape}")
    k, d = means.shape
    if covars.shape != (k, d, d):
        raise ValueError(f"covars must have shape ({k}, {d}, {d}) to match means {means.shape}, got {covars.shape}")
    if not (np.all(np.isfinite(means)) and np.all(np.isfinite(covars))):
        raise ValueError("means and covars must be finite")
    if means.size and np.abs(means).max() > 1e100:
        raise ValueError(f"means has entries beyond +-1e100 (max |value| {np.abs(means).max():.3g})")
    if covars.size and not np.abs(covars).max() < 1e200:
        raise ValueError(f"covars have a magnitude of {np.abs(covars).max():.3g}, beyond 1e200")
    if not np.allclose(covars, np.swapaxes(covars, 1, 2), atol=1e-10 * max(1.0, np.abs(covars).max())):
        raise ValueError("covars must be symmetric")
    # Positive definiteness before the lower magnitude bound: a covariance of data with no spread is
    # all zero, and what the user needs to hear then is that it is singular (add regularization).
    for k, cov in enumerate(covars):
        try:
            np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            raise ValueError(f"the covariance of state {k} is not positive definite (the data has no spread "
                             "in some direction there): add regularization (reg > 0)") from None
    if covars.size and not np.abs(covars).max() > 1e-200:
        raise ValueError(f"covars have a magnitude of {np.abs(covars).max():.3g}, below 1e-200")
    return means, covars


class GaussianSet:
    """K Gaussians N(x; mu_k, Sigma_k) with Cholesky factors precomputed once."""

    def __init__(self, means: np.ndarray, covars: np.ndarray):
        self.means, self.covars = check_gaussians(means, covars)
        chol = np.linalg.cholesky(self.covars)
        eye = np.broadcast_to(np.eye(self.n_dims), chol.shape)
        self._chol_inv = np.ascontiguousarray(np.tril(np.linalg.solve(chol, eye)))   # L^-1, (K, D, D)
        self._log_norm = (-0.5 * self.n_dims * LOG_2PI
                          - np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1))

    @property
    def n_states(self) -> int:
        return self.means.shape[0]

    @property
    def n_dims(self) -> int:
        return self.means.shape[1]

    def log_pdf(self, X: np.ndarray) -> np.ndarray:
        """Log-densities of the rows of X (N, D) under every Gaussian: (N, K)."""
        diff = X[:, None, :] - self.means[None, :, :]
        z = np.einsum("kij,nkj->nki", self._chol_inv, diff)
        return self._log_norm - 0.5 * np.einsum("nki,nki->nk", z, z)

    def log_pdf_one(self, x: np.ndarray) -> np.ndarray:
        """Log-densities of one point x (D,) under every Gaussian: (K,). The per-step fast path."""
        return log_gauss(x, self.means, self._chol_inv, self._log_norm)


def gaussians_of(model) -> GaussianSet:
    """``GaussianSet(model.means_, model.covars_)``, kept on the model while its means and
    covariances hold the same values (the factors are computed once per set of parameters)."""
    cached = getattr(model, "_gaussian_cache", None)
    if cached is not None and np.array_equal(cached[0], model.means_) and np.array_equal(cached[1], model.covars_):
        return cached[2]
    gaussians = GaussianSet(model.means_, model.covars_)
    model._gaussian_cache = (gaussians.means.copy(), gaussians.covars.copy(), gaussians)
    return gaussians
