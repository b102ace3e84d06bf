"""Save and load a learned model: a GaussianHSMM and, optionally, its stable linear systems.

The file is a plain ``.npz`` archive (``np.savez``) of numeric and string arrays only: nothing is
pickled on writing, and reading uses ``np.load(..., allow_pickle=False)``, so loading a file
never runs code from it. Every entry is checked on loading; a bad file raises
:class:`ModelFileError` with a message naming the file and the problem.

Format ``"hsmm_drake-model"``, version 2 (version 1 files, without the optional systems entries
below, are read too). Entries (K states, D dimensions):

========================  ===================  =============================================
entry                     dtype / shape        meaning
========================  ===================  =============================================
format                    str                  ``"hsmm_drake-model"``
version                   int                  ``1``
startprob                 float (K,)           ``hsmm.startprob_``
transmat                  float (K, K)         ``hsmm.transmat_`` (zero diagonal)
means                     float (K, D)         ``hsmm.means_``
covars                    float (K, D, D)      ``hsmm.covars_``
duration_means            float (K,)           ``hsmm.duration_means_`` (steps)
duration_vars             float (K,)           ``hsmm.duration_vars_`` (steps^2)
dmax                      int                  ``hsmm.dmax_``
hyperparameters           str (JSON object)    dmax (int or null), left_to_right, reg,
                                               min_duration_var, right_censored, n_iter, tol,
                                               params, init_params
metadata                  str (JSON object)    free-form, e.g. ``{"dt": 0.02}``
mean_length               float (optional)     ``hsmm.mean_length_`` when the model was fitted
systems_A                 float (K, D, D)      ``LinearSystems.A``      } all six present,
systems_b                 float (K, D)         ``LinearSystems.b``      } or none (no
systems_A_init            float (K, D, D)      ``LinearSystems.A_init`` } systems)
systems_b_init            float (K, D)         ``LinearSystems.b_init`` }
systems_eps               float                ``LinearSystems.eps``    }
systems_solver            str                  ``LinearSystems.solver`` }
systems_goal              float (D,) opt.      ``LinearSystems.goal`` (the last attractor)
systems_lyapunov          float (D, D) opt.    ``LinearSystems.lyapunov`` (needs the goal)
systems_capture           float opt.           ``LinearSystems.capture_radius`` (needs the goal)
systems_capture_arming    int opt.             ``LinearSystems.capture_arming`` (1 when true; 0 or
                                               absent: false; needs the capture)
systems_step              float opt.           ``LinearSystems.step`` (Euler step certified)
systems_metric            float (D, D) opt.    ``LinearSystems.metric`` (second order: the P of the margin)
systems_order             int opt.             ``LinearSystems.order`` (1 when absent; 2: D even, the
                                               first D/2 rows of every A_i are [0, I] and of b_i zero)
bank_<m>__<entry>         as <entry>           a weighting's own systems: ``<entry>`` is one of the
                                               ``systems_*`` entries above, ``<m>`` a name of
                                               ``hsmm_drake.banks.BANK_MECHANISMS`` (``Skill.banks``);
                                               the same checks as the shared systems, which they
                                               need, with the same goal and order; version 3
========================  ===================  =============================================

The guarantees are checked on loading, from eigenvalues, not taken from the file: every system
contracts at rate eps in its metric (P, or the identity), a pinned system's attractor is the goal
(every system when certified, the last one otherwise) and, with a step, every Euler map
contracts.

Any other entry is refused (a misspelt ``systems_a`` must not silently drop the systems).
The round trip is exact: every array comes back bit for bit (the HSMM is validated with
``GaussianHSMM.from_params`` but keeps the stored arrays, not renormalized copies), and the
hyperparameters are restored. Fit diagnostics (``monitor_``, ``n_iter_``, ``converged_``) are
not stored.

Saving validates the model with the same checks as loading (a model that could not be loaded is
never written) and is atomic: the archive is written to a temporary file in the target folder,
flushed to disk and moved over the target with ``os.replace``, so a failed save leaves any
previous file untouched.
"""

from __future__ import annotations

import json
import math
import os
import secrets
from pathlib import Path
from typing import Any

import numpy as np

from ._npz import ArchiveError, read_npz
from .learning._checks import (DURATION_MEAN_MAX as _DURATION_MEAN_MAX, DURATION_VAR_RANGE as _DURATION_VAR_RANGE,
                               MAX_ABS as _MAX_ABS, MAX_DIMS as _MAX_DIMS, MAX_DMAX as _MAX_DMAX,
                               MAX_FILTER as _MAX_FILTER, MAX_STATES as _MAX_STATES, check_params, check_positive)
from .learning._em import check_em_settings
from .learning.hsmm import GaussianHSMM
from .banks import BANK_MECHANISMS
from .learning.stable_ds import _EIG_TOL_REL, LinearSystems, _validate_eps, contraction_rates, euler_norms

__all__ = ["FORMAT", "VERSION", "ModelFileError", "load_model", "load_model_with_banks", "save_model"]

FORMAT = "hsmm_drake-model"
"""The ``format`` tag of a model file."""
VERSION = 2
"""The format version written by :func:`save_model` for a model without banks; :func:`load_model`
reads it and versions 1 and 3."""
BANKS_VERSION = 3
"""The format version of a file with a weighting's own systems (``bank_<m>__`` entries)."""
READABLE_VERSIONS = (1, 2, 3)

_HSMM_ARRAYS = ("startprob", "transmat", "means", "covars", "duration_means", "duration_vars")
_REQUIRED = ("format", "version", *_HSMM_ARRAYS, "dmax", "hyperparameters", "metadata")
_SYSTEM_ARRAYS = ("systems_A", "systems_b", "systems_A_init", "systems_b_init")
_SYSTEM_KEYS = (*_SYSTEM_ARRAYS, "systems_eps", "systems_solver")
_SYSTEM_OPTIONAL = ("systems_goal", "systems_lyapunov", "systems_capture", "systems_step", "systems_metric",
                    "systems_order", "systems_capture_arming")
_OPTIONAL = ("mean_length", *_SYSTEM_OPTIONAL)
_KNOWN = frozenset(_REQUIRED + _SYSTEM_KEYS + _OPTIONAL)
_BANK_KEYS = (*_SYSTEM_KEYS, *_SYSTEM_OPTIONAL)
_KNOWN_FILES = _KNOWN | {f"bank_{m}__{key}" for m in BANK_MECHANISMS for key in _BANK_KEYS}
# The ranges a model's numbers must lie in are those of from_params (learning/_checks.py), checked
# here on saving and loading before anything is built.
_HYPERPARAMETERS = ("dmax", "left_to_right", "reg", "reg_scale", "min_duration_var", "right_censored", "n_iter", "tol",
                    "params", "init_params")
_LEARNED = ("startprob_", "transmat_", "means_", "covars_", "duration_means_", "duration_vars_", "dmax_")


class ModelFileError(ValueError):
    """A model file cannot be read: the message names the file and what is wrong with it."""


class _Invalid(ValueError):
    """A problem with the entries, without the file name (added by the caller)."""


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def save_model(path, hsmm: GaussianHSMM, systems: LinearSystems | None = None,
               metadata: dict | None = None, banks: dict | None = None) -> Path:
    """Write ``hsmm`` (fitted, or built with ``from_params``), ``systems`` and ``metadata``.

    Args:
        path: target file; ``.npz`` is appended when the name does not end with it (as
            ``np.savez`` does). An existing file is replaced atomically.
        hsmm: the model; its learned attributes and hyperparameters are stored.
        systems: the stable linear systems (one per HSMM state), or None.
        metadata: free-form JSON object (str keys; None, bool, int, finite float, str, list,
            tuple and dict values; tuples come back as lists), e.g. ``{"dt": 0.02}``.
        banks: a weighting's own systems by mechanism name (``Skill.banks``), or None; they
            need ``systems`` and share its goal and order.

    Returns:
        The path written.

    Raises:
        ValueError: the model, the systems or the metadata cannot be stored (the message names
            the attribute or metadata key); nothing is written then.
        OSError: the file cannot be written; any previous file is left as it was.
    """
    path = Path(os.fspath(path))
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    try:
        entries = _entries(hsmm, systems, metadata, banks)
        _decode(entries)                 # what is written must load
    except _Invalid as err:
        raise ValueError(f"cannot save model to {path}: {err}") from None
    _write_atomic(path, entries)
    return path


def load_model(path) -> tuple[GaussianHSMM, LinearSystems | None, dict]:
    """Read a file written by :func:`save_model`.

    Returns:
        ``(hsmm, systems, metadata)``: the GaussianHSMM, the LinearSystems (None if the file has
        none) and the metadata dict.

    Raises:
        ModelFileError: the path is not a file, not an npz archive, holds pickled (object) data,
            misses or adds entries, has another format tag or version, or holds invalid
            parameters (wrong or inconsistent shapes, NaN/inf, covariances not positive
            definite, transmat rows not summing to 1 or 0, nonzero transmat diagonal, startprob
            not a distribution, non-positive duration variances, dmax < 1, systems without the
            stability margin max eig((A_i + A_i^T)/2) <= -eps, malformed JSON).
    """
    return load_model_with_banks(path)[:3]


def load_model_with_banks(path) -> tuple[GaussianHSMM, LinearSystems | None, dict, dict]:
    """:func:`load_model` and the file's banks: ``(hsmm, systems, metadata, banks)``, banks a dict
    mechanism name -> LinearSystems (empty when the file has none), each checked as the shared
    systems are."""
    path = Path(os.fspath(path))
    try:
        return _decode(_read_entries(path))
    except _Invalid as err:
        raise ModelFileError(f"{path}: {err}") from None


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def _entries(hsmm, systems, metadata, banks=None) -> dict[str, np.ndarray]:
    """The archive entries of a model (checked by _decode before writing)."""
    if not isinstance(hsmm, GaussianHSMM):
        raise _Invalid(f"hsmm must be a GaussianHSMM, got {type(hsmm).__name__}")
    missing = [name for name in _LEARNED if not hasattr(hsmm, name)]
    if missing:
        raise _Invalid(f"the HSMM is not fitted (missing {', '.join(missing)}); fit it or use from_params")
    if systems is not None and not isinstance(systems, LinearSystems):
        raise _Invalid(f"systems must be a LinearSystems or None, got {type(systems).__name__}")
    banks = dict(banks or {})
    if banks and systems is None:
        raise _Invalid("banks need the shared systems")
    for name, bank in banks.items():
        if name not in BANK_MECHANISMS:
            raise _Invalid(f"unknown bank {name!r}; valid: {', '.join(BANK_MECHANISMS)}")
        if not isinstance(bank, LinearSystems):
            raise _Invalid(f"bank {name} must be a LinearSystems, got {type(bank).__name__}")
    version = BANKS_VERSION if banks else VERSION
    out = {"format": np.array(FORMAT), "version": np.array(version, dtype=np.int64)}
    for name in _HSMM_ARRAYS:
        out[name] = _float_array(f"hsmm.{name}_", getattr(hsmm, name + "_"))
    out["dmax"] = _int_scalar("hsmm.dmax_", hsmm.dmax_)
    out["hyperparameters"] = np.array(_dumps(_hyperparameters(hsmm), "hyperparameters"))
    out["metadata"] = np.array(_metadata_json(metadata))
    mean_length = getattr(hsmm, "mean_length_", None)
    if mean_length is not None:
        out["mean_length"] = _float_array("hsmm.mean_length_", mean_length, ndim=0)
    if systems is not None:
        out.update(_system_entries(systems, "systems"))
    for name, bank in banks.items():
        out.update({f"bank_{name}__{key}": value
                    for key, value in _system_entries(bank, f"banks[{name!r}]").items()})
    for name, value in out.items():   # plain data only: nothing np.savez would pickle
        assert value.dtype.kind in "fiuU", (name, value.dtype)
    return out


def _system_entries(systems, label: str) -> dict[str, np.ndarray]:
    """The ``systems_*`` entries of one LinearSystems (``label`` names it in errors)."""
    out = {}
    for name in _SYSTEM_ARRAYS:
        attr = name[len("systems_"):]
        out[name] = _float_array(f"{label}.{attr}", getattr(systems, attr))
    out["systems_eps"] = _float_array(f"{label}.eps", systems.eps, ndim=0)
    if not isinstance(systems.solver, str):
        raise _Invalid(f"{label}.solver must be a str, got {type(systems.solver).__name__}")
    out["systems_solver"] = np.array(systems.solver)
    if systems.goal is not None:
        out["systems_goal"] = _float_array(f"{label}.goal", systems.goal, ndim=1)
    if systems.lyapunov is not None:
        out["systems_lyapunov"] = _float_array(f"{label}.lyapunov", systems.lyapunov, ndim=2)
    if systems.capture_radius:
        out["systems_capture"] = _float_array(f"{label}.capture_radius", systems.capture_radius, ndim=0)
    if systems.capture_arming:
        out["systems_capture_arming"] = _int_scalar(f"{label}.capture_arming", 1)
    if systems.step is not None:
        out["systems_step"] = _float_array(f"{label}.step", systems.step, ndim=0)
    if systems.metric is not None:
        out["systems_metric"] = _float_array(f"{label}.metric", systems.metric, ndim=2)
    if systems.order != 1:
        out["systems_order"] = _int_scalar(f"{label}.order", systems.order)
    return out


def _float_array(name, value, ndim=None) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise _Invalid(f"{name} is not an array of real numbers ({err})") from None
    if ndim is not None and arr.ndim != ndim:
        raise _Invalid(f"{name} must be {'a number' if ndim == 0 else f'{ndim}-D'}, got shape {arr.shape}")
    return arr


def _int_scalar(name, value) -> np.ndarray:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise _Invalid(f"{name} must be an integer, got {value!r}")
    return np.array(int(value), dtype=np.int64)


def _hyperparameters(hsmm) -> dict[str, Any]:
    """The constructor arguments, as JSON values (numpy scalars become Python ones)."""
    def plain(value):
        if isinstance(value, np.generic):
            return value.item()
        return value
    return {name: plain(getattr(hsmm, name)) for name in _HYPERPARAMETERS}


def _metadata_json(metadata) -> str:
    if metadata is None:
        metadata = {}
    if not isinstance(metadata, dict):
        raise _Invalid(f"metadata must be a dict, got {type(metadata).__name__}")
    _check_json(metadata, "metadata")
    return _dumps(metadata, "metadata")


def _check_json(value, where: str) -> None:
    """Raise _Invalid naming the first key (path) whose value is not plain JSON."""
    if value is None or isinstance(value, (bool, int, str)):
        return
    if isinstance(value, float):
        if not math.isfinite(value):
            raise _Invalid(f"{where} is {value!r}, which JSON cannot represent")
        return
    if isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            _check_json(item, f"{where}[{i}]")
        return
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str):
                raise _Invalid(f"{where} has the key {key!r} of type {type(key).__name__}; JSON keys must be str")
            _check_json(item, f"{where}[{key!r}]")
        return
    raise _Invalid(f"{where} is not JSON-serialisable (type {type(value).__name__}): {value!r}")


def _dumps(value, what: str) -> str:
    try:
        return json.dumps(value, allow_nan=False, ensure_ascii=False)
    except (TypeError, ValueError) as err:
        raise _Invalid(f"{what} is not JSON-serialisable: {err}") from None


def _write_atomic(path: Path, entries: dict[str, np.ndarray]) -> None:
    """np.savez into a temporary file beside ``path``, fsync, then os.replace it over ``path``."""
    folder = path.parent
    if not folder.is_dir():
        raise FileNotFoundError(f"cannot save model to {path}: the folder {folder} does not exist")
    tmp = folder / f".{path.name}.{secrets.token_hex(8)}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)   # mode as umask allows
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **entries)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    try:                                  # make the rename itself durable (POSIX)
        dir_fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dir_fd)
    except OSError:
        pass
    finally:
        os.close(dir_fd)


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


def _read_entries(path: Path) -> dict[str, np.ndarray]:
    """All entries of the archive, read by the strict reader (:mod:`hsmm_drake._npz`: sizes are
    checked before anything is allocated, nothing is unpickled); raises _Invalid on any problem."""
    if not path.exists():
        raise _Invalid("no such file")
    if not path.is_file():
        raise _Invalid("not a file")
    try:
        return read_npz(path, _KNOWN_FILES, max_members=len(_KNOWN_FILES))
    except ArchiveError as err:
        raise _Invalid(str(err)) from None


def _decode(entries: dict[str, np.ndarray]) -> tuple[GaussianHSMM, LinearSystems | None, dict, dict]:
    """Validate the entries and build the model; raises _Invalid naming the problem."""
    _check_header(entries)
    missing = [name for name in _REQUIRED if name not in entries]
    present = [name for name in _SYSTEM_KEYS if name in entries]
    if present:
        missing += [name for name in _SYSTEM_KEYS if name not in entries]
    if missing:
        raise _Invalid(f"missing entries: {', '.join(missing)}")
    extras = [name for name in _SYSTEM_OPTIONAL if name in entries]
    if extras and not present:
        raise _Invalid(f"entries {', '.join(extras)} without the linear systems")
    if extras and int(_scalar(entries, "version", "iu", "an integer")) < 2:
        raise _Invalid(f"entries {', '.join(extras)} need format version 2")

    arrays = {name: _real_array(entries, name) for name in
              _HSMM_ARRAYS + (_SYSTEM_ARRAYS if present else ()) + tuple(extras)}
    _check_shapes(arrays)
    for name, arr in arrays.items():
        if not np.all(np.isfinite(arr)):
            raise _Invalid(f"{name} contains NaN or inf")
    dmax = _scalar(entries, "dmax", "iu", "an integer")
    _check_ranges(arrays, int(dmax))
    hyper = _load_hyperparameters(_string(entries, "hyperparameters"),
                                  int(_scalar(entries, "version", "iu", "an integer")))
    metadata = _loads(_string(entries, "metadata"), "metadata")

    model_dmax = hyper.pop("dmax")
    try:
        hsmm = GaussianHSMM.from_params(*(arrays[name] for name in _HSMM_ARRAYS), dmax=int(dmax), **hyper)
    except ValueError as err:
        raise _Invalid(f"invalid HSMM parameters: {err}") from None
    for name in _HSMM_ARRAYS:            # exact arrays, not from_params' renormalized copies
        setattr(hsmm, name + "_", arrays[name].copy())
    hsmm.dmax = model_dmax
    if "mean_length" in entries:
        mean_length = float(_scalar(entries, "mean_length", "fiu", "a number"))
        if not (math.isfinite(mean_length) and mean_length >= 0):
            raise _Invalid(f"mean_length must be a finite number >= 0, got {mean_length!r}")
        hsmm.mean_length_ = mean_length

    systems = _load_systems(entries, arrays) if present else None
    banks = _load_banks(entries, arrays["means"], systems)
    return hsmm, systems, metadata, banks


def _load_banks(entries, means, systems) -> dict[str, LinearSystems]:
    """The ``bank_<m>__`` entries, each group checked as the shared systems, with their goal and order."""
    banks = {}
    for name in BANK_MECHANISMS:
        prefix = f"bank_{name}__"
        sub = {key[len(prefix):]: value for key, value in entries.items() if key.startswith(prefix)}
        if not sub:
            continue
        if systems is None:
            raise _Invalid(f"bank {name} without the shared linear systems")
        if int(_scalar(entries, "version", "iu", "an integer")) < BANKS_VERSION:
            raise _Invalid(f"bank {name} needs format version {BANKS_VERSION}")
        try:
            missing = [key for key in _SYSTEM_KEYS if key not in sub]
            if missing:
                raise _Invalid(f"missing entries: {', '.join(missing)}")
            arrays = {key: _real_array(sub, key) for key in _SYSTEM_ARRAYS + tuple(k for k in _SYSTEM_OPTIONAL if k in sub)}
            _check_shapes(dict(arrays, means=means))
            for key, arr in arrays.items():
                if not np.all(np.isfinite(arr)):
                    raise _Invalid(f"{key} contains NaN or inf")
            _check_magnitudes(arrays, _SYSTEM_ARRAYS + ("systems_goal",))
            bank = _load_systems(sub, arrays)
            if bank.order != systems.order:
                raise _Invalid(f"order {bank.order} differs from the shared systems' {systems.order}")
            if (bank.goal is None) != (systems.goal is None) or (
                    bank.goal is not None and not np.allclose(bank.goal, systems.goal, rtol=1e-12, atol=1e-12)):
                raise _Invalid("its goal differs from the shared systems'")
        except _Invalid as err:
            raise _Invalid(f"bank {name}: {err}") from None
        banks[name] = bank
    return banks


def _check_ranges(arrays, dmax: int) -> None:
    """Sizes and magnitudes a model can have (module constants), before anything is built."""
    k, d = arrays["means"].shape
    if k > _MAX_STATES or d > _MAX_DIMS:
        raise _Invalid(f"K={k} states and D={d} dimensions exceed what a model file may hold "
                       f"({_MAX_STATES}, {_MAX_DIMS})")
    if not 1 <= dmax <= _MAX_DMAX or k * dmax > _MAX_FILTER:
        raise _Invalid(f"dmax must be an integer >= 1 and <= {_MAX_DMAX} with K * dmax <= {_MAX_FILTER}, got {dmax}")
    _check_magnitudes(arrays, ("means",) + _SYSTEM_ARRAYS + ("systems_goal",))
    means, variances = arrays["duration_means"], arrays["duration_vars"]
    if means.size and not (means.min() >= 0 and means.max() <= _DURATION_MEAN_MAX):
        raise _Invalid(f"duration_means must lie in [0, {_DURATION_MEAN_MAX:g}] steps, got {means.tolist()}")
    low, high = _DURATION_VAR_RANGE
    if variances.size and not (variances.min() >= low and variances.max() <= high):
        raise _Invalid(f"duration_vars must be positive, within [{low:g}, {high:g}] steps^2, got {variances.tolist()}")
    covars = arrays["covars"]
    if covars.size:
        scale = np.abs(covars).max()
        if not 1e-200 < scale < 1e200:
            raise _Invalid(f"covars have a magnitude of {scale:.3g}, out of [1e-200, 1e200]")


def _check_magnitudes(arrays, names) -> None:
    """Entries of the arrays ``names`` (those present) within +-_MAX_ABS."""
    for name in names:
        if name in arrays and arrays[name].size and np.abs(arrays[name]).max() > _MAX_ABS:
            raise _Invalid(f"{name} has entries beyond +-{_MAX_ABS:g} (max |value| {np.abs(arrays[name]).max():.3g})")


def _check_header(entries) -> None:
    if "format" in entries:
        tag = _string(entries, "format")
        if tag != FORMAT:
            raise _Invalid(f"format tag is {tag!r}, expected {FORMAT!r}")
    if "version" in entries:
        version = _scalar(entries, "version", "iu", "an integer")
        if version not in READABLE_VERSIONS:
            raise _Invalid(f"unsupported format version {int(version)} (this hsmm_drake reads versions "
                           f"{', '.join(map(str, READABLE_VERSIONS))})")


def _real_array(entries, name) -> np.ndarray:
    arr = entries[name]
    if arr.dtype.kind not in "fiu":
        raise _Invalid(f"{name} has dtype {arr.dtype}, expected real numbers")
    return arr.astype(np.float64, copy=False)


def _scalar(entries, name, kinds: str, what: str):
    arr = entries[name]
    if arr.ndim != 0 or arr.dtype.kind not in kinds:
        raise _Invalid(f"{name} must be {what}, got an array of dtype {arr.dtype} and shape {arr.shape}")
    return arr[()]


def _string(entries, name) -> str:
    return str(_scalar(entries, name, "U", "a string"))


def _check_shapes(arrays) -> None:
    """K and D come from means; every other array must agree. All mismatches are listed."""
    means = arrays["means"]
    if means.ndim != 2 or means.shape[0] < 1 or means.shape[1] < 1:
        raise _Invalid(f"means must have shape (K, D) with K, D >= 1, got {means.shape}")
    k, d = means.shape
    expected = {"startprob": (k,), "transmat": (k, k), "covars": (k, d, d), "duration_means": (k,),
                "duration_vars": (k,), "systems_A": (k, d, d), "systems_b": (k, d),
                "systems_A_init": (k, d, d), "systems_b_init": (k, d), "systems_goal": (d,),
                "systems_lyapunov": (d, d), "systems_capture": (), "systems_step": (),
                "systems_metric": (d, d), "systems_order": (), "systems_capture_arming": ()}
    bad = [f"{name} has shape {arrays[name].shape}, expected {shape}"
           for name, shape in expected.items() if name in arrays and arrays[name].shape != shape]
    if bad:
        raise _Invalid(f"inconsistent shapes (means has shape {means.shape}: K={k} states, D={d} dimensions): "
                       + "; ".join(bad))


def _loads(text: str, what: str) -> dict:
    def no_constant(name):
        raise ValueError(f"{name} is not valid JSON")

    try:
        value = json.loads(text, parse_constant=no_constant)
    except ValueError as err:
        raise _Invalid(f"malformed {what} JSON ({err})") from None
    if not isinstance(value, dict):
        raise _Invalid(f"malformed {what} JSON: expected an object, got {type(value).__name__}")
    return value


def _load_hyperparameters(text: str, version: int = VERSION) -> dict[str, Any]:
    hyper = _loads(text, "hyperparameters")
    if version == 1 and "reg_scale" not in hyper:
        hyper["reg_scale"] = 1.0            # version 1 models had an absolute covariance floor
    missing = [name for name in _HYPERPARAMETERS if name not in hyper]
    unknown = sorted(set(hyper) - set(_HYPERPARAMETERS))
    if missing or unknown:
        problems = ([f"missing {', '.join(missing)}"] if missing else []) + \
                   ([f"unexpected {', '.join(unknown)}"] if unknown else [])
        raise _Invalid(f"hyperparameters: {'; '.join(problems)}")

    def number(name):
        value = hyper[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _Invalid(f"hyperparameter {name} must be a number, got {value!r}")

    def flag(name):
        if not isinstance(hyper[name], bool):
            raise _Invalid(f"hyperparameter {name} must be true or false, got {hyper[name]!r}")

    try:
        for name in ("reg", "min_duration_var", "tol"):
            number(name)
        flag("left_to_right")
        flag("right_censored")
        check_positive("reg", hyper["reg"], allow_zero=True)
        check_positive("min_duration_var", hyper["min_duration_var"])
        check_em_settings(hyper["n_iter"], hyper["tol"])
        for name in ("params", "init_params"):
            if not isinstance(hyper[name], str):
                raise _Invalid(f"hyperparameter {name} must be a string, got {hyper[name]!r}")
            check_params(name, hyper[name], GaussianHSMM._letters)
        dmax = hyper["dmax"]
        if dmax is not None and (isinstance(dmax, bool) or not isinstance(dmax, int) or dmax < 1):
            raise _Invalid(f"hyperparameter dmax must be an integer >= 1 or null, got {dmax!r}")
        scale = hyper["reg_scale"]
        if scale is not None:
            number("reg_scale")
            check_positive("reg_scale", scale)
    except _Invalid:
        raise
    except ValueError as err:
        raise _Invalid(f"invalid hyperparameter: {err}") from None
    return hyper


def _load_systems(entries, arrays) -> LinearSystems:
    eps = float(_scalar(entries, "systems_eps", "fiu", "a number"))
    try:
        eps = _validate_eps(eps)
    except ValueError as err:
        raise _Invalid(f"systems_eps: {err}") from None
    solver = _string(entries, "systems_solver")
    A, b = arrays["systems_A"], arrays["systems_b"]
    goal = arrays.get("systems_goal")
    P = arrays.get("systems_lyapunov")
    capture = float(arrays["systems_capture"]) if "systems_capture" in arrays else 0.0
    step = float(arrays["systems_step"]) if "systems_step" in arrays else None
    if (P is not None or capture) and goal is None:
        raise _Invalid("systems_lyapunov and systems_capture need systems_goal")
    M = arrays.get("systems_metric")
    for name, value in (("systems_lyapunov", P), ("systems_metric", M)):
        if value is not None and (not np.allclose(value, value.T, rtol=1e-12, atol=0.0)
                                  or np.linalg.eigvalsh(0.5 * (value + value.T))[0] <= 0):
            raise _Invalid(f"{name} must be symmetric positive definite")
    order = _load_order(entries, A, b)
    if order == 2 and P is None and M is None:
        raise _Invalid("second-order systems need systems_metric or systems_lyapunov (their P)")
    metric_used = P if P is not None else M
    if capture < 0:
        raise _Invalid(f"systems_capture must be >= 0, got {capture!r}")
    arming = _load_arming(entries, capture)
    if step is not None and not (step > 0 and step * eps < 1):
        raise _Invalid(f"systems_step must be > 0 with step * eps < 1, got {step!r}")
    lam = contraction_rates(A, metric_used)
    bad = np.flatnonzero(lam > -eps * (1 - _EIG_TOL_REL))
    if bad.size:
        items = ", ".join(f"system {i}: {lam[i]:.6g}" for i in bad)
        metric = "the metric P" if metric_used is not None else "max eig((A_i + A_i^T)/2)"
        raise _Invalid(f"systems_A violate the stability margin (contraction rate in {metric}) <= -eps = "
                       f"{-eps:.6g} ({items})")
    if goal is not None:
        pinned = slice(None) if P is not None else slice(-1, None)
        residual = np.abs(np.einsum("kij,j->ki", A[pinned], goal) + b[pinned]).max()
        scale = 1.0 + np.abs(b).max() + np.abs(A).max() * np.abs(goal).max()
        if residual > 1e-9 * scale:
            raise _Invalid(f"systems_goal is not the attractor of the {'systems' if P is not None else 'last system'}"
                           f" (A goal + b = {residual:.3g})")
    if step is not None:
        norms = euler_norms(A, step, metric_used)
        if np.any(norms > 1.0 - 0.5 * step * eps):
            raise _Invalid(f"systems_step: the Euler maps do not contract (norms {norms.round(9).tolist()})")
    return LinearSystems(A=A.copy(), b=b.copy(), A_init=arrays["systems_A_init"].copy(),
                         b_init=arrays["systems_b_init"].copy(), eps=eps, solver=solver,
                         goal=None if goal is None else goal.copy(), lyapunov=None if P is None else P.copy(),
                         capture_radius=capture, step=step, metric=None if M is None else M.copy(), order=order,
                         capture_arming=arming)


def _load_arming(entries, capture: float) -> bool:
    """systems_capture_arming (false when absent): 0 or 1, and 1 only with a capture to arm."""
    if "systems_capture_arming" not in entries:
        return False
    value = int(_scalar(entries, "systems_capture_arming", "iu", "an integer"))
    if value not in (0, 1):
        raise _Invalid(f"systems_capture_arming must be 0 or 1, got {value}")
    if value and not capture:
        raise _Invalid("systems_capture_arming needs systems_capture (there is no capture to arm)")
    return bool(value)


def _load_order(entries, A, b) -> int:
    """systems_order (1 when absent); a second-order file must have the structure it claims."""
    if "systems_order" not in entries:
        return 1
    order = int(_scalar(entries, "systems_order", "iu", "an integer"))
    if order not in (1, 2):
        raise _Invalid(f"systems_order must be 1 or 2, got {order}")
    if order == 2:
        d2 = A.shape[1]
        if d2 % 2:
            raise _Invalid(f"second-order systems need an even state dimension, got {d2}")
        d = d2 // 2
        top = np.hstack([np.zeros((d, d)), np.eye(d)])
        if not (np.all(A[:, :d, :] == top) and np.all(b[:, :d] == 0)):
            raise _Invalid("second-order systems_A/systems_b must have [0, I] and 0 as their first D/2 rows")
    return order
