"""Calibrated geometry of a sample: what an observer with a calibrated RGB-D camera knows.

Every episode (and every live stream) comes with its camera's intrinsics and
``T_world_camera`` (``camera.json``). The paper's network ignores them; the ``sanet+``
recogniser is given them, as inputs computed here from the frames, the expert's box,
the stored background and the calibration (no learning, no labels):

* **Foreground** (:func:`foreground`): pixels nearer than the background by more than
  ``depth_threshold`` (an expert occludes the background; it is never behind it), and,
  where the frame or the background has no depth reading, whose colour differs by more
  than ``colour_threshold``. Inside the expert's box, :func:`depth_gate` then keeps the
  pixels within ``depth_gate`` metres of their own median depth (the expert is one
  compact object; what the depth noise lets through lies metres behind it). One
  ``uint8`` channel beside RGB-D for the frame and the crops.
* **Box geometry** (:func:`box_geometry`), per frame ``t-2, t-1, t``: the central world
  point (per-axis trimmed mean, ``point_estimate``) of the expert's foreground pixels in
  its (buffered) box, back-projected through
  the intrinsics and ``T_world_camera`` (:func:`back_project`), the same point pushed
  ``surface_offset`` further along the horizontal viewing ray (the depth camera sees the
  near surface, the label is the robot's centre), the box's floor contact point (the ray
  through the bottom centre of the box meets the floor ``z = floor_z``: it needs no depth,
  so it still works beyond the sensor's range), and validity and size terms. Positions are
  world metres; the network converts them to grid units with its task.
* **Effective intrinsics** (:func:`resized_intrinsics`) of the resized frame and of the
  resized crop, so the network can back-project every input pixel itself
  (:class:`sanet.model.geometry.WorldCoordinates`).

Sampling a moving observer is out of scope: the camera pose is per episode.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar

import cv2
import numpy as np

from sanet.data.format import CameraInfo
from sanet.layout import GEOMETRY_FEATURES, NUM_GEOMETRY
from sanet.robots import RobotSpec, default_ground_robot
from sanet.settings import from_dict
from sanet.tasks.spec import TaskSpec

POINT_ESTIMATES = ("median", "trimmed_mean")
#: the simulated depth camera's depth step at 1 m (m): one 0.125 px disparity step at its
#: 589 px focal length and 7.5 cm baseline is 0.0028 z**2 m (``SampleConfig.depth_resolution``)
DEPTH_RESOLUTION = 0.003


@dataclass(frozen=True)
class GeometryConfig:
    """How calibrated inputs are cut from frames.

    Attributes:
        depth_threshold: metres by which a pixel must be nearer than the background to be
            foreground.
        colour_threshold: sum of absolute RGB differences (0-765) from the background for
            pixels without a depth reading (in the frame or in the background) to be
            foreground.
        nearer_only: count by depth only pixels *nearer* than the background, and judge
            pixels whose background has no depth by colour. ``False``: any depth difference,
            and any reading where the background has none, is foreground (at the hallway's
            far end the quantised depth's noise and the background's holes then put a third
            of a box's foreground pixels metres behind the robot; see
            ``docs/design/foreground.md``).
        depth_gate: half-width (m, >= 0) of the depth band about the median depth of the
            box's foreground pixels that :func:`depth_gate` keeps (about the expert's size:
            five sixths of the robot's diameter, :meth:`for_ground_robot`; 0: off).
        surface_offset: metres (>= 0) added along the horizontal viewing ray to the
            central foreground point (half the robot's radius, :meth:`for_ground_robot`; the
            default is the default ground robot's, :func:`~sanet.robots.default_ground_robot`).
            With the depth-gated foreground, the point lands in the right cell most often at
            0.44-0.56 of the radius on the patrol development set.
        floor_z: world height of the floor for the floor-contact estimate, ``None`` when
            the expert does not stand on a floor (an arm's end effector).
        min_pixels: foreground pixels (>= 1) needed for a central point.
        point_estimate: how the box's foreground points become one point per axis:
            ``"median"`` or ``"trimmed_mean"`` (the mean of the middle half, the default).
            The depth is quantised in disparity steps that grow with the square of the
            distance (16 cm at 7 m), so the median snaps to one step; the trimmed mean of
            many noisy pixels falls between steps.
    """

    # version 0 -> 1: a stored config without ``nearer_only`` and ``depth_gate`` keeps the
    # foreground (and the offset) it was made with, one without ``point_estimate`` the median
    MIGRATIONS: ClassVar[tuple] = (
        lambda d: {
            "nearer_only": False,
            "depth_gate": 0.0,
            "surface_offset": 0.12,
            "point_estimate": "median",
            **d,
        },
    )

    depth_threshold: float = 0.08
    colour_threshold: float = 60.0
    surface_offset: float = field(default_factory=lambda: _surface_offset(default_ground_robot()))
    floor_z: float | None = 0.0
    min_pixels: int = 4
    nearer_only: bool = True
    depth_gate: float = field(default_factory=lambda: _depth_gate(default_ground_robot()))
    point_estimate: str = "trimmed_mean"

    def __post_init__(self) -> None:
        if self.depth_threshold <= 0 or self.colour_threshold <= 0:
            raise ValueError("depth_threshold and colour_threshold must be positive")
        if self.surface_offset < 0 or self.min_pixels < 1:
            raise ValueError("surface_offset must be >= 0 and min_pixels >= 1")
        if self.point_estimate not in POINT_ESTIMATES:
            raise ValueError(
                f"point_estimate must be one of {POINT_ESTIMATES}, got {self.point_estimate!r}"
            )
        if self.depth_gate < 0:
            raise ValueError(f"depth_gate must be >= 0 m (0: off), got {self.depth_gate}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GeometryConfig:
        """Read a stored config (:func:`sanet.settings.from_dict`, through ``MIGRATIONS``)."""
        return from_dict(cls, d)

    @classmethod
    def for_task(cls, task: TaskSpec, robot: Any = None) -> GeometryConfig:
        """Defaults per task: ground robots stand on the floor (:meth:`for_ground_robot`), an
        end effector does not (an arm reaches about 0.5 m from its base)."""
        if not task.motion_model.on_floor:
            return cls(surface_offset=0.0, floor_z=None, depth_gate=0.5)
        return cls.for_ground_robot(robot)

    @classmethod
    def for_ground_robot(cls, robot: Any = None) -> GeometryConfig:
        """A ground robot's defaults: its :class:`~sanet.robots.RobotSpec` sets the two
        lengths that follow its size, the surface offset (half its radius) and the depth
        gate (five sixths of its diameter); without one, the default ground robot's."""
        if robot is None:
            return cls()
        return cls(surface_offset=_surface_offset(robot), depth_gate=_depth_gate(robot))


def _surface_offset(robot: RobotSpec) -> float:
    return round(robot.radius / 2, 3)


def _depth_gate(robot: RobotSpec) -> float:
    return round(robot.radius * 5 / 3, 3)


def foreground(
    rgb: np.ndarray,
    depth_mm: np.ndarray,
    background: tuple[np.ndarray, np.ndarray] | None,
    cfg: GeometryConfig,
    depth_resolution: float = 0.0,
) -> np.ndarray:
    """``uint8`` mask (1 = foreground) of a frame against the background (all ones without
    one); the rule is ``cfg.nearer_only``'s (see :class:`GeometryConfig`), the depth
    threshold at each pixel the larger of ``cfg.depth_threshold`` and the camera's depth
    step at the background's depth, ``depth_resolution * z**2`` (m; 0: none)."""
    if background is None:
        return np.ones(depth_mm.shape, np.uint8)
    bg_rgb, bg_depth = background
    d, b = depth_mm, bg_depth
    if d.dtype != b.dtype or d.dtype not in (np.uint16, np.float32):
        d, b = d.astype(np.float32), b.astype(np.float32)
    thr: float | np.ndarray = 1000.0 * cfg.depth_threshold
    if depth_resolution > 0:  # the step at the background's depth, in mm, per pixel
        z = b.astype(np.float32)
        thr = np.maximum(thr, (depth_resolution * 1e-3) * z * z).astype(b.dtype)
    # cv2.absdiff/subtract and channel adds instead of int16 casts and a sum over the last
    # axis: the same mask, ~7x faster (it runs on three full frames per live sample)
    if cfg.nearer_only:
        by_depth = (d > 0) & (cv2.subtract(b, d) > thr)  # saturates at 0 for uint16
        by_colour = (d == 0) | (b == 0)
    else:
        by_depth = (d > 0) & ((b == 0) | (cv2.absdiff(d, b) > thr))
        by_colour = d == 0
    if rgb.dtype == bg_rgb.dtype == np.uint8:
        diff = cv2.absdiff(rgb, bg_rgb)
        colour = diff[..., 0].astype(np.uint16)
        colour += diff[..., 1]
        colour += diff[..., 2]
    else:
        colour = np.abs(rgb.astype(np.float32) - bg_rgb.astype(np.float32)).sum(-1)
    return (by_depth | (by_colour & (colour > cfg.colour_threshold))).astype(np.uint8)


def depth_gate(
    mask: np.ndarray, depth_mm: np.ndarray, box: tuple[int, int, int, int], width: float
) -> np.ndarray:
    """``mask`` with the foreground pixels of ``box`` farther than ``width`` metres from
    their median depth dropped (the median taken again over the kept pixels, three times;
    pixels without depth are kept). A copy; the mask outside the box is unchanged."""
    out = mask.copy()
    if width <= 0:
        return out
    x1, y1, x2, y2 = (int(v) for v in box)
    m, d = out[y1:y2, x1:x2], depth_mm[y1:y2, x1:x2]
    vv, uu = np.nonzero((m > 0) & (d > 0))
    if len(vv) == 0:
        return out
    z = d[vv, uu].astype(np.float32)
    keep = np.ones(len(z), bool)
    for _ in range(3):
        near = np.abs(z - np.median(z[keep])) < 1000.0 * width
        if not near.any():
            break
        keep = near
    m[vv[~keep], uu[~keep]] = 0
    return out


def back_project(
    camera: CameraInfo, u: np.ndarray, v: np.ndarray, depth_m: np.ndarray
) -> np.ndarray:
    """World points ``(N, 3)`` of pixels ``(u, v)`` with z-depth ``depth_m`` (metres)."""
    T = np.asarray(camera.T_world_camera, dtype=np.float64)
    pc = np.stack(
        [(u - camera.cx) / camera.fx * depth_m, (v - camera.cy) / camera.fy * depth_m, depth_m], -1
    )
    return pc @ T[:3, :3].T + T[:3, 3]


def floor_contact(camera: CameraInfo, u: float, v: float, floor_z: float) -> np.ndarray | None:
    """Where the ray through pixel ``(u, v)`` meets the plane ``z = floor_z`` (None if never)."""
    T = np.asarray(camera.T_world_camera, dtype=np.float64)
    ray = T[:3, :3] @ np.array([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0])
    origin = T[:3, 3]
    if ray[2] >= -1e-6 or origin[2] <= floor_z:
        return None
    return origin + (floor_z - origin[2]) / ray[2] * ray


def box_geometry(
    frames: list[tuple[np.ndarray, np.ndarray]],
    masks: list[np.ndarray],
    box: tuple[int, int, int, int],
    camera: CameraInfo,
    cfg: GeometryConfig,
) -> np.ndarray:
    """``(T, NUM_GEOMETRY)`` float32 features of the expert in ``box`` in every frame.

    ``frames`` are the raw (masked) frames ``t-2 .. t`` at the camera's resolution,
    ``masks`` their foreground masks, ``box`` the buffered crop box (the same for every
    frame, as the crops).
    """
    h, w = frames[-1][1].shape
    if (camera.width, camera.height) != (w, h):
        raise ValueError(
            f"frames are {w}x{h} but the camera calibration is for {camera.width}x{camera.height}"
        )
    x1, y1, x2, y2 = (int(v) for v in box)
    cam_pos = np.asarray(camera.T_world_camera, dtype=np.float64)[:3, 3]
    out = np.zeros((len(frames), NUM_GEOMETRY), np.float32)
    feat = {n: i for i, n in enumerate(GEOMETRY_FEATURES)}
    area = max(1, (x2 - x1) * (y2 - y1))
    for t, ((_, depth), mask) in enumerate(zip(frames, masks, strict=True)):
        row = out[t]
        fg = mask[y1:y2, x1:x2] > 0
        d = depth[y1:y2, x1:x2]
        vv, uu = np.nonzero(fg & (d > 0))
        n_fg = int(fg.sum())
        row[feat["fg_frac"]] = n_fg / area
        row[feat["depth_frac"]] = len(vv) / max(1, n_fg)
        if len(vv) >= cfg.min_pixels:
            pts = back_project(camera, uu + x1, vv + y1, d[vv, uu] / 1000.0)
            raw = point_estimate(pts, cfg.point_estimate)
            ray = raw[:2] - cam_pos[:2]
            dist = float(np.linalg.norm(ray))
            pushed = raw.copy()
            if dist > 1e-6:
                pushed[:2] += cfg.surface_offset * ray / dist
            row[0:3] = pushed
            row[3:6] = raw
            row[feat["p_valid"]] = 1.0
            row[feat["range"]] = float(np.linalg.norm(raw - cam_pos)) / 8.0
        if cfg.floor_z is not None:
            hit = floor_contact(camera, (x1 + x2) / 2.0 - 0.5, y2 - 0.5, cfg.floor_z)
            if hit is not None:
                row[6:8] = hit[:2]
                row[feat["f_valid"]] = 1.0
        row[feat["bu"]], row[feat["bv"]] = (x1 + x2) / (2.0 * w), (y1 + y2) / (2.0 * h)
        row[feat["bw"]], row[feat["bh"]] = (x2 - x1) / w, (y2 - y1) / h
        row[feat["cx"] : feat["cz"] + 1] = cam_pos
    return out


def point_estimate(points: np.ndarray, how: str) -> np.ndarray:
    """One point from ``(N, 3)`` points: the per-axis median or trimmed mean (middle half)."""
    if how == "median":
        return np.median(points, axis=0)
    # the trimmed mean as scipy.stats.trim_mean computes it, without its per-call checks
    # (a third of the live path's geometry cost)
    n = len(points)
    lo = int(0.25 * n)
    part = np.partition(points, (lo, n - lo - 1), axis=0)
    return np.mean(part[lo : n - lo], axis=0)


def crop_flow(crops_rgb: np.ndarray, crops_fg: np.ndarray) -> np.ndarray:
    """``(T, 3)`` float32: the foreground's mean optical flow (u, v) and mean magnitude from
    each resized crop to the next (Farneback; crop pixels / 2; 0 for the first crop)."""
    out = np.zeros((len(crops_rgb), 3), np.float32)
    grey = [cv2.cvtColor(np.ascontiguousarray(c), cv2.COLOR_RGB2GRAY) for c in crops_rgb]
    for t in range(1, len(grey)):
        mask = crops_fg[t] > 0
        if mask.sum() < 4:
            continue
        flow = cv2.calcOpticalFlowFarneback(grey[t - 1], grey[t], None, 0.5, 2, 7, 3, 5, 1.1, 0)
        u, v = flow[..., 0][mask], flow[..., 1][mask]
        out[t] = (u.mean() / 2, v.mean() / 2, np.hypot(u, v).mean() / 2)
    return out


def resized_intrinsics(
    camera: CameraInfo, box: tuple[int, int, int, int], out_size: tuple[int, int]
) -> np.ndarray:
    """``(fx, fy, cx, cy)`` of the image that ``box`` (x1, y1, x2, y2) of the camera image
    becomes when resized to ``out_size = (H, W)`` (pixel centres kept aligned)."""
    x1, y1, x2, y2 = box
    sx, sy = out_size[1] / (x2 - x1), out_size[0] / (y2 - y1)
    return np.array(
        [
            camera.fx * sx,
            camera.fy * sy,
            (camera.cx + 0.5 - x1) * sx - 0.5,
            (camera.cy + 0.5 - y1) * sy - 0.5,
        ],
        np.float32,
    )


def camera_pose(camera: CameraInfo) -> np.ndarray:
    """``(3, 4)`` float32 rotation and translation (metres) of ``T_world_camera``."""
    return np.asarray(camera.T_world_camera, dtype=np.float32)[:3, :4].copy()
