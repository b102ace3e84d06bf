"""The hsmm_drake robot and scene models, a parser that finds them, frame lookup.

The model files (URDF, SDF, scene directives) live in the repository's top-level ``models/``
folder, beside their ``package.xml`` (package name ``hsmm_drake``), and are referred to by URLs
such as ``package://hsmm_drake/wam7/wam7.urdf``. The build maps that folder into the package
as the data package ``hsmm_drake.models.data`` (setuptools ``package-dir``, ``setup.py``), so a
wheel carries them in ``hsmm_drake/models/data/`` and an editable install points there.

Locating the folder (:func:`models_dir`): ``importlib.resources`` finds ``hsmm_drake.models.data``
the same way in a wheel and in an editable install; a source checkout used without installing
(``PYTHONPATH=<checkout>``) has no such package, and the checkout's own ``models/`` is used. Set
the environment variable ``HSMM_DRAKE_MODELS`` to a folder holding the same ``package.xml`` to
use another copy.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame

PACKAGE_NAME = "hsmm_drake"
"""The ``<name>`` in ``models/package.xml``, the prefix of every ``package://`` URL below."""

WAM_URL = f"package://{PACKAGE_NAME}/wam7/wam7.urdf"
"""The bare 7-DOF WAM (no hand); its tool flange frame is ``tool_plate``."""

PUSHER_URL = f"package://{PACKAGE_NAME}/wam7/pusher.urdf"
"""The pusher tool welded on the tool flange; its ball centre is the frame ``tip``."""

TABLE_URL = f"package://{PACKAGE_NAME}/table/table.urdf"

WAM_ON_TABLE_URL = f"package://{PACKAGE_NAME}/scenes/wam_on_table.dmd.yaml"
"""Scene directives: table, WAM on its mount, pusher on the flange."""

ENV_VAR = "HSMM_DRAKE_MODELS"
DATA_PACKAGE = f"{__name__}.data"
"""The package the build maps the top-level ``models/`` folder to."""


def _installed_folder() -> Path | None:
    """The mapped data package's folder, or None when hsmm_drake runs from a bare checkout."""
    try:
        folder = Path(str(resources.files(DATA_PACKAGE)))
    except (ModuleNotFoundError, TypeError):
        return None
    return folder if (folder / "package.xml").is_file() else None


def models_dir() -> Path:
    """Returns the folder holding ``package.xml`` and the model files.

    Raises:
        FileNotFoundError: if the folder (or its ``package.xml``) does not exist.
    """
    override = os.environ.get(ENV_VAR)
    if override:
        folder = Path(override)
    else:                                # installed (wheel, editable), else the checkout's models/
        folder = _installed_folder() or Path(__file__).resolve().parents[2] / "models"
    if not (folder / "package.xml").is_file():
        raise FileNotFoundError(
            f"hsmm_drake models not found: {folder / 'package.xml'} does not exist "
            f"({'check ' + ENV_VAR if override else 'the installation lacks its package data'})"
        )
    return folder


def add_package(package_map: PackageMap) -> PackageMap:
    """Registers the ``hsmm_drake`` package in ``package_map`` (idempotent) and returns it; also
    ``example-robot-data`` (the other arms' meshes) when that wheel is installed."""
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(models_dir() / "package.xml"))
    from ..station.arms import EXAMPLE_ROBOT_DATA, example_robot_data_dir

    if not package_map.Contains(EXAMPLE_ROBOT_DATA):
        folder = example_robot_data_dir()
        if folder is not None:
            package_map.Add(EXAMPLE_ROBOT_DATA, str(folder))
    return package_map


def make_parser(plant, scene_graph=None) -> Parser:
    """Returns a ``Parser`` for ``plant`` that resolves ``package://hsmm_drake/...`` URLs."""
    parser = Parser(plant) if scene_graph is None else Parser(plant, scene_graph)
    add_package(parser.package_map())
    return parser


def resolve_url(url: str) -> str:
    """Returns the file path of a ``package://`` URL (or of a plain path, unchanged)."""
    if not url.startswith("package://"):
        return url
    package_map = add_package(PackageMap())
    package, _, relative = url[len("package://"):].partition("/")
    if not package_map.Contains(package):
        raise ValueError(f"unknown package {package!r} in model URL {url!r}")
    return str(Path(package_map.GetPath(package)) / relative)


def find_frame(plant: MultibodyPlant, scoped_name: str) -> Frame:
    """The frame ``model::frame`` (or a unique ``frame``) of ``plant``, else ValueError."""
    model, sep, name = scoped_name.rpartition("::")
    try:
        if sep:
            if not plant.HasModelInstanceNamed(model):
                raise ValueError(f"no model instance {model!r} (frame {scoped_name!r})")
            return plant.GetFrameByName(name, plant.GetModelInstanceByName(model))
        return plant.GetFrameByName(name)
    except RuntimeError as err:
        raise ValueError(f"frame {scoped_name!r} not found: {err}") from None
