"""Fuzzing the model-file reader: every corrupt or out-of-range file raises ModelFileError, and nothing
else, quickly; a file that still loads is a valid model whose weightings run without NaN."""

from __future__ import annotations

import io
import struct
import time
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hsmm_drake.io import ModelFileError, load_model, save_model
from hsmm_drake.skill import Skill
from hsmm_drake.weighting import make_weighting

from test_io import make_hsmm, make_systems


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    path = save_model(tmp_path_factory.mktemp("fuzz") / "model.npz", make_hsmm(), make_systems(), {"dt": 0.02})
    return path.read_bytes()


def _load_or_refuse(path):
    """Load the file; a ModelFileError is fine, anything else fails; a loaded model must run."""
    t0 = time.perf_counter()
    try:
        hsmm, systems, _ = load_model(path)
    except ModelFileError:
        assert time.perf_counter() - t0 < 5.0
        return "refused"
    for name in ("gmm", "hsmm", "thsmm"):
        H = make_weighting(name, hsmm).run(np.repeat(hsmm.means_[:1], 30, axis=0))
        assert np.all(np.isfinite(H)) and np.allclose(H.sum(axis=1), 1.0)
    assert time.perf_counter() - t0 < 5.0
    return "loaded"


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_random_byte_flips(tmp_path, original, data):
    raw = bytearray(original)
    for _ in range(data.draw(st.integers(1, 8))):
        raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    path = tmp_path / "flipped.npz"
    path.write_bytes(bytes(raw))
    _load_or_refuse(path)


def _members(original):
    with zipfile.ZipFile(io.BytesIO(original)) as archive:
        return {info.filename: archive.read(info) for info in archive.infolist()}


def _write(path, members):
    with zipfile.ZipFile(path, "w") as archive:         # CRCs recomputed: only the content is corrupt
        for name, payload in members.items():
            archive.writestr(name, payload)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_crc_consistent_corruptions(tmp_path, original, data):
    members = _members(original)
    name = data.draw(st.sampled_from(sorted(members)))
    payload = bytearray(members[name])
    for _ in range(data.draw(st.integers(1, 6))):
        payload[data.draw(st.integers(0, len(payload) - 1))] = data.draw(st.integers(0, 255))
    if data.draw(st.booleans()):
        payload = payload[:data.draw(st.integers(0, len(payload)))]          # truncated too
    members[name] = bytes(payload)
    path = tmp_path / "corrupt.npz"
    _write(path, members)
    _load_or_refuse(path)


def _npy(header: str, payload: bytes = b"") -> bytes:
    text = header.encode("latin1")
    text += b" " * (-(10 + len(text) + 1) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text)) + text + payload


@pytest.mark.parametrize(("header", "payload", "match"), [
    ("{'descr': '<f8', 'fortran_order': False, 'shape': (1099511627776,), }", b"", "elements"),
    ("{'descr': '<f8', 'fortran_order': False, 'shape': (3, 2), }", b"\x00" * 8, "holds 8 bytes"),
    ("{'descr': '|O', 'fortran_order': False, 'shape': (3,), }", b"", "object array"),
    ("{'descr': '>f8', 'fortran_order': False, 'shape': (3,), }", b"\x00" * 24, "dtype"),
    ("{'descr': '<f8', 'fortran_order': True, 'shape': (3,), }", b"\x00" * 24, "Fortran"),
    ("{'descr': '<f8', 'fortran_order': False, 'shape': (-3,), }", b"", "malformed"),
    ("{'descr': '<f8', 'fortran_order': False, 'shape': (3,), 'x': __import__('os')}", b"", "malformed"),
    ("{'descr': '<f8' 'fortran_order': False, 'shape': ((3,), }", b"", "malformed"),
])
def test_crafted_headers_are_refused_before_allocating(tmp_path, original, header, payload, match):
    members = _members(original)
    members["means.npy"] = _npy(header, payload)
    path = tmp_path / "crafted.npz"
    _write(path, members)
    with pytest.raises(ModelFileError, match=match):
        load_model(path)


@pytest.mark.parametrize(("entry", "value", "match"), [
    ("dmax", np.array(10**7), "dmax must be"),
    ("duration_vars", np.array([1e-320, 1.0, 1.0]), "duration_vars must be positive"),
    ("duration_means", np.array([1e200, 1.0, 1.0]), "duration_means must lie"),
    ("means", np.full((3, 2), 1e200), "means has entries beyond"),
])
def test_out_of_range_values_are_refused(tmp_path, original, entry, value, match):
    members = _members(original)
    buffer = io.BytesIO()
    np.save(buffer, value)
    members[f"{entry}.npy"] = buffer.getvalue()
    path = tmp_path / "range.npz"
    _write(path, members)
    with pytest.raises(ModelFileError, match=match):
        load_model(path)


def test_a_zip_with_an_unsupported_compression_method_is_refused(tmp_path, original):
    members = _members(original)
    path = tmp_path / "lzma.npz"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_LZMA) as archive:
        for name, payload in members.items():
            archive.writestr(name, payload)
    with pytest.raises(ModelFileError, match="compression"):
        load_model(path)


def test_a_skill_record_that_is_malformed_is_refused(tmp_path):
    skill = Skill(make_hsmm(), make_systems(), 0.02, np.zeros(2), 50)
    path = skill.save(tmp_path / "skill.npz", {"note": "x"})
    assert Skill.load(path).n_steps == 50
    hsmm, systems, meta = load_model(path)
    meta["skill"]["dt"] = "fast"
    save_model(path, hsmm, systems, meta)
    with pytest.raises(ModelFileError, match="malformed skill record"):
        Skill.load(path)
