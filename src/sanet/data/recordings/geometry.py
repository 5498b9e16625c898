"""Boxes, masks and visibility of recorded robots from their poses, the camera and the depth.

A recording has no renderer to say which pixels a robot covers, so each robot is given
a 3D **extent** (:class:`Extent`): a vertical cylinder standing on its pose for ground
robots, or a box about its pose for an end effector. Per frame the extent's surface
points are projected through the camera (:meth:`CameraInfo.project`); their convex hull
is the robot's silhouette, clipped to the image. A silhouette pixel is **occluded** when
the measured depth there is valid and nearer than the extent's nearest point by more
than a margin (5 cm plus three standard deviations of a Kinect's quadratic depth noise);
overlapping robots are resolved nearest first, like the simulator's instance masks. Then,
as in the simulated sets,

* ``visible`` = unoccluded silhouette pixels / silhouette pixels inside the image (0 for
  a robot outside the view, behind the camera, or entirely behind the depth surface);
* the box is the bounding rectangle of the robot's unoccluded pixels (``-1`` if none);
* the instance mask holds ``k + 1`` on robot ``k``'s unoccluded pixels.

The silhouette of the extent is a little larger than the robot (a cylinder around a
TurtleBot's posts and plates), so background seen between its parts counts as the robot.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import cv2
import numpy as np

from sanet.data.format import CameraInfo, instance_box
from sanet.robots import task_robot
from sanet.tasks.spec import TaskSpec

NEAR = 0.05  # m: extents reaching nearer than this to the camera plane are not measured


@dataclass(frozen=True)
class Extent:
    """The volume a robot fills relative to its pose, as convex parts.

    ``shape="cylinder"``: ``size = (r1, h1, r2, h2, ...)``, a stack of vertical cylinders
    centred on the pose's x, y: part ``i`` has radius ``r_i`` and reaches from ``h_{i-1}``
    (0 for the first) to ``h_i`` above the pose's height (ground robots; their rotation
    does not matter). ``shape="box"``: ``size = (sx, sy, sz)``, a box centred on the pose,
    along its axes.
    """

    shape: str
    size: tuple[float, ...]

    def __post_init__(self) -> None:
        if self.shape not in ("cylinder", "box"):
            raise ValueError(f"extent shape must be 'cylinder' or 'box', got {self.shape!r}")
        s = self.size
        if self.shape == "box" and (len(s) != 3 or any(not v > 0 for v in s)):
            raise ValueError(f"a box extent needs 3 positive sizes (sx,sy,sz), got {s}")
        if self.shape == "cylinder":
            tops = s[1::2]
            if (
                len(s) < 2
                or len(s) % 2
                or any(not v > 0 for v in s)
                or list(tops) != sorted(set(tops))
            ):
                raise ValueError(
                    "a cylinder extent needs radius,height pairs with positive sizes and "
                    f"increasing heights (r1,h1[,r2,h2...]), got {s}"
                )

    def parts(self, T_world_pose: np.ndarray) -> list[np.ndarray]:
        """Surface points ``(N, 3)`` in the world of each convex part."""
        T = np.asarray(T_world_pose, dtype=np.float64)
        if self.shape == "box":
            corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
            return [(corners * np.asarray(self.size) / 2) @ T[:3, :3].T + T[:3, 3]]
        a = np.linspace(0, 2 * np.pi, 32, endpoint=False)
        unit = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], 1)
        out, bottom = [], 0.0
        for r, top in zip(self.size[0::2], self.size[1::2], strict=True):
            ring = unit * [r, r, 0]
            out.append(np.concatenate([ring + [0, 0, bottom], ring + [0, 0, top]]) + T[:3, 3])
            bottom = top
        return out

    def to_dict(self) -> dict:
        return {"shape": self.shape, "size": list(self.size)}


def parse_extent(text: str) -> Extent:
    """``"cylinder:R,H[,R2,H2...]"`` or ``"box:SX,SY,SZ"`` (metres) -> :class:`Extent`."""
    shape, _, sizes = text.partition(":")
    try:
        size = tuple(float(v) for v in sizes.split(","))
    except ValueError:
        raise ValueError(
            f"extent must look like cylinder:R,H[,R2,H2...] or box:SX,SY,SZ (metres), got {text!r}"
        ) from None
    return Extent(shape, size)


def extent_for(task: TaskSpec, override: Extent | None = None) -> Extent:
    """The robots' extent: ``override`` (the importer's ``--extent`` or ``--robot``), else
    the task's ``extra["extent"]``, else the robot file of a built-in task's world."""
    if override is not None:
        return override
    if "extent" in task.extra:
        e = task.extra["extent"]
        return Extent(e["shape"], tuple(e["size"]))
    robot = task_robot(task.name)  # a built-in task: its world's robot file
    if robot is not None:
        return parse_extent(robot.extent)
    raise ValueError(
        f"task {task.name!r} has no robot extent: give one (cylinder:R,H or box:SX,SY,SZ)"
    )


def occlusion_margin(z: float) -> float:
    """Depth (m) by which a surface must be nearer than a robot to occlude it."""
    return 0.05 + 3 * (0.0012 + 0.0019 * z * z)


def _silhouette(cam: CameraInfo, parts: list[np.ndarray]):
    """Pixel rectangle, filled silhouette inside it and camera-depth range of an extent; None
    if it misses the image or reaches past the camera plane."""
    with np.errstate(divide="ignore", invalid="ignore"):  # points on the camera plane
        proj = [cam.project(p) for p in parts]
    z = np.concatenate([pz for _, pz in proj])
    if np.any(z <= NEAR):
        return None
    fixed = [np.round(np.clip(uv, -1e5, 1e5) * 16).astype(np.int32) for uv, _ in proj]  # 4 bits
    allp = np.concatenate(fixed)
    x0, y0 = np.floor(allp.min(0) / 16).astype(int)
    x1, y1 = np.ceil(allp.max(0) / 16).astype(int) + 1
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, cam.width), min(y1, cam.height)
    if x0 >= x1 or y0 >= y1:
        return None
    sil = np.zeros((y1 - y0, x1 - x0), np.uint8)
    for pts in fixed:
        hull = cv2.convexHull(pts) - np.int32([x0 * 16, y0 * 16])
        cv2.fillConvexPoly(sil, hull, 1, cv2.LINE_8, shift=4)
    if not sil.any():
        return None
    return (x0, y0, x1, y1), sil.astype(bool), float(z.min()), float(z.max())


def measure(
    cam: CameraInfo, depth_mm: np.ndarray, poses: list[np.ndarray | None], extent: Extent
) -> tuple[np.ndarray, list[dict]]:
    """Instance mask ``(H, W)`` uint8 and per robot its box and visible fraction (module doc).

    Where silhouettes overlap, the nearer robot takes the pixel unless the measured depth
    lies behind it (then the view passes it, and the pixel is the farther robot's).
    """
    h, w = cam.height, cam.width
    mask = np.zeros((h, w), np.uint8)
    sil_px = np.zeros(len(poses), np.int64)
    found = []
    for k, T in enumerate(poses):
        if T is None:
            continue
        s = _silhouette(cam, extent.parts(T))
        if s is not None:
            found.append((k, *s))
            sil_px[k] = int(s[1].sum())
    for k, (x0, y0, x1, y1), sil, zmin, zmax in sorted(found, key=lambda r: -r[3]):  # far first
        d = depth_mm[y0:y1, x0:x1].astype(np.float32) / 1000.0
        valid = d > 0
        front = valid & (d < zmin - occlusion_margin(zmin))  # something nearer covers it
        behind = valid & (d > zmax + occlusion_margin(zmax))  # the view passes this robot
        region = mask[y0:y1, x0:x1]
        take = sil & ~front & ~(behind & (region > 0))
        region[take] = k + 1
    rows = []
    for k in range(len(poses)):
        (x1, y1, x2, y2), n = instance_box(mask, k)
        visible = n / sil_px[k] if n else 0.0
        rows.append({"x1": x1, "y1": y1, "x2": x2, "y2": y2, "visible": visible})
    return mask, rows


# -- the observer and orientations ---------------------------------------------------------
def observer_cell_of(task: TaskSpec, T_world_camera: np.ndarray) -> list[int]:
    """The grid cell nearest to the camera (clamped to the grid on each axis)."""
    p = np.asarray(T_world_camera, dtype=np.float64)[: task.ndim, 3]
    idx = np.floor((p - np.asarray(task.origin)) / np.asarray(task.cell_size)).astype(int)
    return np.clip(idx, 0, np.asarray(task.grid_shape) - 1).tolist()


_POINT = re.compile(r"^point([+-])([xyz])$")


def pointing_classes(task: TaskSpec, R: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Orientation class of a cartesian task per rotation ``(N, 3, 3)``: the signed world axis
    nearest to ``R @ axis`` (the tool's pointing direction), among the task's ``point±a`` names
    (ties go to the lower axis, x before y before z, as in the simulated sets)."""
    index = {}
    for i, name in enumerate(task.orientations):
        m = _POINT.match(name)
        if m is None:
            raise ValueError(
                f"task {task.name!r}: orientation {name!r} is not a pointing direction "
                "('point+x' ... 'point-z'); its classes cannot be derived from a pose"
            )
        index["xyz".index(m.group(2)) * 2 + (m.group(1) == "-")] = i
    d = np.asarray(R, dtype=np.float64) @ np.asarray(axis, dtype=np.float64)
    ax = np.argmax(np.round(np.abs(d), 9), axis=-1)
    neg = np.take_along_axis(d, ax[..., None], -1)[..., 0] < 0
    key = 2 * ax + neg
    missing = set(key.tolist()) - set(index)
    if missing:
        raise ValueError(
            f"task {task.name!r} has no orientation class for direction keys {missing}"
        )
    return np.array([index[k] for k in key.tolist()], dtype=np.int64)
