"""Meshcat recordings exported as self-contained HTML (Drake's own Meshcat, no browser needed).

Meshcat is used here only to record and export: :func:`quiet_meshcat` starts one without
announcing a server URL (the programs exit once the file is written, so there is nothing to
connect to), :func:`write_html` writes the self-contained page with a caption saying what is
shown, and :func:`draw_text` writes labels into the 3-D scene as line strokes (Meshcat has no
text primitive).
"""

from __future__ import annotations

import html as html_lib
import logging
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams, Rgba, Sphere
from pydrake.math import RigidTransform

LOOPBACK = "127.0.0.1"
"""Where the Meshcat servers of this package listen by default: this machine only (Drake's own
default, "*", is every interface, and the live page drives the robot)."""

PALETTE = [Rgba(0.85, 0.33, 0.10, 1), Rgba(0.0, 0.45, 0.74, 1), Rgba(0.47, 0.67, 0.19, 1),
           Rgba(0.49, 0.18, 0.56, 1), Rgba(0.93, 0.69, 0.13, 1), Rgba(0.30, 0.75, 0.93, 1),
           Rgba(0.64, 0.08, 0.18, 1)]


def quiet_meshcat() -> Meshcat:
    """A Meshcat for recording only: Drake's "listening for connections" line is not printed."""
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(logging.WARNING)
    try:
        return Meshcat(MeshcatParams(host=LOOPBACK))      # this machine only (Drake's default: every interface)
    finally:
        logger.setLevel(level)


def write_html(meshcat: Meshcat, path, caption: str = "") -> Path:
    """Writes ``meshcat.StaticHtml()`` to ``path`` with ``caption`` shown over the scene."""
    page = meshcat.StaticHtml()
    if caption:
        box = ('<div style="position:fixed;top:8px;left:8px;z-index:10;max-width:70%;padding:6px 10px;'
               'background:rgba(255,255,255,0.85);font:14px sans-serif;border-radius:4px">'
               + html_lib.escape(caption).replace("\n", "<br>") + "</div>")
        page = page.replace("</body>", box + "</body>", 1) if "</body>" in page else page + box
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page)
    return path


def draw_text(meshcat: Meshcat, prefix: str, text: str, origin, height: float = 0.06,
              colour: Rgba = Rgba(0.1, 0.1, 0.1, 1), plane: str = "xz") -> None:
    """Writes ``text`` as line strokes (the glyph outlines) in the scene, its lower left corner at
    ``origin`` (world, m), upright in the x-z plane (``plane="xz"``) or flat in x-y."""
    from matplotlib.font_manager import FontProperties
    from matplotlib.textpath import TextPath

    outline = TextPath((0.0, 0.0), text, size=1.0, prop=FontProperties(family="DejaVu Sans", weight="bold"))
    origin = np.asarray(origin, float)
    for n, polygon in enumerate(outline.to_polygons()):
        uv = np.asarray(polygon) * height
        if len(uv) < 2:
            continue
        if plane == "xz":
            points = np.column_stack([uv[:, 0], np.zeros(len(uv)), uv[:, 1]]) + origin
        else:
            points = np.column_stack([uv[:, 0], uv[:, 1], np.zeros(len(uv))]) + origin
        meshcat.SetLine(f"{prefix}/{n}", points.T, 2.0, colour)


def _xyz(X: np.ndarray, scale: float, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(3, N) viewer points; 2-D data is drawn upright in the x-z plane, facing the camera."""
    X = np.asarray(X, dtype=float) * scale
    if X.shape[1] == 2:
        X = np.column_stack([X[:, 0], np.zeros(len(X)), X[:, 1]])
    return (X + np.asarray(offset)).T


def record_point_reproductions(path: Path, demos, runs: dict, dt: float, markers: dict | None = None,
                               scale: float = 0.01, spacing: float = 0.7, fps: float = 30.0,
                               labels: dict | None = None, caption: str = "") -> Path:
    """Write an HTML animation of 2-D/3-D reproductions, one panel per run, side by side, each
    labelled in the scene with its name.

    Args:
        demos: demonstrations, drawn as grey lines in every panel.
        runs: name -> trajectory (T, D); each gets a moving sphere and its path as a line.
        markers: name -> point to mark with a black sphere (e.g. where the perturbation began).
        scale: data units to metres in the viewer.
        labels: name -> the label written above its panel (default: the name).
        caption: text shown over the page (default: the panels' labels from left to right).
    """
    meshcat = quiet_meshcat()
    labels = {name: (labels or {}).get(name, name) for name in runs}
    try:
        meshcat.Delete()
        meshcat.SetProperty("/Grid", "visible", False)
        meshcat.SetProperty("/Axes", "visible", False)
        centre = np.array([spacing * (len(runs) - 1) / 2, 0.0, 0.25])
        distance = 0.4 * (spacing * (len(runs) - 1) + 0.5) + 0.15      # the row of panels fills the view
        meshcat.SetCameraPose(centre + np.array([0.0, -distance, 0.1 * distance]), centre)
        meshcat.StartRecording(frames_per_second=fps, set_visualizations_while_recording=False)
        n_frames = 1 + max(len(X) for X in runs.values())
        for col, (name, X) in enumerate(runs.items()):
            offset = (spacing * col, 0.0, 0.25)
            for m, demo in enumerate(demos):
                meshcat.SetLine(f"{name}/demos/{m}", _xyz(demo, scale, offset), 2.0, Rgba(0.5, 0.5, 0.5, 1))
            colour = PALETTE[col % len(PALETTE)]
            top = _xyz(np.vstack(list(demos) + [X]), scale, offset)
            draw_text(meshcat, f"{name}/label", labels[name],
                      (top[0].min(), 0.0, top[2].max() + 0.06), height=0.08)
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
        caption = caption or ("left to right: " + ", ".join(labels.values()))
        return write_html(meshcat, path, caption)
    finally:
        del meshcat
