"""The applied spatial force of a hand or a push: one point of one body, for the plant's
``applied_spatial_force`` input port."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce


def forces_at_point(body_index, p_BE: np.ndarray, force: np.ndarray, torque: np.ndarray | None = None) -> list:
    """``[F]`` applying ``force`` (3, N, world) and ``torque`` (3, N m, world; default none) at
    the point ``p_BE`` of body ``body_index`` (body frame), or ``[]`` when both are zero (the
    plant then has no force to apply)."""
    if not force.any() and (torque is None or not torque.any()):
        return []
    applied = ExternallyAppliedSpatialForce()
    applied.body_index = body_index
    applied.p_BoBq_B = p_BE
    applied.F_Bq_W = SpatialForce(np.zeros(3) if torque is None else torque, force)
    return [applied]
