"""Hold the robot yourself: a live Meshcat session, simulated at real time.

``hsmm-drake live --task {s-shape,melody,railway}`` (:mod:`hsmm_drake.cli.live`) runs a
:class:`~hsmm_drake.live.session.LiveSession`: the task's skill drives the robot (or the
S-shape's point) in Drake, paced at real time, and the Meshcat page carries the controls
(:mod:`hsmm_drake.live.controls`: Hold, Push, the weighting, Reset, Stop) and the view
(:mod:`hsmm_drake.live.view`: demonstrations, Gaussians, the trail, the weights, a text line).
The systems in between are in :mod:`hsmm_drake.live.systems`. ``--teach``
(:mod:`hsmm_drake.live.teach`, :class:`~hsmm_drake.live.teach.TeachSession`) starts with the
person teaching the arm by hand from the page.
"""

from .controls import ControlPanel
from .session import LiveSession, LiveSetup, build_live, learn_skill
from .systems import KnobFilters, LiveHand, LivePoint, SwitchableWeighter, TaskClock
from .teach import TeachHand, TeachPanel, TeachSession

__all__ = ["ControlPanel", "KnobFilters", "LiveHand", "LivePoint", "LiveSession", "LiveSetup", "SwitchableWeighter",
           "TaskClock", "TeachHand", "TeachPanel", "TeachSession", "build_live", "learn_skill"]
