"""A Kinect-360-like RGB-D camera: intrinsics, pose conventions and sensor realism.

The Kinect 360 has a 57 degree horizontal field of view at 640 x 480; the output
resolution is configurable and the intrinsics are scaled with it (square pixels), so a
320 x 240 image sees exactly what a 640 x 480 one sees.

Depth realism follows what is known of the structured-light sensor:

* valid range 0.5-8 m; closer, farther and "no return" pixels read 0 (invalid);
* depth comes from disparity measured in 1/8 pixel steps at the native focal length,
  so the quantisation step grows with the square of the distance;
* axial noise with standard deviation ``c0 + c2 (z - 0.4)^2`` metres
  (Nguyen, Izadi and Lovell, 2012: c0 = 1.2 mm, c2 = 1.9 mm / m^2);
* pixels at depth discontinuities often have no depth (the projector's shadow and
  the block matcher's failure at edges), and a few pixels drop out at random.

RGB realism: a per-episode exposure gain, a small per-frame flicker and Gaussian
pixel noise.

Pixel convention (OpenCV): the centre of pixel ``(u, v)`` is at integer coordinates,
so ``cx = (width - 1) / 2``. Camera axes in :class:`~sanet.data.format.CameraInfo`
are OpenCV's (x right, y down, z forward); MuJoCo cameras look along their -z with
y up, and :func:`mujoco_xyaxes` converts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class SensorConfig:
    """The camera model and its noise. Defaults: a Kinect 360 rendered at 320 x 240."""

    width: int = 320
    height: int = 240
    hfov_deg: float = 57.0
    native_width: int = 640  # resolution at which the disparity is measured
    depth_min: float = 0.5
    depth_max: float = 8.0
    baseline: float = 0.075  # projector-to-IR-camera distance (m)
    disparity_step: float = 0.125  # disparity quantum in native pixels
    noise_c0: float = 0.0012
    noise_c2: float = 0.0019
    edge_jump: float = 0.05  # relative depth jump that counts as an edge
    edge_dropout: float = 0.6  # probability that an edge pixel has no depth
    random_dropout: float = 0.002
    exposure_range: tuple[float, float] = (0.8, 1.2)  # per-episode gain
    exposure_flicker: float = 0.015  # per-frame gain std (relative)
    rgb_noise_std: float = 2.0  # 8-bit levels
    realism: bool = True  # False: exact depth and clean RGB (for debugging and tests)

    def __post_init__(self) -> None:
        if not (16 <= self.width <= 4096 and 16 <= self.height <= 4096):
            raise ValueError(f"image size must be 16..4096 pixels, got {self.width}x{self.height}")
        if not 10.0 <= self.hfov_deg <= 150.0:
            raise ValueError(f"hfov_deg must be 10..150 degrees, got {self.hfov_deg}")
        if not 0.0 < self.depth_min < self.depth_max:
            raise ValueError(
                f"need 0 < depth_min < depth_max, got {self.depth_min}, {self.depth_max}"
            )
        if self.depth_max > 65.0:
            raise ValueError("depth_max must be at most 65 m (uint16 millimetres)")
        if self.native_width < 1 or self.baseline <= 0 or self.disparity_step < 0:
            raise ValueError("native_width and baseline must be positive, disparity_step >= 0")
        if min(self.noise_c0, self.noise_c2, self.edge_jump, self.rgb_noise_std) < 0:
            raise ValueError("noise parameters must be >= 0")
        for name in ("edge_dropout", "random_dropout", "exposure_flicker"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        lo, hi = self.exposure_range
        if not 0.0 < lo <= hi:
            raise ValueError(f"exposure_range must be 0 < lo <= hi, got {self.exposure_range}")

    # -- intrinsics -------------------------------------------------------------------------
    @property
    def fx(self) -> float:
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view for square pixels (43.9 degrees for the Kinect's 4:3)."""
        return math.degrees(2.0 * math.atan((self.height / 2.0) / self.fx))

    def intrinsics(self) -> dict[str, float]:
        """``fx, fy, cx, cy, width, height`` in the OpenCV pixel convention."""
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fx,
            "cx": (self.width - 1) / 2.0,
            "cy": (self.height - 1) / 2.0,
        }

    @property
    def native_fx(self) -> float:
        return (self.native_width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)


# -- camera pose ----------------------------------------------------------------------------
def camera_rotation(yaw: float, tilt: float, roll: float = 0.0) -> np.ndarray:
    """World-from-camera rotation (OpenCV axes) of a camera at heading ``yaw``.

    ``tilt`` > 0 looks down, ``roll`` turns the image clockwise; all radians. The
    body frame has x forward, y left, z up; the camera's z is the body's forward.
    """
    cy, sy, ct, st, cr, sr = (
        math.cos(yaw),
        math.sin(yaw),
        math.cos(tilt),
        math.sin(tilt),
        math.cos(roll),
        math.sin(roll),
    )
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])  # positive tilt pitches x downward
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    body_from_cv = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], dtype=np.float64)
    return rz @ ry @ rx @ body_from_cv


def camera_pose(position: np.ndarray, yaw: float, tilt: float, roll: float = 0.0) -> np.ndarray:
    """4x4 ``T_world_camera`` with OpenCV camera axes."""
    T = np.eye(4)
    T[:3, :3] = camera_rotation(yaw, tilt, roll)
    T[:3, 3] = position
    return T


def mujoco_xyaxes(T_world_camera: np.ndarray) -> tuple[float, ...]:
    """MJCF ``xyaxes`` of a camera: MuJoCo's x is OpenCV's x, MuJoCo's y is OpenCV's -y."""
    R = np.asarray(T_world_camera)[:3, :3]
    return (*R[:, 0], *(-R[:, 1]))


# -- realism --------------------------------------------------------------------------------
def depth_noise_std(cfg: SensorConfig, z: np.ndarray) -> np.ndarray:
    """Axial noise (m) at depth ``z`` (m): grows with the square of the distance."""
    return cfg.noise_c0 + cfg.noise_c2 * (np.asarray(z) - 0.4) ** 2


def kinect_depth(cfg: SensorConfig, z: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Sensor depth (float32 m, 0 = invalid) from exact z-depth ``z`` (H, W) in metres."""
    z = np.asarray(z, dtype=np.float32)
    valid = (z >= cfg.depth_min) & (z <= cfg.depth_max)
    if not cfg.realism:
        return np.where(valid, z, 0.0).astype(np.float32)
    kernel = np.ones((3, 3), np.uint8)
    jump = cv2.dilate(z, kernel) - cv2.erode(z, kernel)
    edge = jump > cfg.edge_jump * z
    u = rng.random(z.shape, dtype=np.float32)  # one draw decides both kinds of dropout
    drop = (edge & (u < cfg.edge_dropout)) | (u >= 1.0 - cfg.random_dropout)
    noisy = z + rng.standard_normal(z.shape, dtype=np.float32) * depth_noise_std(cfg, z)
    if cfg.disparity_step > 0:
        bf = cfg.baseline * cfg.native_fx
        disparity = bf / np.maximum(noisy, 1e-3)
        disparity = np.maximum(np.rint(disparity / cfg.disparity_step), 1.0) * cfg.disparity_step
        noisy = bf / disparity
    ok = valid & ~drop & (noisy >= cfg.depth_min) & (noisy <= cfg.depth_max)
    return np.where(ok, noisy, 0.0).astype(np.float32)


def episode_exposure(cfg: SensorConfig, rng: np.random.Generator) -> float:
    """The per-episode exposure gain."""
    lo, hi = cfg.exposure_range
    return float(rng.uniform(lo, hi)) if cfg.realism else 1.0


def camera_rgb(
    cfg: SensorConfig, rgb: np.ndarray, gain: float, rng: np.random.Generator
) -> np.ndarray:
    """Sensor RGB (uint8) from a clean render: exposure gain, flicker and pixel noise."""
    if not cfg.realism:
        return rgb
    g = gain * (1.0 + cfg.exposure_flicker * float(rng.standard_normal()))
    noise = rng.standard_normal(rgb.shape, dtype=np.float32) * cfg.rgb_noise_std
    out = rgb.astype(np.float32) * g + noise
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)
