"""Validation of user input shared by the estimators (errors name the problem)."""

from __future__ import annotations

import numpy as np

from .. import _validate
from .._validate import NotFittedError

# Ranges a model's numbers must lie in (checked by from_params and by model files, before anything is
# built): beyond them the filters' quadratic forms and duration pmfs overflow, or their memory explodes.
MAX_STATES, MAX_DIMS = 10_000, 1_000
MAX_DMAX, MAX_FILTER = 1_000_000, 10_000_000     # dmax, and K * dmax (the HSMM filter's size)
MAX_ABS = 1e100                                  # means, systems, goals
DURATION_MEAN_MAX, DURATION_VAR_RANGE = 1e9, (1e-6, 1e18)


def check_demonstrations(demos, n_states: int | None = None, n_dims: int | None = None) -> list[np.ndarray]:
    """Return the demonstrations as a list of finite float arrays of shape (N_m, D).

    Args:
        demos: a list of arrays (N_m, D), or one such array.
        n_states: when given, every demonstration must hold at least this many samples.
        n_dims: when given, D must equal it (a fitted model's dimension).

    Raises:
        ValueError: naming the demonstration and the problem.
    """
    if isinstance(demos, (str, bytes)):
        raise ValueError(f"demonstrations must be a list of (N_m, D) arrays of numbers, got a {type(demos).__name__} "
                         f"{_short(demos)}")
    if isinstance(demos, np.ndarray) and demos.ndim == 2:
        demos = [demos]
    if isinstance(demos, np.ndarray) and demos.ndim != 2:
        raise ValueError(f"demonstrations must be a list of (N_m, D) arrays; got one array of shape {demos.shape}")
    try:
        demos = list(demos)
    except TypeError:
        raise ValueError("demonstrations must be a list of (N_m, D) arrays") from None
    if not demos:
        raise ValueError("no demonstrations were given (an empty list)")
    out = []
    for m, x in enumerate(demos):
        if isinstance(x, (str, bytes)):
            raise ValueError(f"demonstration {m} must be an (N_m, D) array of numbers, got a {type(x).__name__} "
                             f"{_short(x)}")
        try:
            x = np.asarray(x, dtype=float)
        except (TypeError, ValueError) as err:
            raise ValueError(f"demonstration {m} must be an (N_m, D) array of numbers: {err}") from None
        if x.ndim != 2:
            hint = "; use x[:, None] for one-dimensional data" if x.ndim == 1 else ""
            raise ValueError(f"demonstration {m} has shape {x.shape}, expected (N_m, D){hint}")
        if x.shape[1] < 1:
            raise ValueError(f"demonstration {m} has no dimensions (shape {x.shape})")
        if x.shape[0] < 1:
            raise ValueError(f"demonstration {m} has no samples (shape {x.shape})")
        if not np.all(np.isfinite(x)):
            bad = np.argwhere(~np.isfinite(x))[0]
            raise ValueError(f"demonstration {m} contains NaN or inf (first at sample {bad[0]}, dimension {bad[1]})")
        out.append(x)
    dims = {x.shape[1] for x in out}
    if len(dims) > 1:
        raise ValueError(f"demonstrations have different dimensions D: {[x.shape[1] for x in out]}")
    if n_dims is not None and out[0].shape[1] != n_dims:
        raise ValueError(f"demonstrations have dimension D={out[0].shape[1]}, but the model has D={n_dims}")
    if n_states is not None:
        for m, x in enumerate(out):
            if x.shape[0] < n_states:
                raise ValueError(
                    f"demonstration {m} has {x.shape[0]} samples, fewer than the {n_states} states "
                    "(each state needs at least one sample of every demonstration)")
    return out


def _short(text) -> str:
    text = repr(text)
    return text if len(text) <= 40 else text[:37] + "..."


def check_n_states(n_states) -> int:
    if isinstance(n_states, (bool, np.bool_)) or not isinstance(n_states, (int, np.integer)) or n_states < 1:
        raise ValueError(f"n_states must be an integer >= 1, got {n_states!r}")
    if n_states > MAX_STATES:
        raise ValueError(f"n_states must be <= {MAX_STATES}, got {n_states}")
    return int(n_states)


def check_fitted(model, attribute: str = "means_") -> None:
    """NotFittedError naming the estimator when it has not been fitted (or built with from_params)."""
    if not hasattr(model, attribute):
        raise NotFittedError(f"this {type(model).__name__} is not fitted yet: call fit(demos) or from_params(...) first")


def check_positive(name: str, value, allow_zero: bool = False) -> float:
    if isinstance(value, (bool, np.bool_, str, bytes)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be a finite number {bound}, got {value!r}")
    return value


def check_duration_parameters(means, variances, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian state durations (steps) in the ranges the duration pmfs stay finite in."""
    means = _validate.array("duration_means", means, shape=(k,), low=0.0, high=DURATION_MEAN_MAX)
    low, high = DURATION_VAR_RANGE
    variances = _validate.array("duration_vars", variances, shape=(k,))
    if variances.size and not (variances.min() >= low and variances.max() <= high):
        raise ValueError(f"duration_vars must be positive, within [{low:g}, {high:g}] steps^2, got {variances.tolist()}")
    return means.copy(), variances.copy()


def check_params(name: str, letters: str, allowed: str) -> str:
    if not isinstance(letters, str):
        raise TypeError(f"{name} must be a string of letters from {allowed!r}, got {type(letters).__name__} {letters!r}")
    bad = sorted(set(letters) - set(allowed))
    if bad:
        raise ValueError(f"{name}={letters!r} has unknown letters {bad}; allowed: {allowed!r}")
    return letters


def check_probability_vector(name: str, p, size: int) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {p.shape}")
    if not np.all(np.isfinite(p)) or np.any(p < 0) or not np.isclose(p.sum(), 1.0, atol=1e-8):
        raise ValueError(f"{name} must be finite, non-negative and sum to 1 (sum is {p.sum()!r})")
    return p / p.sum()


def check_transmat(transmat, size: int, zero_diagonal: bool) -> np.ndarray:
    """Rows sum to 1, or to 0 for a terminal state (no way out)."""
    a = np.asarray(transmat, dtype=float)
    if a.shape != (size, size):
        raise ValueError(f"transmat must have shape ({size}, {size}), got {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError("transmat must be finite and non-negative")
    rows = a.sum(axis=1)
    bad = ~(np.isclose(rows, 1.0, atol=1e-8) | (rows == 0))
    if np.any(bad):
        raise ValueError(f"transmat rows must sum to 1 (or be all zero for a terminal state); rows {np.flatnonzero(bad).tolist()} sum to {rows[bad].tolist()}")
    if zero_diagonal and np.any(np.diag(a) != 0):
        raise ValueError("an HSMM transmat must have a zero diagonal (state durations are modelled explicitly)")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(rows[:, None] > 0, a / np.where(rows > 0, rows, 1)[:, None], 0.0)


def check_log_densities(log_b) -> np.ndarray:
    """(N, K) log emission densities as a contiguous float array; every entry must be finite."""
    log_b = np.ascontiguousarray(log_b, dtype=float)
    bad = ~np.isfinite(log_b)
    if bad.any():
        t, i = np.argwhere(bad)[0]
        raise ValueError(f"the log-density of sample {t} under state {i} is {log_b[t, i]}: the sample is too far "
                         "from the model for float64 arithmetic (or the model is invalid)")
    return log_b
