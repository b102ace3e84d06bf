"""Meshcat recordings exported as self-contained HTML (Drake's own Meshcat, no browser needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform

PALETTE = [Rgba(0.85, 0.33, 0.10, 1), Rgba(0.0, 0.45, 0.74, 1), Rgba(0.47, 0.67, 0.19, 1),
           Rgba(0.49, 0.18, 0.56, 1), Rgba(0.93, 0.69, 0.13, 1), Rgba(0.30, 0.75, 0.93, 1),
           Rgba(0.64, 0.08, 0.18, 1)]


def _xyz(X: np.ndarray, scale: float, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(3, N) viewer points; 2-D data is drawn upright in the x-z plane, facing the camera."""
    X = np.asarray(X, dtype=float) * scale
    if X.shape[1] == 2:
        X = np.column_stack([X[:, 0], np.zeros(len(X)), X[:, 1]])
    return (X + np.asarray(offset)).T


def record_point_reproductions(path: Path, demos, runs: dict, dt: float, markers: dict | None = None,
                               scale: float = 0.01, spacing: float = 0.7, fps: float = 30.0) -> Path:
    """Write an HTML animation of 2-D/3-D reproductions, one panel per run, side by side.

    Args:
        demos: demonstrations, drawn as grey lines in every panel.
        runs: name -> trajectory (T, D); each gets a moving sphere and its path as a line.
        markers: name -> point to mark with a black sphere (e.g. where the perturbation began).
        scale: data units to metres in the viewer.
    """
    meshcat = Meshcat()
    try:
        meshcat.Delete()
        meshcat.SetProperty("/Grid", "visible", False)
        centre = np.array([spacing * (len(runs) - 1) / 2, 0.0, 0.25])
        meshcat.SetCameraPose(centre + np.array([0.0, -2.4, 0.3]), centre)
        meshcat.StartRecording(frames_per_second=fps, set_visualizations_while_recording=False)
        n_frames = 1 + max(len(X) for X in runs.values())
        for col, (name, X) in enumerate(runs.items()):
            offset = (spacing * col, 0.0, 0.25)
            for m, demo in enumerate(demos):
                meshcat.SetLine(f"{name}/demos/{m}", _xyz(demo, scale, offset), 2.0, Rgba(0.5, 0.5, 0.5, 1))
            colour = PALETTE[col % len(PALETTE)]
            meshcat.SetLine(f"{name}/path", _xyz(X, scale, offset), 3.0, colour)
            meshcat.SetObject(f"{name}/point", Sphere(0.03), colour)
            if markers and name in markers:
                meshcat.SetObject(f"{name}/perturbation", Sphere(0.025), Rgba(0, 0, 0, 1))
                meshcat.SetTransform(f"{name}/perturbation", RigidTransform(_xyz(np.atleast_2d(markers[name]),
                                                                                  scale, offset)[:, 0]))
            pts = _xyz(X, scale, offset)
            for n in range(n_frames):
                p = pts[:, min(n, pts.shape[1] - 1)]
                meshcat.SetTransform(f"{name}/point", RigidTransform(p), time_in_recording=n * dt)
        meshcat.StopRecording()
        meshcat.PublishRecording()
        path = Path(path)
        path.write_text(meshcat.StaticHtml())
        return path
    finally:
        del meshcat
