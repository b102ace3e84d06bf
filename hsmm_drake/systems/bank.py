"""LinearSystemBank: the blended velocity field of eq. (1) as a Drake system."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from ..learning.stable_ds import LinearSystems


class LinearSystemBank(LeafSystem):
    """velocity_command = sum_i h_i (A_i x + b_i).

    With a ``capture_radius`` the weights hand over to the last system near ``goal``
    (:meth:`~hsmm_drake.learning.stable_ds.LinearSystems.blend_weights`); the field is evaluated
    by :meth:`~hsmm_drake.learning.stable_ds.LinearSystems.velocity_one`, as a numpy rollout does.

    Input ports ``position`` (D) and ``weights`` (K); output port ``velocity_command`` (D), with
    direct feedthrough from both inputs.
    """

    def __init__(self, A, b, goal=None, capture_radius: float = 0.0):
        super().__init__()
        A, b = np.asarray(A, dtype=float), np.asarray(b, dtype=float)
        if A.ndim != 3 or A.shape[1] != A.shape[2]:
            raise ValueError(f"A must have shape (K, D, D), got {A.shape}")
        if b.shape != A.shape[:2]:
            raise ValueError(f"b must have shape {A.shape[:2]} to match A {A.shape}, got {b.shape}")
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
            raise ValueError("A and b must be finite")
        self.A, self.b = A, b
        k, d = b.shape
        if capture_radius:
            goal = np.asarray(goal, dtype=float)
            if goal.shape != (d,) or not np.all(np.isfinite(goal)):
                raise ValueError(f"a capture radius needs a finite goal of shape ({d},), got {goal!r}")
            if not (np.isfinite(capture_radius) and capture_radius > 0):
                raise ValueError(f"capture_radius must be a finite number >= 0, got {capture_radius!r}")
        self._field = LinearSystems(A=A, b=b, A_init=A, b_init=b, eps=0.0, solver="", goal=goal,
                                    capture_radius=float(capture_radius)).velocity_one
        self._position = self.DeclareVectorInputPort("position", d)
        self._weights = self.DeclareVectorInputPort("weights", k)
        self.DeclareVectorOutputPort(
            "velocity_command", d, self._calc_velocity,
            prerequisites_of_calc={self.input_port_ticket(self._position.get_index()),
                                   self.input_port_ticket(self._weights.get_index())})

    @classmethod
    def from_systems(cls, systems) -> "LinearSystemBank":
        """From a hsmm_drake.learning.stable_ds.LinearSystems (with its goal capture)."""
        return cls(systems.A, systems.b, systems.goal, systems.capture_radius)

    def _calc_velocity(self, context, output: BasicVector):
        output.SetFromVector(self._field(self._position.Eval(context), self._weights.Eval(context)))
