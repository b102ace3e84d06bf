"""A strict reader of ``.npz`` archives of plain arrays: sizes checked before anything is allocated.

``np.load`` trusts the file: a header may declare a shape of 2**40 elements (MemoryError), a
corrupted header reaches Python's tokenizer (``tokenize.TokenError``), a corrupted archive reaches
an unsupported compression method (``NotImplementedError``). This reader parses the zip directory
and each ``.npy`` header itself and raises :class:`ArchiveError` for every problem, before reading
more bytes than the checked sizes allow:

- only members named ``<key>.npy``, stored or deflated, each at most ``max_bytes`` uncompressed,
  no duplicate names, at most ``max_members`` of them;
- ``.npy`` format versions 1.0, 2.0, 3.0; the header a literal dict with exactly the keys descr,
  fortran_order (False) and shape (a tuple of non-negative ints), matched by a strict pattern;
- dtypes little-endian float64, int64 or int32, bool, or unicode strings (``<U``n);
- the declared size (elements x item size) equal to the payload, and at most ``max_elements``.

Nothing is unpickled: object arrays are refused by their dtype.
"""

from __future__ import annotations

import re
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np

__all__ = ["ArchiveError", "read_npz"]

_MAGIC = b"\x93NUMPY"
_HEADER = re.compile(
    r"^\{\s*'descr'\s*:\s*'(?P<descr>[<>|=]?[a-zA-Z]\d*)'\s*,\s*'fortran_order'\s*:\s*(?P<fortran>True|False)\s*,"
    r"\s*'shape'\s*:\s*\((?P<shape>[\d\s,]*)\)\s*,?\s*\}\s*$")
_DTYPES = {"<f8": np.float64, "<i8": np.int64, "<i4": np.int32, "|b1": np.bool_}


class ArchiveError(ValueError):
    """The archive cannot be read as an npz of plain arrays (the message says why)."""


def read_npz(path: Path, allowed: frozenset, max_members: int = 64, max_bytes: int = 64 << 20,
             max_elements: int = 8_000_000, max_file_bytes: int = 256 << 20) -> dict[str, np.ndarray]:
    """All members of the archive at ``path`` as arrays; refuses members not in ``allowed``."""
    try:
        size = path.stat().st_size
    except OSError as err:
        raise ArchiveError(f"cannot read the file ({err})") from None
    if size > max_file_bytes:
        raise ArchiveError(f"the file has {size} bytes, more than a model file can ({max_file_bytes})")
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
            _check_directory(infos, allowed, max_members, max_bytes)
            return {info.filename[:-4]: _read_member(archive, info, max_bytes, max_elements) for info in infos}
    except ArchiveError:
        raise
    except zipfile.BadZipFile as err:
        raise ArchiveError(f"not an npz (zip) file ({err})") from None
    except (zipfile.LargeZipFile, NotImplementedError, EOFError, OSError, ValueError,
            RuntimeError, zlib.error, struct.error, KeyError, OverflowError, MemoryError, UnicodeError) as err:
        raise ArchiveError(f"not a readable npz archive ({type(err).__name__}: {err})") from None


def _check_directory(infos, allowed, max_members, max_bytes) -> None:
    if len(infos) > max_members:
        raise ArchiveError(f"the archive has {len(infos)} members, more than {max_members}")
    names = [info.filename for info in infos]
    if len(set(names)) != len(names):
        raise ArchiveError("the archive has duplicate member names")
    for info in infos:
        if not info.filename.endswith(".npy"):
            raise ArchiveError(f"member {info.filename!r} is not a .npy array")
    unknown = sorted(info.filename[:-4] for info in infos if info.filename[:-4] not in allowed)
    if unknown:
        raise ArchiveError(f"unexpected entries {unknown} (not a model file of this format?)")
    for info in infos:
        key = info.filename[:-4]
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise ArchiveError(f"entry {key!r} uses an unsupported compression method ({info.compress_type})")
        if info.file_size > max_bytes:
            raise ArchiveError(f"entry {key!r} declares {info.file_size} bytes, more than {max_bytes}")
        if info.flag_bits & 0x1:
            raise ArchiveError(f"entry {key!r} is encrypted")


def _read_member(archive, info, max_bytes, max_elements) -> np.ndarray:
    key = info.filename[:-4]
    with archive.open(info) as member:
        data = member.read(max_bytes + 1)            # zipfile checks the CRC at the end of the member
    if len(data) > max_bytes:
        raise ArchiveError(f"entry {key!r} holds more than {max_bytes} bytes")
    return _parse_npy(data, key, max_elements)


def _parse_npy(data: bytes, key: str, max_elements: int) -> np.ndarray:
    if len(data) < 10 or data[:6] != _MAGIC:
        raise ArchiveError(f"entry {key!r} is not a .npy array (bad magic)")
    major = data[6]
    if major == 1:
        (length,), start = struct.unpack("<H", data[8:10]), 10
    elif major in (2, 3):
        if len(data) < 12:
            raise ArchiveError(f"entry {key!r} has a truncated header")
        (length,), start = struct.unpack("<I", data[8:12]), 12
    else:
        raise ArchiveError(f"entry {key!r} has an unknown .npy format version {major}.{data[7]}")
    if start + length > len(data) or length > 65536:
        raise ArchiveError(f"entry {key!r} has a header of {length} bytes that does not fit")
    try:
        header = data[start:start + length].decode("utf8" if major == 3 else "latin1")
    except UnicodeDecodeError:
        raise ArchiveError(f"entry {key!r} has an undecodable header") from None
    match = _HEADER.match(header.strip())
    if match is None:
        raise ArchiveError(f"entry {key!r} has a malformed header {header.strip()[:60]!r}")
    if match["fortran"] != "False":
        raise ArchiveError(f"entry {key!r} is in Fortran order")
    shape = _shape(match["shape"], key)
    dtype = _dtype(match["descr"], key)
    count = int(np.prod(shape, dtype=np.int64)) if shape else 1
    if count > max_elements:
        raise ArchiveError(f"entry {key!r} declares {count} elements, more than {max_elements}")
    payload = data[start + length:]
    if len(payload) != count * dtype.itemsize:
        raise ArchiveError(f"entry {key!r} declares shape {shape} of {dtype} ({count * dtype.itemsize} bytes) "
                           f"but holds {len(payload)} bytes")
    return np.frombuffer(payload, dtype=dtype, count=count).reshape(shape).copy()


def _shape(text: str, key: str) -> tuple:
    parts = [p.strip() for p in text.split(",")]
    if parts and parts[-1] == "":
        parts = parts[:-1]
    if any(not p.isdigit() for p in parts) or len(parts) > 8:
        raise ArchiveError(f"entry {key!r} has a malformed shape ({text})")
    return tuple(int(p) for p in parts)


def _dtype(descr: str, key: str) -> np.dtype:
    if descr in _DTYPES:
        return np.dtype(_DTYPES[descr])
    if "O" in descr:
        raise ArchiveError(f"entry {key!r} holds an object array (pickled data), which is never loaded")
    unicode = re.fullmatch(r"<U(\d{1,7})", descr)
    if unicode and 0 < int(unicode[1]) <= 1_000_000:
        return np.dtype(descr)
    raise ArchiveError(f"entry {key!r} has dtype {descr!r}; model files hold only float64, int64, int32, "
                       "bool and unicode arrays (never objects)")
