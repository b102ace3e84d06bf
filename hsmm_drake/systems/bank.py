"""LinearSystemBank: the blended velocity field of eq. (1) as a Drake system."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem


class LinearSystemBank(LeafSystem):
    """velocity_command = sum_i h_i (A_i x + b_i).

    Input ports ``position`` (D) and ``weights`` (K); output port ``velocity_command`` (D), with
    direct feedthrough from both inputs.
    """

    def __init__(self, A, b):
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
        self._A_rows = A.reshape(k * d, d)          # one product gives every A_i x
        self._position = self.DeclareVectorInputPort("position", d)
        self._weights = self.DeclareVectorInputPort("weights", k)
        self.DeclareVectorOutputPort(
            "velocity_command", d, self._calc_velocity,
            prerequisites_of_calc={self.input_port_ticket(self._position.get_index()),
                                   self.input_port_ticket(self._weights.get_index())})

    @classmethod
    def from_systems(cls, systems) -> "LinearSystemBank":
        """From a hsmm_drake.learning.stable_ds.LinearSystems."""
        return cls(systems.A, systems.b)

    def _calc_velocity(self, context, output: BasicVector):
        x = self._position.Eval(context)
        h = self._weights.Eval(context)
        output.SetFromVector(h @ ((self._A_rows @ x).reshape(self.b.shape) + self.b))
