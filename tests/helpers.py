"""Random models and data for the tests."""

import numpy as np
from pydrake.systems.framework import LeafSystem

from hsmm_drake.learning import GaussianHSMM
from hsmm_drake.learning.gaussian import GaussianSet


def random_model(rng, K, D, dmax, terminal=True, positive_pmf=True):
    """Random Gaussians, start probabilities, a zero-diagonal transmat and duration pmf."""
    means = rng.normal(scale=2.0, size=(K, D))
    L = rng.normal(scale=0.4, size=(K, D, D))
    covars = L @ np.swapaxes(L, 1, 2) + 0.5 * np.eye(D)
    pi = rng.dirichlet(np.ones(K))
    A = rng.random((K, K)) + 0.05
    np.fill_diagonal(A, 0.0)
    A /= A.sum(axis=1, keepdims=True)
    if terminal:
        A[-1] = 0.0
    if positive_pmf:
        pmf = rng.dirichlet(np.ones(dmax), size=K)
    else:
        mu = rng.uniform(1, dmax, size=K)
        sd = rng.uniform(0.5, 0.3 * dmax + 1, size=K)
        pmf = np.exp(-0.5 * ((np.arange(1, dmax + 1)[None] - mu[:, None]) / sd[:, None]) ** 2)
        pmf[pmf < 1e-30] = 0.0
        pmf /= pmf.sum(axis=1, keepdims=True)
    return GaussianSet(means, covars), pi, A, pmf


def sample_points(rng, gaussians, T):
    states = rng.integers(0, gaussians.n_states, size=T)
    return gaussians.means[states] + 0.7 * rng.normal(size=(T, gaussians.n_dims))


def left_right_hsmm(K=3, D=2, seed=0, dmax=60):
    rng = np.random.default_rng(seed)
    A = np.zeros((K, K))
    for i in range(K - 1):
        A[i, i + 1] = 1.0
    means = np.column_stack([np.arange(K, dtype=float), (np.arange(K) % 2).astype(float)])[:, :D]
    return GaussianHSMM.from_params(np.eye(K)[0], A, means, np.array([0.2 * np.eye(D)] * K),
                                    rng.uniform(12, 25, size=K), rng.uniform(4, 10, size=K), dmax=dmax)


class PointAttractor(LeafSystem):
    """xdot = -k (x - x*): a stable linear velocity field standing in for the bank."""

    def __init__(self, target, gain=1.0):
        super().__init__()
        self._target, self._gain = np.asarray(target, float), gain
        self._position = self.DeclareVectorInputPort("position", 3)
        self.DeclareVectorOutputPort(
            "velocity_command", 3, self._calc_velocity,
            prerequisites_of_calc={self.input_port_ticket(self._position.get_index())})

    def _calc_velocity(self, context, output):
        output.SetFromVector(-self._gain * (self._position.Eval(context) - self._target))
