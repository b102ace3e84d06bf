"""Bad and extreme inputs against the public API, and how each must be answered.

Each probe is (entry point, label, call, names): ``call()`` must raise ValueError or TypeError (or
their subclasses ModelFileError, NotFittedError) whose message contains one of ``names`` (the
parameter or the port at fault). A probe with ``names=None`` must succeed with finite results.
``classify`` runs one and says "clear", "unclear" (another exception, or a message that does not
name the problem), "silent" (no error where one is due) or "ok".
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from hsmm_drake.learning import GaussianHMM, GaussianHSMM, GaussianMixture
from hsmm_drake.learning.stable_ds import fit_stable_linear_systems
from hsmm_drake.skill import Skill
from hsmm_drake.weighting import make_weighting

BAD_NUMBERS = {"nan": math.nan, "inf": math.inf, "-1": -1.0, "0": 0.0, "str": "1e-3", "bool": True,
               "None": None, "list": [1.0]}


def _demos(seed=0, n=3, T=60):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, T)[:, None]
    return [np.hstack([t, np.sin(3 * t)]) * 10 + 0.1 * rng.normal(size=(T, 2)) for _ in range(n)]


def _fitted_as(cls):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return cls(3).fit(_demos())


def _fitted():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return GaussianHSMM(3).fit(_demos())


def probes():
    """The list of (entry point, label, call, names)."""
    demos = _demos()
    hsmm = _fitted()
    out = []
    # estimators: hyperparameters of the wrong type or range
    for cls, params in ((GaussianHSMM, ("reg", "reg_scale", "tol", "min_duration_var", "n_iter", "dmax", "n_states")),
                        (GaussianHMM, ("reg", "tol", "n_iter", "n_states")),
                        (GaussianMixture, ("reg", "tol", "n_iter", "n_states"))):
        for param in params:
            for label, value in BAD_NUMBERS.items():
                if param == "reg_scale" and value is None:
                    continue                            # None is the relative floor: a valid choice
                if param == "dmax" and value is None:
                    continue
                if param in ("reg", "tol") and label == "0":
                    continue                            # reg = 0 and tol = 0 are allowed
                kwargs = {"n_states": 3, param: value}
                out.append((f"{cls.__name__}.fit", f"{param}={label}",
                            lambda cls=cls, kwargs=kwargs: cls(**kwargs).fit(demos), [param]))
    for cls in (GaussianHSMM, GaussianHMM, GaussianMixture):
        model = cls(3)
        out.append((f"{cls.__name__}.predict_proba", "before fit", lambda m=model: m.predict_proba(demos[0]),
                    ["not fitted"]))
        out.append((f"{cls.__name__}.score", "before fit", lambda m=model: m.score(demos), ["not fitted"]))
        for label, X in (("empty (0, 2)", np.zeros((0, 2))), ("NaN", np.full((5, 2), np.nan)),
                         ("1-D", np.zeros(5)), ("fewer samples than states", np.zeros((2, 2)))):
            out.append((f"{cls.__name__}.fit", f"demos {label}", lambda cls=cls, X=X: cls(3).fit([X]),
                        ["demonstration"]))
        fitted = _fitted_as(cls)
        out.append((f"{cls.__name__}.predict_proba", "wrong D", lambda m=fitted: m.predict_proba(np.zeros((5, 3))),
                    ["dimension"]))
    for label, n in (("-1", -1), ("2.5", 2.5), ("'10'", "10"), ("0", 0)):
        out.append(("GaussianHSMM.sample", f"n_samples={label}", lambda n=n: hsmm.sample(n), ["n_samples"]))
    base = dict(startprob=hsmm.startprob_, transmat=hsmm.transmat_, means=hsmm.means_, covars=hsmm.covars_,
                duration_means=hsmm.duration_means_, duration_vars=hsmm.duration_vars_, dmax=40)
    for field, value, names in (("duration_vars", np.full(3, 1e-320), ["duration_vars"]),
                                ("duration_means", np.full(3, 1e200), ["duration_means"]),
                                ("means", np.full((3, 2), 1e200), ["means"]),
                                ("dmax", 10**8, ["dmax"]), ("dmax", 0, ["dmax"]), ("dmax", 2.5, ["dmax"]),
                                ("startprob", [0.5, 0.5, 0.5], ["startprob"]),
                                ("transmat", np.eye(3), ["transmat"]),
                                ("covars", -np.ones((3, 2, 2)), ["covar"])):
        kwargs = dict(base, **{field: value})
        out.append(("GaussianHSMM.from_params", f"{field} bad", lambda kwargs=kwargs: GaussianHSMM.from_params(**kwargs),
                    names))
    # weightings
    for name, opts, names in (("time", {"n_steps": 0}, ["n_steps"]), ("time", {"n_steps": "200"}, ["n_steps"]),
                              ("time", {"sigma": -1.0}, ["sigma"]), ("time", {"sigma": "x"}, ["sigma"]),
                              ("hsmm", {"dmax": 0}, ["dmax"]), ("hsmm", {"dmax": 2.5}, ["dmax"]),
                              ("hsmm", {"duration_scale": "2"}, ["duration_scale"]),
                              ("hsmm", {"duration_scale": math.nan}, ["duration_scale"]),
                              ("hsmm", {"form": "ends"}, ["form"]), ("hsmm", {"form": 3}, ["form"]),
                              ("generalized", {"w1": True, "w2": 1.0}, ["w1"]),
                              ("generalized", {"w1": "1", "w2": 1.0}, ["w1"]),
                              ("generalized", {"w1": 1.5, "w2": 1.0}, ["w1"]),
                              ("timespace", {"time": 1.5}, ["time"]), ("timespace", {"time": "0.5"}, ["time"]),
                              ("timespace", {"time": [0.5, 0.5]}, ["time"]), ("timespace", {"time": True}, ["time"]),
                              ("hsmm", {"colour": "red"}, ["colour"]), ("dmp", {}, ["dmp"]), (3, {}, ["mechanism"])):
        out.append(("make_weighting", f"{name} {opts}", lambda name=name, opts=opts: make_weighting(name, hsmm, **opts),
                    names))
    ergodic = GaussianHSMM.from_params(np.full(3, 1 / 3), (np.ones((3, 3)) - np.eye(3)) / 2, hsmm.means_, hsmm.covars_,
                                       hsmm.duration_means_, hsmm.duration_vars_, dmax=40)
    out.append(("make_weighting", "time on an ergodic HSMM", lambda: make_weighting("time", ergodic), ["n_steps"]))
    out.append(("make_weighting", "unfitted model", lambda: make_weighting("gmm", GaussianHSMM(3)), ["not fitted"]))
    for name in ("gmm", "hmm", "hsmm", "thsmm", "time", "generalized", "timespace"):
        opts = {"generalized": {"w1": 0.5, "w2": 0.5}, "timespace": {"time": 0.5}}.get(name, {})
        w = make_weighting(name, hsmm, **opts)
        out.append((f"{name}.step", "NaN position", lambda w=w: w.step([np.nan, 0.0]), ["position"]))
        out.append((f"{name}.step", "wrong shape", lambda w=w: w.step([0.0, 0.0, 0.0]), ["position"]))
        out.append((f"{name}.step", "x = 1e160 (finite weights)", lambda w=w: _finite(w.step([1e160, -1e160])), None))
    # stable fit
    X, H = demos[0], hsmm.predict_proba(demos[0])
    V = np.gradient(X, axis=0)
    for param, value in (("eps", "1e-3"), ("eps", -1.0), ("eps", math.nan), ("eps", True), ("step", "0.02"),
                         ("step", -0.1), ("capture_radius", "1"), ("capture_radius", -1.0),
                         ("target", [np.nan, 0.0]), ("lyapunov", -np.eye(2)), ("formulation", "joint"),
                         ("solver", "csdp")):
        kwargs = {param: value}
        if param in ("lyapunov",):
            kwargs["target"] = np.zeros(2)
        if param == "capture_radius":
            kwargs["target"] = [None, None, np.zeros(2)]
        out.append(("fit_stable_linear_systems", f"{param}={value!r}",
                    lambda kwargs=kwargs: fit_stable_linear_systems(X, V, H, **kwargs), [param]))
    # skills
    for param, value in (("dt", "0.02"), ("dt", 0.0), ("dt", math.nan), ("n_states", "six"), ("n_states", 0),
                         ("stability", "safe"), ("attractors", "mid"), ("form", "x")):
        kwargs = {"dt": 0.02, param: value}
        names = ["n_states"] if param == "n_states" else [param if param != "form" else "form"]
        out.append(("Skill.fit", f"{param}={value!r}", lambda kwargs=kwargs: Skill.fit(demos, **kwargs), names))
    out += robot_probes()
    return out


def robot_probes():
    """The station, the controller, the perturbations and the Drake systems' constructors."""
    from hsmm_drake.scenes.station import WamScenario, make_wam_station
    from hsmm_drake.systems.bank import LinearSystemBank
    from hsmm_drake.systems.controller import CompliantControllerConfig
    from hsmm_drake.systems.perturbation import PerturbationConfig
    from hsmm_drake.systems.point_plant import KinematicPointPlant

    out = []
    for label, kwargs, names in (
            ("initial_positions NaN", dict(initial_positions=[0, 0.6, 0, 1.6, 0, 0.9, math.nan]), ["initial_positions"]),
            ("initial_positions 10 rad on joint 7", dict(initial_positions=[0, 0.6, 0, 1.6, 0, 0.9, 10.0]),
             ["initial_positions"]),
            ("initial_positions of 6 values", dict(initial_positions=[0.0] * 6), ["initial_positions"]),
            ("control_period 0", dict(control_period=0.0), ["control_period"]),
            ("control_period '0.002'", dict(control_period="0.002"), ["control_period"]),
            ("hold damping inf", dict(perturbations=[PerturbationConfig(damping=math.inf)]), ["damping"]),
            ("hold stiffness inf", dict(perturbations=[PerturbationConfig(stiffness=math.inf)]), ["stiffness"]),
            ("push magnitude NaN", dict(perturbations=[PerturbationConfig(kind="push", magnitude=math.nan)]),
             ["magnitude"]),
            ("perturbation kind 'shove'", dict(perturbations=[PerturbationConfig(kind="shove")]), ["kind"])):
        out.append(("make_wam_station", label, lambda kwargs=kwargs: make_wam_station(WamScenario(**kwargs)), names))
    for field, value in (("virtual_mass", math.nan), ("max_force", math.nan), ("max_acceleration", math.nan),
                         ("velocity_gain", math.inf), ("orientation_stiffness", math.nan), ("posture_damping", -1.0),
                         ("joint_damping", [math.nan] * 7), ("joint_damping", [0.1] * 3), ("speed_governor", [0.9, 0.5]),
                         ("virtual_mass", "3"), ("compensate_gravity", "yes")):
        config = CompliantControllerConfig(**{field: value})
        out.append(("make_wam_station", f"controller {field}={value!r}",
                    lambda config=config: make_wam_station(WamScenario(controller=config)), [field]))
    A, b = -np.eye(2)[None], np.zeros((1, 2))
    for label, call, names in (
            ("bank K = 0", lambda: LinearSystemBank(np.zeros((0, 2, 2)), np.zeros((0, 2))), ["K"]),
            ("bank A NaN", lambda: LinearSystemBank(np.full((1, 2, 2), np.nan), b), ["A"]),
            ("bank b of the wrong shape", lambda: LinearSystemBank(A, np.zeros((2, 2))), ["b"]),
            ("bank capture without goal", lambda: LinearSystemBank(A, b, None, 1.0), ["goal"]),
            ("point plant dt '0.1'", lambda: KinematicPointPlant([0.0], "0.1"), ["dt"]),
            ("point plant x0 NaN", lambda: KinematicPointPlant([math.nan], 0.1), ["x0"]),
            ("point plant hold (5, 2)", lambda: KinematicPointPlant([0.0], 0.1, [(5, 2)]), ["hold"])):
        out.append(("Drake systems", label, call, names))
    # a string is iterable: it must not reach numpy's "could not convert string to float: 'a'"
    constant = [np.ones((20, 2)), np.ones((25, 2))]
    for name, fit in (("GaussianMixture", lambda d, **kw: GaussianMixture(2, **kw).fit(d)),
                      ("GaussianHMM", lambda d, **kw: GaussianHMM(2, **kw).fit(d)),
                      ("GaussianHSMM", lambda d, **kw: GaussianHSMM(2, **kw).fit(d)),
                      ("Skill", lambda d, **kw: Skill.fit(d, 0.01, 2, hsmm_options=kw or None))):
        for label, value in (("'abc'", "abc"), ("['abc']", ["abc"]), ("[['a', 'b']]", [np.array([["a", "b"]])])):
            out.append((f"{name}.fit", f"demos {label}", lambda fit=fit, value=value: fit(value),
                        ["of numbers"]))
        # all-identical points with no floor: the covariance is zero, and the error must say to regularize
        out.append((f"{name}.fit", "reg=0 on identical points", lambda fit=fit: fit(constant, reg=0.0),
                    ["add regularization"]))
    from hsmm_drake.scenes.station import load_wam_scenario
    for label, text, names in (("unclosed flow sequence", "initial_positions: [0, 1", ["not valid YAML"]),
                               ("unclosed mapping", "controller: {", ["not valid YAML"]),
                               ("bad indentation", "- a\n b: c", ["not valid YAML"]),
                               ("a list at the root", "[1, 2]", ["mapping"]),
                               ("an unknown field", "colour: red", ["colour"]),
                               ("a number for a struct", "plant_config: 3", ["wrong kind"])):
        out.append(("load_wam_scenario", f"YAML {label}", lambda text=text: load_wam_scenario(data=text), names))
    return out


def _finite(h):
    if not (np.all(np.isfinite(h)) and abs(np.sum(h) - 1.0) < 1e-9):
        raise AssertionError(f"weights not a finite distribution: {h}")
    return h


def classify(call, names) -> tuple[str, str]:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            call()
    except (ValueError, TypeError) as err:
        if names is None:
            return "unclear", f"{type(err).__name__}: {err}"
        message = str(err)
        if any(n.lower() in message.lower() for n in names):
            return "clear", f"{type(err).__name__}: {message}"
        return "unclear", f"{type(err).__name__}: {message}"
    except Exception as err:            # noqa: BLE001 - what else escapes is the finding
        return "unclear", f"{type(err).__name__}: {err}"
    return ("ok", "") if names is None else ("silent", "no error")
