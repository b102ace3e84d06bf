"""The velocity reference that lets a second-order skill drive a velocity-controlled robot.

A second-order skill outputs an acceleration ``a = sum_i h_i (A_i z + b_i)`` of the state
z = (x, v). The WAM's compliant controller tracks a velocity command u and takes its desired
acceleration from the numerical derivative of u (:mod:`hsmm_drake.systems.controller`). This
system integrates the skill's acceleration into that command, ``u_{n+1} = u_n + h a_n`` every
control period h, starting at rest, so the controller's derivative of u is the skill's
acceleration, one period late.

The skill reads the measured position and this reference as its velocity, not the measured
velocity: fed back through the controller's derivative, the measured velocity would close an
acceleration loop on the arm's own dynamics. While a person holds the arm the measured position
stays put and the reference settles where the skill's systems balance at that position (their
velocity block damps it), as a first-order skill's command would; it does not wind up.

Input ``acceleration`` (D); output ``velocity_command`` (D), the state (no feedthrough).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from .. import _validate


class VelocityReference(LeafSystem):
    """u_{n+1} = u_n + h * acceleration, from u = 0 (or ``u0``), every ``period`` h seconds."""

    def __init__(self, n_dims: int, period: float, u0=None):
        super().__init__()
        n_dims = _validate.integer("n_dims", n_dims)
        if n_dims < 1:
            raise ValueError(f"n_dims must be >= 1, got {n_dims}")
        self.period = _validate.real("period", period, low=0.0, low_open=True)
        u0 = np.zeros(n_dims) if u0 is None else _validate.array("u0", u0, ndim=1)
        if u0.shape != (n_dims,):
            raise ValueError(f"u0 must have shape ({n_dims},), got {u0.shape}")
        self._acceleration = self.DeclareVectorInputPort("acceleration", n_dims)
        self._u = self.DeclareDiscreteState(u0)
        self.DeclareStateOutputPort("velocity_command", self._u)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._integrate)

    def _integrate(self, context, discrete_state):
        a = self._acceleration.Eval(context)
        u = context.get_discrete_state(self._u).get_value()
        if not np.all(np.isfinite(a)):
            raise RuntimeError(f"VelocityReference: the acceleration input is not finite ({a})")
        discrete_state.get_mutable_vector(self._u).SetFromVector(u + self.period * a)
