"""Which weighting to reproduce with, said once: a mechanism name and its options.

:class:`WeightingChoice` is the one encoding of that choice for the experiments, the command
line and a user: ``WeightingChoice.parse("thsmm")``, ``parse("w1=0.3,w2=1")`` (the generalized
weighting of eq. (6)) or ``parse("hsmm:form=paper")``. The paper's corners of eq. (6),
(w1, w2) = (1, 0), (1, 1), (0, 1), are the GMM, HSMM and tHSMM weightings: a generalized choice
at a corner uses their dedicated (equal, faster) filters, and a corner name keeps its (w1, w2)
for labels. ``choice.make(skill)`` builds the weighting with the skill's Gaussians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .weighting import MECHANISMS

CORNERS = {(1.0, 0.0): "gmm", (1.0, 1.0): "hsmm", (0.0, 1.0): "thsmm"}
"""(w1, w2) of eq. (6) -> the mechanism it equals (the paper, Sec. II-D)."""

LABELS = {"time": "TIME", "gmm": "GMM", "hmm": "HMM", "thmm": "tHMM", "hsmm": "HSMM",
          "thsmm": "tHSMM", "generalized": "generalized", "timespace": "time-space knob"}
"""How the paper writes each mechanism."""

EQUATIONS = {"time": "eq. 2", "gmm": "eq. 3", "hmm": "eq. 4", "thmm": "Sec. II-B",
             "hsmm": "eq. 5", "thsmm": "Sec. II-C", "generalized": "eq. 6", "timespace": "the knob"}

_NUMERIC = {"w1", "w2", "sigma", "n_steps", "duration_scale", "dmax", "time"}


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{text!r} is not a finite number")
    return value


def _short(x: float) -> str:
    return f"{x:g}"


def _option_text(value) -> str:
    if isinstance(value, tuple):
        return "/".join(_short(float(x)) for x in value)
    return _short(value) if isinstance(value, float) else str(value)


@dataclass(frozen=True)
class WeightingChoice:
    """A weighting mechanism (a name of :data:`hsmm_drake.weighting.MECHANISMS`) and its options."""

    name: str
    options: tuple[tuple[str, object], ...] = ()

    def __post_init__(self):
        if self.name not in MECHANISMS:
            raise ValueError(f"unknown weighting {self.name!r}; valid: {', '.join(MECHANISMS)} "
                             "or w1=..,w2=..")
        opts = dict(self.options)
        if self.name == "timespace":
            if "time" not in opts:
                raise ValueError("the time-space knob needs time=lam (timespace:time=0.7, or one value per "
                                 "state separated by '/')")
            values = opts["time"] if isinstance(opts["time"], (tuple, list)) else (opts["time"],)
            if not all(0.0 <= float(v) <= 1.0 for v in values):
                raise ValueError(f"time must lie in [0, 1], got {opts['time']}")
            if isinstance(opts["time"], list):
                opts["time"] = tuple(opts["time"])
        if self.name == "generalized":
            for key in ("w1", "w2"):
                if key not in opts:
                    raise ValueError("the generalized weighting needs w1 and w2")
                if not 0.0 <= float(opts[key]) <= 1.0:
                    raise ValueError(f"{key} must lie in [0, 1], got {opts[key]}")
        object.__setattr__(self, "options", tuple(sorted(opts.items())))

    # -- construction ---------------------------------------------------------------------------
    @classmethod
    def generalized(cls, w1: float, w2: float, **options) -> "WeightingChoice":
        """Eq. (6) at (w1, w2); at a corner, the dedicated filter it equals."""
        w1, w2 = float(w1), float(w2)
        corner = CORNERS.get((w1, w2))
        if corner is None:
            return cls("generalized", tuple({"w1": w1, "w2": w2, **options}.items()))
        if corner == "gmm":
            options.pop("form", None)
        return cls(corner, tuple(options.items()))

    @classmethod
    def parse(cls, text: "str | WeightingChoice") -> "WeightingChoice":
        """``"thsmm"``, ``"hsmm:form=paper"``, ``"w1=0.3,w2=1"`` or ``"generalized:w1=0.3,w2=1"``."""
        if isinstance(text, WeightingChoice):
            return text
        if not isinstance(text, str) or not text.strip():
            raise ValueError(f"a weighting is a name or w1=..,w2=.., got {text!r}")
        text = text.strip()
        if ":" in text:
            name, _, rest = text.partition(":")
        elif "=" in text:
            name, rest = "generalized", text
        else:
            name, rest = text, ""
        options = {}
        for item in filter(None, (s.strip() for s in rest.split(","))):
            key, sep, value = item.partition("=")
            if not sep:
                raise ValueError(f"weighting option {item!r} is not key=value (in {text!r})")
            key = key.strip()
            if key == "time" and "/" in value:          # one value per state: time=0/0/0.5/1/1
                options[key] = tuple(_number(v) for v in value.split("/"))
            else:
                options[key] = _number(value) if key in _NUMERIC else value.strip()
        name = name.strip().lower()
        if name == "generalized" and {"w1", "w2"} <= set(options):
            return cls.generalized(options.pop("w1"), options.pop("w2"), **options)
        return cls(name, tuple(options.items()))

    # -- use ------------------------------------------------------------------------------------
    @property
    def weights_pair(self) -> tuple[float, float] | None:
        """(w1, w2) of eq. (6) when the choice is one of its points (corners included)."""
        opts = dict(self.options)
        if self.name == "generalized":
            return float(opts["w1"]), float(opts["w2"])
        for pair, name in CORNERS.items():
            if name == self.name:
                return pair
        return None

    @property
    def key(self) -> str:
        """A short identifier for file names and JSON keys (``thsmm``, ``generalized_w1=0.3_w2=1``)."""
        extra = [f"{k}={_option_text(v)}" for k, v in self.options]
        return "_".join([self.name] + extra)

    @property
    def label(self) -> str:
        """As the paper writes it, with (w1, w2) where the choice has them: ``tHSMM (w1=0, w2=1)``."""
        pair = self.weights_pair
        other = [f"{k}={_option_text(v)}" for k, v in self.options if k not in ("w1", "w2")]
        inside = ([f"w1={_short(pair[0])}", f"w2={_short(pair[1])}"] if pair else []) + other
        return LABELS[self.name] + (f" ({', '.join(inside)})" if inside else "")

    def make(self, skill, form: str | None = None):
        """The weighting for ``skill`` (a fresh filter; ``form``: the HSMM form unless the choice
        says one)."""
        options = dict(self.options)
        if form is not None and self.name in ("hsmm", "thsmm", "generalized"):
            options.setdefault("form", form)
        if isinstance(options.get("time"), tuple):
            options["time"] = list(options["time"])
        return skill.weighting(self.name, **options)

    def __str__(self) -> str:
        return self.key
