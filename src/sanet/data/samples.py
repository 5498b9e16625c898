"""From recorded frames to SA-Net inputs: one piece shared by training, evaluation and inference.

A *sample* is one expert at one frame ``t``: the full RGB-D frame at ``t`` (other
experts masked out with the background) for the coordinate stream, and the buffered
crops of frames ``t-2, t-1, t`` around the expert's box at ``t`` for the orientation
and action streams. :func:`build_sample` makes one from raw frames; it is what the
data set cache, ``sanet predict`` and the live pipeline all call.

Arrays are kept compact (uint8 RGB, uint16 depth in mm) until :func:`to_tensors`,
which gives the network's float inputs: RGB in ``[0, 1]``, depth in metres divided by
``max_depth`` with 0 = invalid.

With ``SampleConfig.calibrated`` (the ``sanet+`` recogniser), a sample also carries what
the camera calibration tells (see :mod:`sanet.data.geometry`): a foreground channel for
the frame and the crops, per-frame box geometry, the effective intrinsics of the resized
frame and crops, and the camera pose.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import cv2
import numpy as np

from sanet.data.format import CameraInfo
from sanet.data.geometry import (
    DEPTH_RESOLUTION,
    GeometryConfig,
    box_geometry,
    camera_pose,
    crop_flow,
    depth_gate,
    foreground,
    resized_intrinsics,
)
from sanet.detection.crop import (
    Box,
    CropConfig,
    buffered_box,
    crop_sequence,
    mask_others,
    resize_depth,
)
from sanet.settings import from_dict
from sanet.tasks.spec import TaskSpec

if TYPE_CHECKING:
    import torch


@dataclass(frozen=True)
class SampleConfig:
    """How samples are cut from frames.

    Attributes:
        frame_size: (H, W) of the full frame given to the coordinate stream.
        crop: the buffered crop (factor, margin, output size (H, W)).
        num_frames: frames per sequence (t-2, t-1, t).
        max_depth: metres mapped to 1.0 in the depth channel.
        min_visible: experts less visible than this (fraction of their pixels) are not samples.
        use_detection: if False, the "crops" are the whole (masked) frames resized to the crop
            size (the paper's "without object detection" ablation).
        mask_others: paint other experts with the background (paper Section 3.5).
        mask_by_depth: where another expert's box overlaps this expert's, keep the
            foreground pixels nearer in depth to this expert than to the other (see
            :func:`~sanet.detection.crop.mask_others`): the paper's masking paints the
            whole box, and so erases the expert's own pixels in the overlap. Off (the paper's
            masking) unless the run config sets it; sample configs written before it
            existed read back without it.
        boxes: which boxes cut the crops: ``"gt"`` (the labels' boxes), ``"mog2"``
            (background subtraction) or the folder of a trained detector (see
            :func:`sanet.detection.source.box_source`); train on what inference will see.
        calibrated: also cut the calibrated inputs of ``sanet+`` (needs the camera).
        geometry: how (see :class:`GeometryConfig`); ``None``: the task's defaults.
        depth_resolution: the depth camera's depth step at 1 m (m, >= 0); at depth ``z`` it
            is ``depth_resolution * z**2`` (a stereo or structured-light camera's
            disparity step). The calibrated foreground takes by depth only pixels nearer
            than the background by more than the larger of this step at the background's
            depth and ``geometry.depth_threshold`` (0: the fixed threshold alone). Sample
            configs written before it existed read back with 0.
    """

    # version 0 -> 1: a calibrated config without ``depth_resolution`` keeps the foreground
    # it was made with
    MIGRATIONS: ClassVar[tuple] = (
        lambda d: {"depth_resolution": 0.0 if d.get("calibrated") else DEPTH_RESOLUTION, **d},
    )

    frame_size: tuple[int, int] = (240, 320)
    crop: CropConfig = field(default_factory=CropConfig)
    num_frames: int = 3
    max_depth: float = 8.0
    min_visible: float = 0.25
    use_detection: bool = True
    mask_others: bool = True
    mask_by_depth: bool = False
    boxes: str = "gt"
    calibrated: bool = False
    geometry: GeometryConfig | None = None
    depth_resolution: float = DEPTH_RESOLUTION

    def __post_init__(self) -> None:
        if len(self.frame_size) != 2 or min(self.frame_size) < 8:
            raise ValueError(f"frame_size must be (H, W) of at least 8 px, got {self.frame_size}")
        if self.num_frames < 1:
            raise ValueError(f"num_frames must be >= 1, got {self.num_frames}")
        if self.max_depth <= 0:
            raise ValueError(f"max_depth must be positive, got {self.max_depth}")
        if not 0.0 <= self.min_visible <= 1.0:
            raise ValueError(f"min_visible must be in [0, 1], got {self.min_visible}")
        if self.depth_resolution < 0:
            raise ValueError(f"depth_resolution must be >= 0 m, got {self.depth_resolution}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SampleConfig:
        return from_dict(cls, d)

    def geometry_for(self, task: TaskSpec) -> GeometryConfig:
        return self.geometry or GeometryConfig.for_task(task)


Frame = tuple[np.ndarray, np.ndarray]  # (rgb (H, W, 3) uint8, depth (H, W) uint16 mm)


def build_sample(
    frames: list[Frame],
    box: Box,
    others: list[list[Box]],
    background: Frame | None,
    cfg: SampleConfig,
    camera: CameraInfo | None = None,
    task: TaskSpec | None = None,
) -> dict[str, np.ndarray]:
    """One expert's inputs from the frames ``t-2 .. t``.

    Args:
        frames: ``cfg.num_frames`` raw frames, oldest first.
        box: the expert's box in the last frame (x1, y1, x2, y2).
        others: for each frame, the boxes of the other experts (to be masked).
        background: the scene without experts, needed when masking others (and for the
            foreground channel of calibrated samples).
        camera, task: the calibration and the task, needed when ``cfg.calibrated``.

    Returns compact arrays: ``frame_rgb (H, W, 3) uint8``, ``frame_depth (H, W) uint16``,
    ``crop_rgb (T, h, w, 3) uint8``, ``crop_depth (T, h, w) uint16``; calibrated samples
    add ``frame_fg (H, W) uint8``, ``crop_fg (T, h, w) uint8``, ``geometry (T, G)``,
    ``frame_K (4,)``, ``crop_K (4,)`` and ``pose (3, 4)`` float32.
    """
    if len(frames) != cfg.num_frames or len(others) != len(frames):
        raise ValueError(
            f"need {cfg.num_frames} frames and as many box lists, got {len(frames)} and {len(others)}"
        )
    if cfg.mask_others and any(len(o) for o in others):
        if background is None:
            raise ValueError("masking other experts needs a background image")
        own = box if cfg.mask_by_depth else None
        frames = [
            mask_others(rgb, depth, o, background, own)
            for (rgb, depth), o in zip(frames, others, strict=True)
        ]
    h, w = cfg.frame_size
    rgb_t, depth_t = frames[-1]
    frame_rgb = cv2.resize(rgb_t, (w, h), interpolation=cv2.INTER_AREA)
    frame_depth = resize_depth(depth_t, (h, w))
    if cfg.use_detection:
        crop_rgb, crop_depth = crop_sequence(frames, box, cfg.crop)
    else:
        ch, cw = cfg.crop.out_size
        crop_rgb = np.stack(
            [cv2.resize(f[0], (cw, ch), interpolation=cv2.INTER_AREA) for f in frames]
        )
        crop_depth = np.stack([resize_depth(f[1], (ch, cw)) for f in frames])
    out = {
        "frame_rgb": frame_rgb,
        "frame_depth": np.rint(frame_depth).astype(np.uint16),
        "crop_rgb": crop_rgb,
        "crop_depth": np.rint(crop_depth).astype(np.uint16),
    }
    if cfg.calibrated:
        out.update(calibrated_arrays(frames, box, background, cfg, camera, task, crop_rgb))
    return out


def calibrated_arrays(
    frames: list[Frame],
    box: Box,
    background: Frame | None,
    cfg: SampleConfig,
    camera: CameraInfo | None,
    task: TaskSpec | None,
    crop_rgb: np.ndarray,
) -> dict[str, np.ndarray]:
    """The calibrated part of a sample (see :func:`build_sample`); ``crop_rgb`` are the
    sample's resized crops (the foreground's optical flow is measured on them)."""
    if camera is None or task is None:
        raise ValueError(
            "a calibrated (sanet+) sample needs the camera calibration (camera.json: intrinsics "
            "and T_world_camera) and the task"
        )
    if not cfg.use_detection:
        raise ValueError("calibrated samples need detection (crops around the expert's box)")
    geo = cfg.geometry_for(task)
    full = frames[-1][1].shape
    crop = buffered_box(box, full, cfg.crop.r, cfg.crop.c_min)
    masks = [
        depth_gate(
            foreground(rgb, depth, background, geo, cfg.depth_resolution),
            depth,
            crop,
            geo.depth_gate,
        )
        for rgb, depth in frames
    ]
    h, w = cfg.frame_size
    ch, cw = cfg.crop.out_size
    x1, y1, x2, y2 = crop

    def shrink(m: np.ndarray, size: tuple[int, int]) -> np.ndarray:
        return cv2.resize(m.astype(np.float32), size[::-1], interpolation=cv2.INTER_AREA) >= 0.5

    crop_fg = np.stack([shrink(m[y1:y2, x1:x2], (ch, cw)) for m in masks]).astype(np.uint8)
    geometry = box_geometry(frames, masks, crop, camera, geo)
    geometry[:, -3:] = crop_flow(crop_rgb, crop_fg)
    return {
        "frame_fg": shrink(masks[-1], (h, w)).astype(np.uint8),
        "crop_fg": crop_fg,
        "geometry": geometry,
        "frame_K": resized_intrinsics(camera, (0, 0, full[1], full[0]), (h, w)),
        "crop_K": resized_intrinsics(camera, crop, (ch, cw)),
        "pose": camera_pose(camera),
    }


CALIBRATED_INPUTS = ("geometry", "frame_K", "crop_K", "pose")


def to_arrays(sample: dict[str, np.ndarray], max_depth: float) -> dict[str, np.ndarray]:
    """The network inputs of one compact sample (or a batch), as float32 numpy arrays.

    The one place where compact samples become the model's named inputs
    (``SANet.input_names``): ``frame (..., 4, H, W)`` and ``crops (..., T, 4, h, w)``
    (RGB-D; a fifth, foreground channel for calibrated samples, which also give
    ``geometry``, ``frame_K``, ``crop_K`` and ``pose``). ONNX Runtime is fed these
    directly (no torch in the process); :func:`to_tensors` wraps them for PyTorch.
    """
    scale = np.float32(1.0 / (max_depth * 1000.0))  # mm -> fraction of max_depth
    calibrated = "frame_fg" in sample

    def rgbd(rgb: np.ndarray, depth: np.ndarray, fg: np.ndarray | None) -> np.ndarray:
        # written into one (..., C, H, W) array: no per-channel temporaries or concatenation
        out = np.empty((*depth.shape[:-2], 4 + (fg is not None), *depth.shape[-2:]), np.float32)
        np.divide(np.moveaxis(rgb, -1, -3), np.float32(255.0), out=out[..., :3, :, :])
        d = out[..., 3, :, :]
        np.multiply(depth, scale, out=d, dtype=np.float32)
        np.clip(d, 0.0, 1.0, out=d)
        if fg is not None:
            out[..., 4, :, :] = fg
        return out

    out = {
        "frame": rgbd(
            sample["frame_rgb"], sample["frame_depth"], sample["frame_fg"] if calibrated else None
        ),
        "crops": rgbd(
            sample["crop_rgb"], sample["crop_depth"], sample["crop_fg"] if calibrated else None
        ),
    }
    if calibrated:
        for k in CALIBRATED_INPUTS:
            out[k] = np.ascontiguousarray(sample[k], dtype=np.float32)
    return out


def to_tensors(sample: dict[str, np.ndarray], max_depth: float) -> dict[str, torch.Tensor]:
    """Network inputs of one compact sample (or a batch of them, leading dims kept).

    Returns the model's inputs by name (``SANet.input_names``): ``frame (..., 4, H, W)``
    and ``crops (..., T, 4, h, w)`` float32, made by :func:`to_arrays`. Every caller passes
    them on as ``model(**inputs)``, so a model variant with more inputs needs no caller changes.
    """
    import torch  # here, so that the ONNX Runtime path never loads torch (~600 MB RSS)

    return {k: torch.from_numpy(v) for k, v in to_arrays(sample, max_depth).items()}
