"""Learning from demonstrations: GMM, HMM and explicit-duration HSMM, and stable linear systems.

All estimators follow scikit-learn's conventions: the constructor stores hyperparameters, ``fit``
learns from a list of (N_m, D) demonstrations and returns ``self``, learned attributes end in ``_``,
``score`` returns the log-likelihood.

Sharing output Gaussians across mechanisms (as the paper does): fit one ``GaussianHSMM``; every
weighting reads its ``means_`` and ``covars_``; the HMM and tHMM weightings use ``hsmm.to_hmm()``
(same Gaussians, geometric durations with the same means). To learn another model's transitions
on the same Gaussians, build it with ``from_params`` and fit with ``params``/``init_params``
excluding 'm' and 'c'.

Regularization is scale-free: ``reg`` is relative to the data's own variance scale
(``reg * trace(Cov(data)) / D`` is added to every covariance, ``covariance_floor_``), so the same
data in metres or millimetres gives the same states; ``reg_scale=1.0`` makes ``reg`` absolute.
EM stops when the log-likelihood changes by less than ``tol`` per sample.

Model selection: every estimator has ``bic(demos)``, ``aic(demos)`` and ``n_parameters()``;
``select_n_states(demos, candidates)`` fits each candidate K and returns the one with the lowest
BIC (or AIC) and the table of all.
"""

from .gaussian import GaussianSet
from .gmm import GaussianMixture
from .hmm import GaussianHMM
from .hsmm import GaussianHSMM, default_dmax, gaussian_duration_pmf
from .model_selection import information_criteria, select_n_states

__all__ = ["GaussianSet", "GaussianMixture", "GaussianHMM", "GaussianHSMM", "default_dmax", "gaussian_duration_pmf",
           "information_criteria", "select_n_states"]
