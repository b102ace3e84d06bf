"""Checks of user input shared by every entry point: the error names the parameter and the value.

Each function returns the value converted to its plain type, or raises ``TypeError`` (a value of
the wrong type: a string where a number is needed, a bool where an integer is) or ``ValueError``
(the right type, out of range or not finite). They run before anything reaches Drake, numba or
an allocation.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["NotFittedError", "array", "choice", "flag", "integer", "real"]


class NotFittedError(ValueError, AttributeError):
    """A model was used before it was fitted (or built with ``from_params``)."""


def _describe(value) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def real(name: str, value, *, low: float | None = None, high: float | None = None, low_open: bool = False,
         high_open: bool = False, finite: bool = True) -> float:
    """A real number (not a bool or a string) within [low, high] (open ends on request)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {_describe(value)}")
    value = float(value)
    if math.isnan(value) or (finite and math.isinf(value)):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if low is not None and (value < low or (low_open and value == low)):
        raise ValueError(f"{name} must be {'>' if low_open else '>='} {low:g}, got {value!r}")
    if high is not None and (value > high or (high_open and value == high)):
        raise ValueError(f"{name} must be {'<' if high_open else '<='} {high:g}, got {value!r}")
    return value


def integer(name: str, value, *, low: int | None = None, high: int | None = None) -> int:
    """An integer (not a bool, not a float such as 2.5 or 2.0) within [low, high]."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} {_describe(value)}")
    value = int(value)
    if low is not None and value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value}")
    if high is not None and value > high:
        raise ValueError(f"{name} must be an integer <= {high}, got {value}")
    return value


def flag(name: str, value) -> bool:
    """A bool (True or False, numpy's too), nothing else."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {type(value).__name__} {_describe(value)}")
    return bool(value)


def choice(name: str, value, valid) -> str:
    """One of the strings ``valid``."""
    if not isinstance(value, str):
        raise TypeError(f"{name} must be one of {', '.join(map(repr, valid))}, got {type(value).__name__} "
                        f"{_describe(value)}")
    if value not in valid:
        raise ValueError(f"unknown {name} {value!r}; valid: {', '.join(valid)}")
    return value


def array(name: str, value, *, shape: tuple | None = None, ndim: int | None = None, finite: bool = True,
          low: float | None = None, high: float | None = None, max_abs: float | None = None) -> np.ndarray:
    """A float array of the given shape (None entries match any size) with finite values in range."""
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be an array of numbers, got a {type(value).__name__}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{name} must be an array of numbers ({err})") from None
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    if shape is not None and (arr.ndim != len(shape) or any(s is not None and a != s for a, s in zip(arr.shape, shape))):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"{name} contains NaN or inf (first at index {tuple(int(i) for i in bad)})")
    if low is not None and arr.size and arr.min() < low:
        raise ValueError(f"{name} must be >= {low:g}, got a minimum of {arr.min()!r}")
    if high is not None and arr.size and arr.max() > high:
        raise ValueError(f"{name} must be <= {high:g}, got a maximum of {arr.max()!r}")
    if max_abs is not None and arr.size and np.abs(arr).max() > max_abs:
        raise ValueError(f"{name} must be within +-{max_abs:g}, got {np.abs(arr).max()!r}")
    return arr
