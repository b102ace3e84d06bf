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


CAMERA_FOV_DEG = 75.0
"""Meshcat's camera: a three.js perspective camera with a 75 degree vertical field of view."""
VIEW_ASPECT = 1.3
"""The narrowest window (width / height) a recording is framed for; 1400 x 900 is 1.56."""
VIEW_BOX = (-0.92, 0.6, -0.8, 0.9)
"""Where in the view (normalized device coordinates x0, x1, y0, y1, each in [-1, 1]) the row of
panels goes: clear of Meshcat's controls on the right and of the caption at the bottom."""


def write_html(meshcat: Meshcat, path, caption: str = "") -> Path:
    """Writes ``meshcat.StaticHtml()`` to ``path`` with ``caption`` shown over the scene, at the
    bottom left (the panels' titles are at the top, Meshcat's controls at the top right)."""
    page = meshcat.StaticHtml()
    if caption:
        box = ('<div style="position:fixed;bottom:8px;left:8px;z-index:10;max-width:70%;padding:6px 10px;'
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


def frame_row(points: np.ndarray, aspect: float = VIEW_ASPECT, box=VIEW_BOX):
    """(camera position, target) that show every point (3, N) of a row drawn in the x-z plane,
    seen from -y (looking along +y), inside ``box`` of a view of ``aspect`` (width / height), or
    of any wider view."""
    x0, x1, y0, y1 = box
    low, high = points.min(axis=1), points.max(axis=1)
    centre = 0.5 * (low + high)
    tan_v = np.tan(np.radians(CAMERA_FOV_DEG) / 2)
    # depth of the nearest points (the plane y = low[1]) sets the scale: at depth d, NDC x = dx / (d tan aspect)
    depth = max((high[0] - low[0]) / ((x1 - x0) * tan_v * aspect), (high[2] - low[2]) / ((y1 - y0) * tan_v))
    depth = max(depth, 1e-3)
    # the box's centre in the view is off the axis: move the camera so the row's centre lands there
    shift_x = 0.5 * (x0 + x1) * depth * tan_v * aspect
    shift_z = 0.5 * (y0 + y1) * depth * tan_v
    camera = np.array([centre[0] - shift_x, low[1] - depth, centre[2] - shift_z])
    return camera, camera + np.array([0.0, 1.0, 0.0])


def project(points: np.ndarray, camera, target, aspect: float) -> np.ndarray:
    """Normalized device coordinates (2, N) of world points seen by Meshcat's camera at ``camera``
    looking at ``target`` (z up)."""
    forward = (target - camera) / np.linalg.norm(target - camera)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = points - camera[:, None]
    depth = forward @ rel
    tan_v = np.tan(np.radians(CAMERA_FOV_DEG) / 2)
    return np.vstack([(right @ rel) / (depth * tan_v * aspect), (up @ rel) / (depth * tan_v)])


def _xyz(X: np.ndarray, scale: float, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(3, N) viewer points; 2-D data is drawn upright in the x-z plane, facing the camera."""
    X = np.asarray(X, dtype=float) * scale
    if X.shape[1] == 2:
        X = np.column_stack([X[:, 0], np.zeros(len(X)), X[:, 1]])
    return (X + np.asarray(offset)).T


LABEL_HEIGHT = 0.08
"""Height (m) of a panel's title in the scene."""


def label_place(demos, X, scale, offset):
    """Where a panel's title goes: above its drawing, left-aligned; (origin, height)."""
    top = _xyz(np.vstack(list(demos) + [X]), scale, offset)
    return (top[0].min(), 0.0, top[2].max() + 0.06), LABEL_HEIGHT


def label_width(text: str, height: float = LABEL_HEIGHT) -> float:
    """Width (m) of a title drawn by :func:`draw_text`."""
    from matplotlib.font_manager import FontProperties
    from matplotlib.textpath import TextPath

    path = TextPath((0.0, 0.0), text, size=1.0, prop=FontProperties(family="DejaVu Sans", weight="bold"))
    return float(path.get_extents().x1) * height


def panel_points(demos, runs: dict, labels: dict, scale: float, spacing: float) -> np.ndarray:
    """(3, N): every point drawn in the row of panels, titles included (their corners)."""
    points = []
    for col, (name, X) in enumerate(runs.items()):
        offset = (spacing * col, 0.0, 0.25)
        points.append(_xyz(np.vstack(list(demos) + [X]), scale, offset))
        (x, y, z), height = label_place(demos, X, scale, offset)
        points.append(np.array([[x, x + label_width(labels[name], height)], [y, y], [z, z + height]]))
    return np.hstack(points)


def panel_camera(demos, runs: dict, labels: dict, scale: float, spacing: float):
    """(camera position, target) framing the whole row of panels (:func:`frame_row`)."""
    return frame_row(panel_points(demos, runs, labels, scale, spacing))


def record_point_reproductions(path: Path, demos, runs: dict, dt: float, markers: dict | None = None,
                               scale: float = 0.01, spacing: float = 0.7, fps: float = 30.0,
                               labels: dict | None = None, caption: str = "") -> Path:
    """Write an HTML animation of 2-D/3-D reproductions, one panel per run, side by side, each
    labelled in the scene with its name.

    Args:
        demos: demonstrations, drawn as grey lines in every panel (a skill loaded from a file has
            none: pass the reference to draw instead, e.g. its states' centres).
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
        meshcat.SetCameraPose(*panel_camera(demos, runs, labels, scale, spacing))
        meshcat.StartRecording(frames_per_second=fps, set_visualizations_while_recording=False)
        n_frames = 1 + max(len(X) for X in runs.values())
        for col, (name, X) in enumerate(runs.items()):
            offset = (spacing * col, 0.0, 0.25)
            for m, demo in enumerate(demos):
                meshcat.SetLine(f"{name}/demos/{m}", _xyz(demo, scale, offset), 2.0, Rgba(0.5, 0.5, 0.5, 1))
            colour = PALETTE[col % len(PALETTE)]
            origin, height = label_place(demos, X, scale, offset)
            draw_text(meshcat, f"{name}/label", labels[name], origin, height=height)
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
