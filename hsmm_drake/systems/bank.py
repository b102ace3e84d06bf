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
    With ``capture_arming`` the capture acts only once the position has been twice the radius
    from the goal, and the release before it: one discrete state (1: armed), cleared at
    initialization and set by a periodic update every ``period`` seconds (the loop's, as the
    weighter's), which the output reads together with the current position, as
    :meth:`~hsmm_drake.skill.Skill.rollout` arms at step n from x_n.

    Input ports ``position`` (D) and ``weights`` (K); output port ``velocity_command`` (D), with
    direct feedthrough from both inputs.
    """

    def __init__(self, A, b, goal=None, capture_radius: float = 0.0, capture_metric=None,
                 capture_arming: bool = False, period: float | None = None):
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
        capture_arming = _validate.flag("capture_arming", capture_arming)
        if capture_arming and not capture_radius:
            raise ValueError("capture_arming needs a capture_radius > 0 (there is no capture to arm)")
        systems = LinearSystems(A=A, b=b, A_init=A, b_init=b, eps=0.0, solver="", goal=goal,
                                capture_radius=float(capture_radius), metric=capture_metric,
                                capture_arming=capture_arming)
        self._systems = systems
        self._field = systems.velocity_into_function()
        self._position = self.DeclareVectorInputPort("position", d)
        self._weights = self.DeclareVectorInputPort("weights", k)
        inputs = {self.input_port_ticket(self._position.get_index()),
                  self.input_port_ticket(self._weights.get_index())}
        if capture_arming:
            if period is None:
                raise ValueError("capture_arming needs the loop's period (s), at which the capture arms")
            self.period = _validate.real("period", period, low=0.0, low_open=True)
            self._free_field = systems.velocity_into_function(armed=False)
            self._armed = self.DeclareDiscreteState(1)
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._arm)
            self.DeclareInitializationDiscreteUpdateEvent(self._disarm)
            inputs.add(self.xd_ticket())
        self.DeclareVectorOutputPort("velocity_command", d,
                                     self._calc_armed_velocity if capture_arming else self._calc_velocity,
                                     prerequisites_of_calc=inputs)

    @classmethod
    def from_systems(cls, systems, period: float | None = None) -> "LinearSystemBank":
        """From a hsmm_drake.learning.stable_ds.LinearSystems (with its goal capture, measured in
        the systems' metric); ``period``: the loop's, needed when the capture arms."""
        return cls(systems.A, systems.b, systems.goal, systems.capture_radius, systems.contraction_metric,
                   systems.capture_arming, period)

    def _is_armed(self, context) -> bool:
        return bool(context.get_discrete_state(self._armed).GetAtIndex(0)) or \
            self._systems.arms_at(self._position.Eval(context))

    def _arm(self, context, discrete_state):
        discrete_state.set_value(self._armed, [1.0 if self._is_armed(context) else 0.0])

    def _disarm(self, context, discrete_state):
        discrete_state.set_value(self._armed, [0.0])

    def _calc_velocity(self, context, output: BasicVector):
        x, h = self._position.Eval(context), self._weights.Eval(context)
        if not self._field(x, h, output.get_mutable_value()):   # written in place
            self._refuse(x, h)

    def _calc_armed_velocity(self, context, output: BasicVector):
        x, h = self._position.Eval(context), self._weights.Eval(context)
        field = self._field if self._is_armed(context) else self._free_field
        if not field(x, h, output.get_mutable_value()):
            self._refuse(x, h)

    @staticmethod
    def _refuse(x, h):
        raise ValueError(f"LinearSystemBank: input 'position' must be finite and input 'weights' finite and "
                         f"non-negative (to rounding, 1e-9), got position {x} and weights {h}")
