"""The station: the scenario (data), the arm registry, where an arm stands, and the builder.

- :mod:`hsmm_drake.station.arms`: :class:`ArmSpec`, the registered arms (``wam``, ``panda``,
  ``ur5``, ``xarm7``), :func:`register_arm`, the URDF as Drake gets it;
- :mod:`hsmm_drake.station.placement`: :func:`place_arm`, :func:`start_posture`;
- the scenario and the builder (:class:`WamScenario`, :func:`make_wam_station`, ...) live in
  :mod:`hsmm_drake.scenes.station` and are re-exported here.
"""

from .arms import ARMS, ArmSpec, arm_names, get_arm, load_arm, register_arm
from .placement import place_arm, start_posture

_BUILDER = ("WamScenario", "GraspConfig", "load_wam_scenario", "make_wam_station", "resolve_robot",
            "add_force_sources", "make_perturbation_source", "plant_of", "controller_of", "visualizer_of",
            "end_effector_frame", "check_scenario")


def __getattr__(name):          # the builder imports this package: re-export it lazily
    if name in _BUILDER:
        from ..scenes import station

        return getattr(station, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
