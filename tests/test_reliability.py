"""Every bad input gets a clear error naming the problem (tests/probes.py), and fuzzed hyperparameters
either work, with finite results, or are refused with ValueError/TypeError."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hsmm_drake.learning import GaussianHSMM
from hsmm_drake.systems.controller import CompliantControllerConfig, check_controller_config
from hsmm_drake.systems.perturbation import PerturbationConfig, validate_perturbations
from hsmm_drake.weighting import make_weighting

from probes import _demos, _fitted, classify, probes

PROBES = probes()


@pytest.mark.parametrize(("entry", "label", "call", "names"), PROBES, ids=[f"{e}: {l}" for e, l, _, _ in PROBES])
def test_bad_input_gets_a_clear_error(entry, label, call, names):
    outcome, message = classify(call, names)
    assert outcome in ("clear", "ok"), f"{entry} with {label}: {outcome} ({message})"


ANY_VALUE = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-1000, 1000), st.booleans(),
                      st.text(max_size=4), st.none(), st.lists(st.floats(), max_size=3))


@settings(max_examples=40, deadline=None)
@given(param=st.sampled_from(["reg", "reg_scale", "tol", "min_duration_var", "n_iter", "dmax"]), value=ANY_VALUE)
def test_fuzzed_hsmm_hyperparameters(param, value):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = GaussianHSMM(3, **{param: value, **({"n_iter": 5} if param != "n_iter" else {})}).fit(_demos())
    except (ValueError, TypeError):
        return
    assert np.all(np.isfinite(model.means_)) and np.all(np.isfinite(model.predict_proba(_demos()[0])))


HSMM = _fitted()


@settings(max_examples=80, deadline=None)
@given(name=st.sampled_from(["time", "hsmm", "generalized", "timespace"]),
       option=st.sampled_from(["n_steps", "sigma", "dmax", "duration_scale", "w1", "time"]), value=ANY_VALUE)
def test_fuzzed_weighting_options(name, option, value):
    opts = {"generalized": {"w1": 0.5, "w2": 0.5}, "timespace": {"time": 0.5}}.get(name, {})
    opts[option] = value
    try:
        w = make_weighting(name, HSMM, **opts)
    except (ValueError, TypeError):
        return
    H = w.run(np.vstack([HSMM.means_, [[1e160, 1e160]]]))
    assert np.all(np.isfinite(H)) and np.allclose(H.sum(axis=1), 1.0)


@settings(max_examples=80, deadline=None)
@given(field=st.sampled_from(["virtual_mass", "velocity_gain", "max_acceleration", "max_force", "orientation_stiffness",
                              "posture_damping", "acceleration_filter_time", "joint_damping", "speed_governor"]),
       value=ANY_VALUE)
def test_fuzzed_controller_gains_are_finite_or_refused(field, value):
    config = CompliantControllerConfig(**{field: value})
    try:
        check_controller_config(config, 7)
    except (ValueError, TypeError):
        return
    for name in ("virtual_mass", "velocity_gain", "max_acceleration", "max_force"):
        assert math.isfinite(getattr(config, name)) and getattr(config, name) >= 0


@settings(max_examples=80, deadline=None)
@given(field=st.sampled_from(["start", "duration", "stiffness", "damping", "magnitude"]), value=ANY_VALUE,
       kind=st.sampled_from(["hold", "push"]))
def test_fuzzed_perturbations_are_finite_or_refused(field, value, kind):
    p = PerturbationConfig(kind=kind, **{"magnitude": 10.0, field: value})
    try:
        validate_perturbations([p])
    except (ValueError, TypeError):
        return
    for name in ("start", "duration", "stiffness", "damping", "magnitude"):
        assert math.isfinite(float(getattr(p, name)))
