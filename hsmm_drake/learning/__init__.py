"""Learning from demonstrations: GMM, HMM and explicit-duration HSMM, and stable linear systems.

All estimators follow scikit-learn's conventions: the constructor stores hyperparameters, ``fit``
learns from a list of (N_m, D) demonstrations and returns ``self``, learned attributes end in ``_``,
``score`` returns the log-likelihood.

Sharing output Gaussians across mechanisms (as the paper does): fit one ``GaussianHSMM``; every
weighting reads its ``means_`` and ``covars_``; the HMM and tHMM weightings use ``hsmm.to_hmm()``
(same Gaussians, geometric durations with the same means). To learn another model's transitions
on the same Gaussians, build it with ``from_params`` and fit with ``params``/``init_params``
excluding 'm' and 'c'.
"""

from .gaussian import GaussianSet
from .gmm import GaussianMixture
from .hmm import GaussianHMM
from .hsmm import GaussianHSMM, default_dmax, gaussian_duration_pmf

__all__ = ["GaussianSet", "GaussianMixture", "GaussianHMM", "GaussianHSMM", "default_dmax", "gaussian_duration_pmf"]
