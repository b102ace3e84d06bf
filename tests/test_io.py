"""Save/load of a learned model (hsmm_drake.io): exact round trip, atomic writes, validated reads."""

import os
import re
import warnings
import zipfile

import numpy as np
import pytest

import hsmm_drake.io as model_io
from hsmm_drake.io import FORMAT, VERSION, ModelFileError, load_model, save_model
from hsmm_drake.learning import GaussianHSMM
from hsmm_drake.learning.stable_ds import LinearSystems

K, D = 3, 2
HYPER = dict(reg=1e-4, min_duration_var=0.7, left_to_right=True, right_censored=True, n_iter=7, tol=1e-3,
             params="tmd", init_params="d")
HSMM_ARRAYS = ("startprob", "transmat", "means", "covars", "duration_means", "duration_vars")
SYSTEM_ARRAYS = ("A", "b", "A_init", "b_init")


def make_hsmm():
    transmat = np.zeros((K, K))
    transmat[0, 1] = transmat[1, 2] = 1.0               # left-right; the last state is terminal
    means = np.array([[0.0, 0.1], [1.0, 0.7], [2.0, -0.3]])
    L = np.array([[[0.3, 0.0], [0.1, 0.2]], [[0.5, 0.0], [-0.2, 0.1]], [[0.2, 0.0], [0.05, 0.4]]])
    covars = L @ np.swapaxes(L, 1, 2) + 1e-3 * np.eye(D)
    return GaussianHSMM.from_params(np.eye(K)[0], transmat, means, covars, [12.3, 20.1, 7.7], [4.1, 9.9, 2.2],
                                    dmax=45, **HYPER)


def make_systems():
    rng = np.random.default_rng(1)
    skew = rng.normal(scale=0.3, size=(K, D, D))
    skew = skew - np.swapaxes(skew, 1, 2)
    A = -np.eye(D) - skew                               # symmetric part -I: stable with margin 1
    b = rng.normal(size=(K, D))
    return LinearSystems(A=A, b=b, A_init=A, b_init=b, eps=1e-3, solver="test")


def assert_same_hsmm(got, want):
    for name in HSMM_ARRAYS:
        a, b = getattr(got, name + "_"), getattr(want, name + "_")
        assert a.dtype == b.dtype and np.array_equal(a, b), name
    assert got.dmax_ == want.dmax_ and isinstance(got.dmax_, int)
    for name in ("n_states", "dmax", *HYPER):
        assert getattr(got, name) == getattr(want, name), name
        assert type(getattr(got, name)) is type(getattr(want, name)), name


@pytest.fixture
def good_file(tmp_path):
    return save_model(tmp_path / "model.npz", make_hsmm(), make_systems(), {"dt": 0.02})


def rewrite(src, dst=None, drop=(), **changes):
    """A copy of a model file with entries dropped or replaced, written by hand with np.savez."""
    with np.load(src, allow_pickle=False) as z:
        entries = {name: z[name] for name in z.files if name not in drop}
    entries.update(changes)
    dst = dst or src.with_name("bad.npz")
    np.savez(dst, **entries)
    return dst


def expect_refused(path, match):
    with pytest.raises(ModelFileError, match=match) as info:
        load_model(path)
    assert str(path) in str(info.value)                  # the message names the file
    return info.value


# -- round trip ----------------------------------------------------------------------------------


def test_round_trip_with_systems(tmp_path):
    hsmm, systems = make_hsmm(), make_systems()
    metadata = {"dt": 0.02, "shape": "Sshape", "nested": {"seeds": [1, 2], "ok": True, "none": None}}
    path = save_model(tmp_path / "model.npz", hsmm, systems, metadata)
    assert path == tmp_path / "model.npz" and path.is_file()
    assert os.listdir(tmp_path) == ["model.npz"]         # no temporary file left behind

    got, got_systems, got_metadata = load_model(path)
    assert isinstance(got, GaussianHSMM)
    assert_same_hsmm(got, hsmm)
    assert isinstance(got_systems, LinearSystems)
    for name in SYSTEM_ARRAYS:
        assert np.array_equal(getattr(got_systems, name), getattr(systems, name)), name
    assert got_systems.eps == systems.eps and got_systems.solver == "test"
    assert got_metadata == metadata
    # the loaded model works like the original
    assert np.array_equal(got.duration_pmf(), hsmm.duration_pmf())
    X, states = hsmm.sample(random_state=3)
    X2, states2 = got.sample(random_state=3)
    assert np.array_equal(X, X2) and np.array_equal(states, states2)
    assert got.score(X) == hsmm.score(X)
    x, h = np.array([0.3, -0.2]), np.array([0.2, 0.5, 0.3])
    assert np.array_equal(got_systems.velocity(x, h), systems.velocity(x, h))


def test_round_trip_without_systems(tmp_path):
    hsmm = make_hsmm()
    path = save_model(tmp_path / "hsmm_only", hsmm)
    assert path == tmp_path / "hsmm_only.npz"            # .npz appended, as np.savez does
    got, systems, metadata = load_model(path)
    assert_same_hsmm(got, hsmm)
    assert systems is None and metadata == {}


def test_round_trip_of_fitted_model_is_exact(tmp_path):
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 1.0, 40)
    demos = [np.c_[t, np.sin(3 * t)] + 0.01 * rng.standard_normal((40, 2)) for _ in range(3)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hsmm = GaussianHSMM(3, n_iter=3).fit(demos)      # dmax=None: the footnote rule
    got, _, _ = load_model(save_model(tmp_path / "fitted.npz", hsmm))
    assert_same_hsmm(got, hsmm)
    assert got.dmax is None and got.mean_length_ == hsmm.mean_length_
    assert got.score(demos) == hsmm.score(demos)


def test_file_holds_plain_arrays_only(good_file):
    with zipfile.ZipFile(good_file) as zf:
        assert all(name.endswith(".npy") for name in zf.namelist())
    with np.load(good_file, allow_pickle=False) as z:
        assert str(z["format"]) == FORMAT and int(z["version"]) == VERSION == 2
        assert z["version"].dtype.kind == "i"
        assert all(z[name].dtype.kind in "fiU" for name in z.files)


# -- saving --------------------------------------------------------------------------------------


@pytest.mark.parametrize("metadata, match", [
    ({"dt": 0.02, "bad": object()}, r"metadata\['bad'\] is not JSON-serialisable"),
    ({"deep": {"x": [1, np.int64(2)]}}, r"metadata\['deep'\]\['x'\]\[1\]"),
    ({"dt": float("nan")}, r"metadata\['dt'\] is nan"),
    ({1: "a"}, r"key 1 of type int"),
    ([("dt", 0.02)], r"metadata must be a dict"),
])
def test_save_refuses_non_json_metadata(tmp_path, metadata, match):
    with pytest.raises(ValueError, match=match):
        save_model(tmp_path / "m.npz", make_hsmm(), metadata=metadata)
    assert os.listdir(tmp_path) == []


def test_save_refuses_models_that_would_not_load(tmp_path):
    s = make_systems()
    unstable = LinearSystems(A=s.A + 2.0 * np.eye(D), b=s.b, A_init=s.A, b_init=s.b, eps=1e-3, solver="x")
    with pytest.raises(ValueError, match="stability margin"):
        save_model(tmp_path / "m.npz", make_hsmm(), unstable)
    wrong_k = LinearSystems(A=s.A[:2], b=s.b[:2], A_init=s.A[:2], b_init=s.b[:2], eps=1e-3, solver="x")
    with pytest.raises(ValueError, match=r"systems_A has shape \(2, 2, 2\), expected \(3, 2, 2\)"):
        save_model(tmp_path / "m.npz", make_hsmm(), wrong_k)
    with pytest.raises(ValueError, match="not fitted"):
        save_model(tmp_path / "m.npz", GaussianHSMM(3))
    assert os.listdir(tmp_path) == []


def test_failed_save_keeps_the_previous_file(tmp_path, monkeypatch):
    path = save_model(tmp_path / "model.npz", make_hsmm(), make_systems(), {"run": 1})
    before = path.read_bytes()
    with pytest.raises(ValueError):                      # refused before writing
        save_model(path, make_hsmm(), metadata={"x": object()})

    def broken_savez(f, **entries):
        f.write(b"PK\x03\x04 half an archive")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", broken_savez)       # fails in the middle of writing
    with pytest.raises(OSError, match="disk full"):
        save_model(path, make_hsmm(), metadata={"run": 2})
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["model.npz"]
    assert load_model(path)[2] == {"run": 1}
    save_model(path, make_hsmm(), metadata={"run": 3})   # a successful save replaces it
    assert load_model(path)[2] == {"run": 3}
    assert os.listdir(tmp_path) == ["model.npz"]


# -- refused files -------------------------------------------------------------------------------


def _bad_metadata():
    return np.array('{"dt": 0.02,')


def _unstable_A():
    A = make_systems().A.copy()
    A[1] = -0.5e-3 * np.eye(D)                           # contracts, but not by eps = 1e-3
    return A


def _not_pd():
    c = make_hsmm().covars_.copy()
    c[2] = np.array([[1.0, 2.0], [2.0, 1.0]])            # symmetric, indefinite
    return c


def _with(name, index, value):
    arr = getattr(make_hsmm(), name + "_").copy()
    arr[index] = value
    return arr


CORRUPTIONS = {
    "missing keys": (dict(drop=("covars", "dmax")), r"missing entries: covars, dmax"),
    "missing system key": (dict(drop=("systems_b",)), r"missing entries: systems_b"),
    "unexpected key": (dict(systems_a=np.eye(2)), r"unexpected entries \['systems_a'\]"),
    "format tag": (dict(format=np.array("something-else")), r"format tag is 'something-else'"),
    "format not a string": (dict(format=np.array(3)), r"format must be a string"),
    "version": (dict(version=np.array(4)), r"unsupported format version 4"),
    "version not an int": (dict(version=np.array(1.0)), r"version must be an integer"),
    "means shape": (dict(means=np.zeros(3)), r"means must have shape \(K, D\)"),
    "covars shape": (dict(covars=np.ones((3, 3, 3))), r"covars has shape \(3, 3, 3\), expected \(3, 2, 2\)"),
    "inconsistent K": (dict(transmat=np.zeros((4, 4)), duration_vars=np.ones(2)),
                       r"K=3.*transmat has shape \(4, 4\), expected \(3, 3\); "
                       r"duration_vars has shape \(2,\), expected \(3,\)"),
    "systems D": (dict(systems_b=np.zeros((3, 5))), r"systems_b has shape \(3, 5\), expected \(3, 2\)"),
    "string array": (dict(means=np.array([["a", "b"]] * 3)), r"means has dtype <U1, expected real numbers"),
    "NaN": (dict(means=_with("means", (1, 0), np.nan)), r"means contains NaN or inf"),
    "inf": (dict(systems_b=np.full((3, 2), np.inf)), r"systems_b contains NaN or inf"),
    "not positive definite": (dict(covars=_not_pd()), r"positive definite"),
    "transmat rows": (dict(transmat=_with("transmat", (0, 1), 0.5)), r"transmat rows must sum to 1.*rows \[0\]"),
    "transmat diagonal": (dict(transmat=np.array([[0.0, 1.0, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 0.0]])),
                          r"zero diagonal"),
    "startprob sum": (dict(startprob=np.array([1.0, 1.0, 0.0])), r"startprob must be .* sum to 1"),
    "startprob negative": (dict(startprob=np.array([1.5, -0.5, 0.0])), r"startprob must be .*non-negative"),
    "duration var zero": (dict(duration_vars=_with("duration_vars", 1, 0.0)), r"duration_vars must be .*positive"),
    "duration mean negative": (dict(duration_means=_with("duration_means", 0, -1.0)), r"duration_means"),
    "dmax zero": (dict(dmax=np.array(0)), r"dmax must be an integer >= 1"),
    "dmax float": (dict(dmax=np.array(45.0)), r"dmax must be an integer"),
    "unstable": (dict(systems_A=_unstable_A()), r"stability margin.*system 1: -0\.0005"),
    "eps": (dict(systems_eps=np.array(-1.0)), r"systems_eps: eps must be a finite positive margin"),
    "metadata JSON": (dict(metadata=_bad_metadata()), r"malformed metadata JSON"),
    "metadata NaN": (dict(metadata=np.array('{"dt": NaN}')), r"malformed metadata JSON \(NaN is not valid JSON\)"),
    "metadata not object": (dict(metadata=np.array("[1, 2]")), r"malformed metadata JSON: expected an object"),
    "hyperparameters JSON": (dict(hyperparameters=np.array("{")), r"malformed hyperparameters JSON"),
    "hyperparameter value": (dict(hyperparameters=np.array(
        '{"dmax": null, "left_to_right": true, "reg": -1, "reg_scale": null, "min_duration_var": 0.5, "right_censored": false, '
        '"n_iter": 10, "tol": 0.001, "params": "stmcd", "init_params": "stmcd"}')), r"reg must be a finite number"),
    "arming not 0 or 1": (dict(systems_capture_arming=np.array(2)),
                          r"systems_capture_arming must be 0 or 1"),
    "arming not an int": (dict(systems_capture_arming=np.array(1.0)),
                          r"systems_capture_arming must be an integer"),
    "arming without capture": (dict(systems_capture_arming=np.array(1)),
                               r"systems_capture_arming needs systems_capture"),
    "hyperparameter missing": (dict(hyperparameters=np.array('{"dmax": null}')), r"hyperparameters: missing left_to_right, reg"),
}


@pytest.mark.parametrize("case", list(CORRUPTIONS))
def test_corrupt_files_are_refused(good_file, case):
    changes, match = CORRUPTIONS[case]
    expect_refused(rewrite(good_file, **changes), match)


def test_object_array_is_refused_without_unpickling(good_file, tmp_path):
    unpickled = []
    marker = _Marker(unpickled)
    # np.savez pickles object arrays; loading them would call _Marker's reducer
    bad = rewrite(good_file, means=np.array([marker, 1], dtype=object))
    err = expect_refused(bad, r"entry 'means' holds an object array \(pickled data\), which is never loaded")
    assert isinstance(err, ValueError)
    assert unpickled == []
    # an extra, unknown object entry is refused too, and never loaded
    expect_refused(rewrite(good_file, payload=np.array([marker], dtype=object)), r"unexpected entries \['payload'\]")
    assert unpickled == []


class _Marker:
    def __init__(self, log):
        self.log = log

    def __reduce__(self):
        return (_record_unpickling, (self.log,))


def _record_unpickling(log):   # pragma: no cover - must never run
    log.append("unpickled")
    return None


def test_text_file_renamed_npz_is_refused(tmp_path):
    path = tmp_path / "notes.npz"
    path.write_text("this is not a model\n")
    expect_refused(path, re.escape("not an npz (zip) file"))


@pytest.mark.parametrize("content", [
    b"\x80\x04K\x01.",                                   # a raw pickle stream
    b"",                                                 # empty
])
def test_other_non_zip_files_are_refused(tmp_path, content):
    path = tmp_path / "model.npz"
    path.write_bytes(content)
    expect_refused(path, re.escape("not an npz (zip) file"))


def test_npy_file_renamed_npz_is_refused(tmp_path):
    path = tmp_path / "array.npz"
    with open(path, "wb") as f:
        np.save(f, np.zeros(3))
    expect_refused(path, re.escape("not an npz (zip) file"))


def test_truncated_file_is_refused(good_file):
    data = good_file.read_bytes()
    good_file.write_bytes(data[: len(data) // 2])
    expect_refused(good_file, re.escape("not an npz (zip) file"))


def test_zip_with_raw_member_is_refused(tmp_path):
    path = tmp_path / "model.npz"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("format.npy", b"hsmm_drake-model")
    expect_refused(path, r"entry 'format' (cannot be read|is not a \.npy array)")


def test_missing_path_and_folder_are_refused(tmp_path):
    expect_refused(tmp_path / "nothing.npz", "no such file")
    expect_refused(tmp_path, "not a file")


def test_module_never_uses_pickle():
    source = open(model_io.__file__).read()
    assert "import pickle" not in source and "allow_pickle=True" not in source
    assert source.count("allow_pickle=False") >= 1
