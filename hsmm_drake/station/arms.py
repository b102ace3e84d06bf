"""The arm registry: which serial arms a station can carry, and how each one is loaded.

An arm is data (:class:`ArmSpec`): a URDF, the link bolted to the table, the flange frame the
pusher tool is welded to, the joints to lock (a gripper's fingers), a ready posture (the seed
and nominal posture of the inverse kinematics). Everything the controller needs beyond that is
read from the model: the joint position, velocity and effort limits (``<limit lower upper
velocity effort>``), and from these the default joint damping (:func:`default_joint_damping`).

The WAM (``wam``) is the package's own model and keeps its own scene file
(``wam_on_table.dmd.yaml``). The others come from the ``example-robot-data`` wheel (extra
``robots``: ``pip install 'hsmm_drake[robots]'``), whose URDFs and meshes it installs under
``cmeel.prefix/share/example-robot-data/robots``:

========  =====================================  ===========  =============================
name      URDF (example-robot-data)              flange       notes
========  =====================================  ===========  =============================
panda     panda_description/urdf/panda.urdf      panda_link8  no transmissions: added here;
                                                              fingers locked
ur5       ur_description/urdf/ur5_joint_limited  tool0        6 joints (no null space)
          _robot.urdf
xarm7     xarm_description/urdf/xarm7.urdf       link_eef
========  =====================================  ===========  =============================

Loading (:func:`prepared_model_url`): the URDF is rewritten once into a cache folder so that
Drake's parser gets a plain fixed-base arm: the URDF's own weld to ``world`` is dropped (the
station welds the base to the table), locked joints become fixed, every movable joint gets a
simple transmission (an actuator whose effort limit is the joint's ``effort``: the Panda has
none), the arm's links stop colliding with each other, the simulator-specific elements
(``gazebo``, ``ros2_control``, ``safety_controller``) and the unsupported joint friction
attribute are removed, and STL collision meshes are copied as OBJ. Meshes keep their
``package://example-robot-data/...`` URLs, which :func:`hsmm_drake.models.add_package` maps to
the wheel.

Your own arm: ``register_arm(ArmSpec(name="myarm", urdf="/path/to/arm.urdf",
base_frame="base_link", flange_frame="tool0", ready_posture=[...]))``, or an arm YAML file
(:func:`load_arm`) given as ``--robot myarm.yaml`` / ``robot: myarm.yaml``.
"""


import functools
import hashlib
import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

EXAMPLE_ROBOT_DATA = "example-robot-data"
"""The package name of the example-robot-data meshes' URLs (``package://example-robot-data/...``)."""
DRAKE_XMLNS = "http://drake.mit.edu"
CACHE_ENV_VAR = "HSMM_DRAKE_CACHE"
"""Folder for the prepared URDFs (default: the system's temporary folder)."""
DAMPING_PER_EFFORT = 0.003
"""s: the default joint damping d_j = 0.003 s x the joint's effort limit (the WAM's own damping
is 0.0015-0.004 s x its effort limits)."""


@dataclass
class ArmSpec:
    """One arm a station can carry (loadable from YAML with :func:`load_arm`)."""

    name: str = ""
    """Registry key and the arm's model instance name in the scene."""
    urdf: str = ""
    """The arm's URDF: a ``package://`` URL (``package://example-robot-data/robots/...``) or a path."""
    base_frame: str = ""
    """The arm's link bolted to the table."""
    flange_frame: str = ""
    """The frame the pusher tool is welded to (its z axis points out of the flange)."""
    locked_joints: list[str] = field(default_factory=list)
    """Joints made fixed (e.g. a gripper's fingers): the controller drives the arm's joints only."""
    ready_posture: list[float] = field(default_factory=list)
    """Joint positions (rad) the inverse kinematics starts from and stays near; empty: the middle
    of the joint limits."""
    wrist_links: list[str] = field(default_factory=list)
    """Links whose contacts with the pusher are ignored (the rod starts inside the wrist)."""
    joint_damping: list[float] = field(default_factory=list)
    """The controller's d_j (N m s/rad); empty: :data:`DAMPING_PER_EFFORT` x each effort limit."""
    default_mount: list[float] = field(default_factory=lambda: [-0.5, 0.0, 0.75])
    """Where the base stands (world, m) when no task places it: the WAM's mount on the table."""
    scene_file: str = ""
    """A directives file placing this arm, its tool and the table (the WAM's); empty: the station
    writes the directives (table, arm at its mount, pusher on the flange)."""
    prepare: bool = True
    """Rewrite the URDF for Drake (module docstring); False: load it as it is."""

    def check(self) -> "ArmSpec":
        for name in ("name", "urdf", "base_frame", "flange_frame"):
            if not getattr(self, name):
                raise ValueError(f"arm {self.name or '?'}: give {name}")
        if "::" in self.name or "/" in self.name:
            raise ValueError(f"arm name {self.name!r} must not contain '::' or '/'")
        if len(self.default_mount) != 3:
            raise ValueError(f"arm {self.name}: default_mount needs 3 values, got {self.default_mount}")
        return self


def _wam() -> ArmSpec:
    from ..models import WAM_ON_TABLE_URL, WAM_URL

    return ArmSpec(name="wam", urdf=WAM_URL, base_frame="base_link", flange_frame="tool_plate",
                   ready_posture=[0.0, 0.6, 0.0, 1.6, 0.0, 0.9, 0.0],
                   wrist_links=["wrist_yaw_link", "wrist_pitch_link", "wrist_palm_link"],
                   joint_damping=[0.2, 0.2, 0.1, 0.1, 0.02, 0.02, 0.002],
                   scene_file=WAM_ON_TABLE_URL, prepare=False)


_ERD = f"package://{EXAMPLE_ROBOT_DATA}/robots"

ARMS: dict[str, ArmSpec] = {
    "panda": ArmSpec(
        name="panda", urdf=f"{_ERD}/panda_description/urdf/panda.urdf", base_frame="panda_link0",
        flange_frame="panda_link8", locked_joints=["panda_finger_joint1", "panda_finger_joint2"],
        ready_posture=[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],     # Franka's "ready" pose
        wrist_links=["panda_link7", "panda_link8", "panda_hand", "panda_leftfinger", "panda_rightfinger"]),
    "ur5": ArmSpec(
        name="ur5", urdf=f"{_ERD}/ur_description/urdf/ur5_joint_limited_robot.urdf", base_frame="base_link",
        flange_frame="tool0", ready_posture=[0.0, -1.57, 1.57, -1.57, -1.57, 0.0],
        wrist_links=["wrist_3_link", "ee_link", "tool0"]),
    "xarm7": ArmSpec(
        name="xarm7", urdf=f"{_ERD}/xarm_description/urdf/xarm7.urdf", base_frame="link_base",
        flange_frame="link_eef", ready_posture=[0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0],
        wrist_links=["link7", "link_eef"]),
}
"""The registered arms (besides ``wam``, see :func:`arm_names`)."""


def arm_names() -> list[str]:
    """The registered arm names, the WAM first."""
    return ["wam"] + [n for n in ARMS if n != "wam"]


def register_arm(spec: ArmSpec) -> ArmSpec:
    """Adds (or replaces) an arm of the registry; returns it."""
    spec.check()
    if spec.name == "wam":
        raise ValueError("the name 'wam' is the package's own WAM; choose another name")
    ARMS[spec.name] = spec
    return spec


def load_arm(filename: str) -> ArmSpec:
    """An :class:`ArmSpec` from a YAML file (its keys are the fields)."""
    from pydrake.common.yaml import yaml_load_typed

    try:
        spec = yaml_load_typed(schema=ArmSpec, filename=filename, defaults=ArmSpec())
    except RuntimeError as err:
        raise ValueError(f"cannot read the arm file {filename}: {err}") from None
    if spec.urdf and not spec.urdf.startswith("package://") and not os.path.isabs(spec.urdf):
        spec.urdf = str(Path(filename).resolve().parent / spec.urdf)    # relative to the YAML file
    return spec.check()


def get_arm(robot: str | ArmSpec) -> ArmSpec:
    """The arm named ``robot`` (a registry name or an arm YAML file), else ValueError."""
    if isinstance(robot, ArmSpec):
        return robot.check()
    if robot == "wam":
        return _wam()
    if robot in ARMS:
        return ARMS[robot]
    if robot.endswith((".yaml", ".yml")):
        if not os.path.isfile(robot):
            raise ValueError(f"arm file {robot!r} not found")
        spec = load_arm(robot)
        ARMS.setdefault(spec.name, spec)
        return spec
    raise ValueError(f"unknown robot {robot!r}; valid: {', '.join(arm_names())} or an arm YAML file")


# ---- example-robot-data --------------------------------------------------------------------------

@functools.lru_cache(maxsize=None)
def example_robot_data_dir() -> Path | None:
    """The wheel's ``share/example-robot-data`` folder, or None when it is not installed."""
    from importlib import metadata

    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        return None
    folder = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data")))
    return folder if (folder / "robots").is_dir() else None


def _source_path(url: str) -> Path:
    prefix = f"package://{EXAMPLE_ROBOT_DATA}/"
    if url.startswith(prefix):
        root = example_robot_data_dir()
        if root is None:
            raise ValueError(f"this arm's model comes from example-robot-data, which is not installed: "
                             f"pip install 'hsmm_drake[robots]' (or pip install example-robot-data)")
        return root / url[len(prefix):]
    if url.startswith("package://"):
        from ..models import resolve_url

        return Path(resolve_url(url))
    return Path(url)


# ---- the URDF as Drake gets it -------------------------------------------------------------------

def prepare_urdf(text: str, locked_joints=()) -> str:
    """The URDF ``text`` rewritten for a fixed-base, fully actuated Drake arm (module docstring)."""
    ET.register_namespace("drake", DRAKE_XMLNS)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as err:
        raise ValueError(f"the arm's URDF is not valid XML: {err}") from None
    if root.tag != "robot":
        raise ValueError(f"the arm's URDF has root <{root.tag}>, not <robot>")
    joints = {j.get("name"): j for j in root.findall("joint")}
    missing = [name for name in locked_joints if name not in joints]
    if missing:
        raise ValueError(f"locked joint(s) {missing} not in the arm's URDF")
    for j in root.findall("joint"):
        parent = j.find("parent")
        if parent is not None and parent.get("link") == "world":
            root.remove(j)
    for link in root.findall("link"):
        if link.get("name") == "world":
            root.remove(link)
    for tag in ("gazebo", "ros2_control", "transmission"):
        for element in root.findall(tag):
            root.remove(element)
    for j in root.findall("joint"):
        if j.get("name") in locked_joints:
            j.set("type", "fixed")
            for tag in ("limit", "dynamics", "mimic", "axis"):
                for element in j.findall(tag):
                    j.remove(element)
        for dynamics in j.findall("dynamics"):
            dynamics.attrib.pop("friction", None)
        for element in j.findall("safety_controller"):         # ROS-only, ignored by Drake (a warning)
            j.remove(element)
    for j in root.findall("joint"):
        if j.get("type") not in ("revolute", "continuous", "prismatic"):
            continue
        name = j.get("name")
        limit = j.find("limit")
        if limit is None or float(limit.get("effort", "0") or 0) <= 0:
            raise ValueError(f"joint {name!r} of the arm's URDF has no effort limit (<limit effort=...>)")
        transmission = ET.SubElement(root, "transmission", name=f"{name}_transmission")
        ET.SubElement(transmission, "type").text = "transmission_interface/SimpleTransmission"
        joint = ET.SubElement(transmission, "joint", name=name)
        ET.SubElement(joint, "hardwareInterface").text = "hardware_interface/EffortJointInterface"
        actuator = ET.SubElement(transmission, "actuator", name=f"{name}_motor")
        ET.SubElement(actuator, "mechanicalReduction").text = "1"
    # The arm's links never touch each other (their convex hulls, all Drake takes of a mesh,
    # overlap where the real links do not): filter every pair.
    links = [link.get("name") for link in root.findall("link") if link.find("collision") is not None]
    if links:
        group = ET.SubElement(root, f"{{{DRAKE_XMLNS}}}collision_filter_group", name="arm_self")
        for link in links:
            ET.SubElement(group, f"{{{DRAKE_XMLNS}}}member", link=link)
        ET.SubElement(group, f"{{{DRAKE_XMLNS}}}ignored_collision_filter_group", name="arm_self")
    return ET.tostring(root, encoding="unicode")


def _cache_dir() -> Path:
    folder = Path(os.environ.get(CACHE_ENV_VAR) or tempfile.gettempdir()) / "hsmm_drake_arms"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def prepared_model_url(arm: ArmSpec) -> str:
    """A URL of the arm's URDF as the station loads it: the URDF itself when ``prepare`` is off,
    else the rewritten copy in the cache folder (named by a hash of source and spec, written
    atomically, so parallel processes share it)."""
    if not arm.prepare:
        return arm.urdf
    source = _source_path(arm.urdf)
    try:
        text = source.read_text()
    except OSError as err:
        raise ValueError(f"cannot read the URDF of arm {arm.name!r}: {err}") from None
    prepared = prepare_urdf(text, arm.locked_joints)
    prepared = _collision_meshes_as_obj(prepared, source.parent)
    digest = hashlib.sha1(prepared.encode()).hexdigest()[:12]
    path = _cache_dir() / f"{arm.name}-{digest}.urdf"
    if not path.is_file():
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(prepared)
        os.replace(tmp, path)
    return path.as_uri()


def _collision_meshes_as_obj(text: str, folder: Path) -> str:
    """Relative mesh file names of a URDF at ``folder`` made absolute (its copy lives elsewhere),
    and STL collision meshes replaced by OBJ copies in the cache folder: Drake 1.51 computes
    contact geometry (convex hulls) from .obj, .vtk and .gltf only."""
    from pydrake.multibody.parsing import PackageMap

    from ..models import add_package

    package_map = None
    root = ET.fromstring(text)
    for element in root.iter():
        if element.tag not in ("visual", "collision"):
            continue
        for mesh in element.iter("mesh"):
            name = mesh.get("filename", "")
            if name and "://" not in name and not os.path.isabs(name):
                name = str((folder / name).resolve())
                mesh.set("filename", name)
            if element.tag == "collision" and name.lower().endswith(".stl"):
                if name.startswith("package://"):
                    package_map = package_map or add_package(PackageMap())
                    package, _, relative = name[len("package://"):].partition("/")
                    if not package_map.Contains(package):
                        raise ValueError(f"unknown package {package!r} in mesh {name!r}")
                    path = Path(package_map.GetPath(package)) / relative
                else:
                    path = Path(name.removeprefix("file://"))
                mesh.set("filename", stl_as_obj(path).as_uri())
    return ET.tostring(root, encoding="unicode")


def read_stl(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3), triangles (T, 3) of vertex indices) of a binary or ASCII STL file."""
    data = Path(path).read_bytes()
    if len(data) >= 84:
        count = int(np.frombuffer(data[80:84], dtype="<u4")[0])
        binary = len(data) == 84 + 50 * count
    else:
        binary = False
    if binary:
        records = np.frombuffer(data[84:84 + 50 * count], dtype=np.dtype(
            [("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")]))
        corners = records["corners"].astype(float).reshape(-1, 3)
    else:
        words = data.decode("ascii", errors="replace").split()
        corners = np.array([[float(words[i + 1]), float(words[i + 2]), float(words[i + 3])]
                            for i, w in enumerate(words) if w == "vertex"], dtype=float)
    if not len(corners) or len(corners) % 3:
        raise ValueError(f"{path}: not a readable STL mesh")
    vertices, index = np.unique(np.round(corners, 9), axis=0, return_inverse=True)
    return vertices, index.reshape(-1, 3)


def stl_as_obj(path: Path) -> Path:
    """An OBJ copy of the STL mesh at ``path`` in the cache folder (made once)."""
    digest = hashlib.sha1(str(Path(path).resolve()).encode() + str(os.path.getmtime(path)).encode()).hexdigest()[:12]
    out = _cache_dir() / f"{Path(path).stem}-{digest}.obj"
    if not out.is_file():
        vertices, triangles = read_stl(path)
        lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices]
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in triangles]
        tmp = out.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text("\n".join(lines) + "\n")
        os.replace(tmp, out)
    return out


def default_joint_damping(effort: np.ndarray) -> list[float]:
    """d_j = :data:`DAMPING_PER_EFFORT` x effort limit, per joint."""
    return [float(DAMPING_PER_EFFORT * e) for e in np.asarray(effort, float)]


def arm_scene_directives(arm: ArmSpec, mount=None) -> list:
    """Directives of the table, the arm with its base at ``mount`` (world xyz, m; default the
    arm's ``default_mount``) and the pusher on its flange. For the WAM: its own scene file."""
    from pydrake.common.schema import Transform
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import (AddCollisionFilterGroup, AddModel, AddWeld, LoadModelDirectives,
                                           ModelDirective)

    from ..models import PUSHER_URL, TABLE_URL, resolve_url

    arm.check()
    mount = list(arm.default_mount if mount is None or not len(mount) else mount)
    if len(mount) != 3 or not np.all(np.isfinite(mount)):
        raise ValueError(f"arm mount needs 3 finite values (x, y, z), got {mount}")
    if arm.scene_file:
        directives = LoadModelDirectives(resolve_url(arm.scene_file)).directives
        if np.allclose(mount, arm.default_mount):
            return list(directives)
        out = []
        for d in directives:          # the same scene, the arm's base welded at the given mount
            if d.add_weld is not None and d.add_weld.child == f"{arm.name}::{arm.base_frame}":
                d = ModelDirective(add_weld=AddWeld(parent="world", child=d.add_weld.child,
                                                    X_PC=Transform(RigidTransform(np.asarray(mount, float)))))
            out.append(d)
        return out
    return [
        ModelDirective(add_model=AddModel(name="table", file=TABLE_URL)),
        ModelDirective(add_weld=AddWeld(parent="world", child="table::table")),
        ModelDirective(add_model=AddModel(name=arm.name, file=prepared_model_url(arm))),
        ModelDirective(add_weld=AddWeld(parent="table::table", child=f"{arm.name}::{arm.base_frame}",
                                        X_PC=Transform(RigidTransform(np.asarray(mount, float))))),
        ModelDirective(add_model=AddModel(name="pusher", file=PUSHER_URL)),
        ModelDirective(add_weld=AddWeld(parent=f"{arm.name}::{arm.flange_frame}", child="pusher::pusher")),
        ModelDirective(add_collision_filter_group=AddCollisionFilterGroup(
            name="wrist_and_tool", members=[f"{arm.name}::{link}" for link in arm.wrist_links] + ["pusher::pusher"],
            ignored_collision_filter_groups=["wrist_and_tool"])),
    ]
