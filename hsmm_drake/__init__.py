"""hsmm_drake: movements as blends of stable linear systems weighted by HSMM-family filters.

Implements Calinon, Pistillo and Caldwell, "Encoding the time and space constraints of a task in
explicit-duration Hidden Markov Model" (IROS 2011) on top of Drake.
"""

__version__ = "0.1.0"

from .skill import Skill  # noqa: E402  (the library's entry point)
from .mechanism import WeightingChoice  # noqa: E402

__all__ = ["Skill", "WeightingChoice", "__version__"]
