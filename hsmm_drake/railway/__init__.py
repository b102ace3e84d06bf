"""The model railway of section IV: the track as data and its centreline
(:mod:`~hsmm_drake.railway.geometry`), and its URDF (:mod:`~hsmm_drake.railway.urdf`).
Placing it in the WAM scene is :mod:`hsmm_drake.scenes.railway_task`'s."""

from hsmm_drake.railway.geometry import (CAR_BODY, COUPLING_FRAME, DEFAULT_PLACEMENT, DEFAULT_TRACK,  # noqa: F401
                                         GUIDE_BODY, LIFT_JOINT, MODEL_NAME, RAILWAY_SCENE_URL, TRACK_BODY,
                                         TRACK_JOINT, TRACK_URL, Bridge, CarSpec, CircularArc, LineSegment,
                                         RailwayTrack, TrackSpec)
from hsmm_drake.railway.urdf import track_urdf, write_track_urdf  # noqa: F401
