"""An observed robot's body in a scene, from its :class:`~sanet.robots.RobotSpec`.

A built-in body (``model = "builtin:turtlebot"``) is built from primitives by
:mod:`sanet.sim.turtlebot`. A body from an MJCF or URDF file is compiled by MuJoCo on its
own, posed at its reference configuration (``qpos0``) and flattened into one mocap body:
every geom keeps its shape, size, colour and pose in the robot's frame, meshes travel as
binary STL files in the scene's asset table, and the geoms go into the expert's group with
collisions off (nothing is simulated). Which geoms are drawn follows MuJoCo's own
conventions: of a URDF, its ``<visual>`` elements (MuJoCo imports those into group 1 once
``discardvisual`` is off; a URDF without visuals shows its collision shapes); of an MJCF,
the groups MuJoCo's viewer shows by default (0-2), which leaves out the collision-only
group 3 of robot description packages. ``package://PKG/path`` mesh names are resolved by
looking for ``path`` under the URDF's folder and its parents (a ROS package's ``urdf/``
and ``meshes/`` folders sit side by side).
"""

from __future__ import annotations

import functools
import math
import struct
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from sanet.robots import RobotSpec
from sanet.sim import turtlebot
from sanet.sim.scene import SceneBuilder, contact_shadow, el, rgba

MARKER_SIZE = 0.12
_PRIMITIVES = {
    mujoco.mjtGeom.mjGEOM_SPHERE: "sphere",
    mujoco.mjtGeom.mjGEOM_CAPSULE: "capsule",
    mujoco.mjtGeom.mjGEOM_ELLIPSOID: "ellipsoid",
    mujoco.mjtGeom.mjGEOM_CYLINDER: "cylinder",
    mujoco.mjtGeom.mjGEOM_BOX: "box",
    mujoco.mjtGeom.mjGEOM_MESH: "mesh",
}


@dataclass(frozen=True)
class BodyGeom:
    """One drawn geom of a robot file, posed in the robot's frame."""

    type: str
    size: tuple[float, ...]
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    rgba: tuple[float, float, float, float]
    mesh: int = -1  # index into BodyModel.meshes


@dataclass(frozen=True)
class BodyModel:
    """A robot file flattened: its drawn geoms and the binary STL of each mesh they use."""

    geoms: tuple[BodyGeom, ...]
    meshes: tuple[bytes, ...]


def robot_body(
    sb: SceneBuilder,
    robot: RobotSpec,
    name: str,
    group: int,
    marker_rgb: Sequence[float],
    rng: np.random.Generator,
    attachments: Sequence[str] = (),
) -> str:
    """The mocap body ``name`` of ``robot`` with all its geoms in ``group``; ``attachments``
    (e.g. a cover) ride on the same body in their own group. A file's meshes are added to
    ``sb``'s assets once per scene."""
    if robot.builtin == "turtlebot":
        return turtlebot.turtlebot(name, group, marker_rgb, rng, attachments)
    if robot.builtin is not None:
        raise ValueError(f"robot {robot.name!r}: builtin:{robot.builtin} is not a ground robot")
    body = load_body(robot.model)
    prefix = f"robot_{robot.name}"
    meshes = [f"{prefix}_mesh{i}" for i in range(len(body.meshes))]
    for mesh_name, stl in zip(meshes, body.meshes, strict=True):
        if f"{mesh_name}.stl" not in sb.files:
            sb.files[f"{mesh_name}.stl"] = stl
            sb.assets.append(el("mesh", name=mesh_name, file=f"{mesh_name}.stl"))
    common = {"group": group, "contype": 0, "conaffinity": 0}
    geoms = []
    for g in body.geoms:
        shape = {"mesh": meshes[g.mesh]} if g.type == "mesh" else {"size": g.size}
        geoms.append(
            el("geom", type=g.type, pos=g.pos, quat=g.quat, rgba=g.rgba, **shape, **common)
        )
    front = el("body", geoms, euler=(0, 0, -math.radians(robot.front_yaw_deg)))
    parts = [front]
    if robot.marker:
        half = MARKER_SIZE / 2
        parts.append(
            el(
                "geom",
                type="box",
                size=(half,) * 3,
                pos=(0, 0, robot.height - half),
                rgba=rgba(marker_rgb),
                **common,
            )
        )
    return el(
        "body",
        [*parts, contact_shadow(robot.radius), *attachments],
        name=name,
        mocap=True,
        pos=(0, 0, 0),
    )


@functools.lru_cache(maxsize=8)
def load_body(path: str) -> BodyModel:
    """The drawn geoms of the MJCF or URDF file ``path`` at its reference pose; a file MuJoCo
    cannot read is a ValueError naming it."""
    p = Path(path)
    urdf = p.suffix.lower() == ".urdf"
    try:
        if urdf:
            xml, visuals = _urdf_for_mujoco(p)
            spec = mujoco.MjSpec.from_string(xml)
        else:
            spec = mujoco.MjSpec.from_file(str(p))
        # nothing is simulated: links without inertial data (common in URDFs) get a token mass
        spec.compiler.boundmass, spec.compiler.boundinertia = 1e-3, 1e-6
        model = spec.compile()
    except (ValueError, ET.ParseError) as e:
        raise ValueError(f"{p}: MuJoCo cannot read this robot model ({e})") from None
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    keep = []
    for i in range(model.ngeom):
        group, collides = (
            int(model.geom_group[i]),
            model.geom_contype[i] or model.geom_conaffinity[i],
        )
        if urdf and visuals and (group != 1 or collides):
            continue
        if not urdf and group > 2:
            continue
        if model.geom_rgba[i][3] == 0 and model.geom_matid[i] < 0:
            continue  # an invisible site-like geom
        keep.append(i)
    meshes: dict[int, int] = {}
    stls: list[bytes] = []
    geoms = []
    for i in keep:
        gtype = mujoco.mjtGeom(int(model.geom_type[i]))
        if gtype not in _PRIMITIVES:
            raise ValueError(
                f"{p}: geom {i} is a {gtype.name[len('mjGEOM_') :].lower()}; a robot's drawn "
                f"geoms must be one of {', '.join(_PRIMITIVES.values())}"
            )
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, data.geom_xmat[i])
        colour = model.geom_rgba[i]
        if model.geom_matid[i] >= 0:
            colour = model.mat_rgba[model.geom_matid[i]]
        mesh = -1
        if gtype == mujoco.mjtGeom.mjGEOM_MESH:
            m = int(model.geom_dataid[i])
            if m not in meshes:
                meshes[m] = len(stls)
                stls.append(_mesh_stl(model, m))
            mesh = meshes[m]
        geoms.append(
            BodyGeom(
                type=_PRIMITIVES[gtype],
                size=tuple(float(v) for v in model.geom_size[i]),
                pos=tuple(float(v) for v in data.geom_xpos[i]),
                quat=tuple(float(v) for v in quat),
                rgba=tuple(float(v) for v in colour),
                mesh=mesh,
            )
        )
    if not geoms:
        raise ValueError(f"{p}: the robot model has no geoms to draw")
    return BodyModel(tuple(geoms), tuple(stls))


def _mesh_stl(model: mujoco.MjModel, m: int) -> bytes:
    """Mesh ``m`` of a compiled model (in its geom's frame) as binary STL."""
    v0, nv = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
    f0, nf = int(model.mesh_faceadr[m]), int(model.mesh_facenum[m])
    verts = model.mesh_vert[v0 : v0 + nv]
    faces = model.mesh_face[f0 : f0 + nf]
    tri = verts[faces].astype("<f4")  # (nf, 3, 3)
    records = np.zeros((nf, 12), "<f4")
    records[:, 3:] = tri.reshape(nf, 9)
    packed = np.zeros(nf, dtype=[("r", "<f4", (12,)), ("attr", "<u2")])
    packed["r"] = records
    return bytes(80) + struct.pack("<I", nf) + packed.tobytes()


def _urdf_for_mujoco(path: Path) -> tuple[str, bool]:
    """A URDF's text with its mesh names made absolute and MuJoCo told to keep the visual
    geoms; and whether it has any ``<visual>``."""
    root = ET.parse(path).getroot()
    if root.tag != "robot":
        raise ValueError(f"the root element is <{root.tag}>, a URDF's is <robot>")
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        mesh.set("filename", str(_resolve_mesh(path, name)))
    ext = root.find("mujoco")
    if ext is None:
        ext = ET.SubElement(root, "mujoco")
    compiler = ext.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(ext, "compiler")
    compiler.set("discardvisual", "false")
    compiler.set("strippath", "false")
    return ET.tostring(root, encoding="unicode"), root.find(".//visual") is not None


def _resolve_mesh(urdf: Path, name: str) -> Path:
    """A URDF mesh name as a file: ``package://PKG/rest`` is ``rest`` under the URDF's folder
    or one of its parents; a relative path is read from the URDF's folder."""
    folder = urdf.resolve().parent
    if name.startswith("file://"):
        name = name[len("file://") :]
    if name.startswith("package://"):
        rest = name[len("package://") :].split("/", 1)[-1]
        for base in (folder, *folder.parents):
            if (base / rest).is_file():
                return base / rest
        raise ValueError(f"{urdf}: mesh {name!r}: no {rest} under {folder} or its parents")
    p = Path(name)
    p = p if p.is_absolute() else folder / p
    if not p.is_file():
        raise ValueError(f"{urdf}: mesh {name!r}: no such file {p}")
    return p
