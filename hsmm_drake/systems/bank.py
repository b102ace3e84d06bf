"""LinearSystemBank: the blended velocity field of eq. (1) as a Drake system."""

from __future__ import annotations

from pydrake.systems.framework import BasicVector, LeafSystem

from .. import _validate
from ..learning.stable_ds import LinearSystems


class LinearSystemBank(LeafSystem):
    """velocity_command = sum_i h_i (A_i x + b_i).

    With a ``capture_radius`` the weights hand over to the last system near ``goal`` (distances in
    ``capture_metric``, the identity by default)
    (:meth:`~hsmm_drake.learning.stable_ds.LinearSystems.blend_weights`); the field is evaluated
    by :meth:`~hsmm_drake.learning.stable_ds.LinearSystems.velocity_into`, as a numpy rollout does.

    Input ports ``position`` (D) and ``weights`` (K); output port ``velocity_command`` (D), with
    direct feedthrough from both inputs.
    """

    def __init__(self, A, b, goal=None, capture_radius: float = 0.0, capture_metric=None):
        super().__init__()
        A = _validate.array("A", A, ndim=3)
        b = _validate.array("b", b, ndim=2)
        if A.shape[0] < 1 or A.shape[1] < 1 or A.shape[1] != A.shape[2]:
            raise ValueError(f"A must have shape (K, D, D) with K, D >= 1, got {A.shape}")
        if b.shape != A.shape[:2]:
            raise ValueError(f"b must have shape {A.shape[:2]} to match A {A.shape}, got {b.shape}")
        self.A, self.b = A, b
        k, d = b.shape
        capture_radius = _validate.real("capture_radius", capture_radius, low=0.0)
        if capture_radius:
            goal = _validate.array("goal", goal, shape=(d,))
        if capture_metric is not None:
            capture_metric = _validate.array("capture_metric", capture_metric, shape=(d, d))
        systems = LinearSystems(A=A, b=b, A_init=A, b_init=b, eps=0.0, solver="", goal=goal,
                                capture_radius=float(capture_radius), metric=capture_metric)
        self._field = systems.velocity_into_function()
        self._position = self.DeclareVectorInputPort("position", d)
        self._weights = self.DeclareVectorInputPort("weights", k)
        self.DeclareVectorOutputPort(
            "velocity_command", d, self._calc_velocity,
            prerequisites_of_calc={self.input_port_ticket(self._position.get_index()),
                                   self.input_port_ticket(self._weights.get_index())})

    @classmethod
    def from_systems(cls, systems) -> "LinearSystemBank":
        """From a hsmm_drake.learning.stable_ds.LinearSystems (with its goal capture, measured in
        the systems' metric)."""
        return cls(systems.A, systems.b, systems.goal, systems.capture_radius, systems.contraction_metric)

    def _calc_velocity(self, context, output: BasicVector):
        x, h = self._position.Eval(context), self._weights.Eval(context)
        if not self._field(x, h, output.get_mutable_value()):   # written in place
            raise ValueError(f"LinearSystemBank: input 'position' must be finite and input 'weights' finite and "
                             f"non-negative (to rounding, 1e-9), got position {x} and weights {h}")
