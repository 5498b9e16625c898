"""Buffered cropping and multi-expert masking (paper Sections 3.4 and 3.5).

* Buffered crop: each side of the detected box grows to
  ``size_after = r * size_before + c_min`` (``r = 1.1``, ``c_min = 10`` px by default),
  about the box centre, clamped to the image; the same box cuts frames ``t-2, t-1, t``,
  and each cut is resized to the network's crop size. Depth is resized so that valid
  and invalid (0) values are never blended: a valid-weighted area average, and pixels
  whose source region was mostly invalid stay invalid.
* Masking: to make one input per expert, the boxes of all other experts are replaced
  by the stored background image (RGB and depth); ``sanet+`` keeps the pixels of the
  other boxes that are at the expert's own depth (see :func:`mask_others`). Where no view
  of the empty scene exists (a live stream, an imported recording),
  :func:`median_background` makes one.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import partial

import cv2
import numpy as np

Box = tuple[int, int, int, int]  # x1, y1 inclusive; x2, y2 exclusive (pixels)


@dataclass(frozen=True)
class CropConfig:
    """The buffered crop: growth factor, minimum margin and output size (H, W)."""

    r: float = 1.1
    c_min: float = 10.0
    out_size: tuple[int, int] = (100, 150)

    def __post_init__(self) -> None:
        if self.r < 1.0:
            raise ValueError(f"crop factor r must be >= 1, got {self.r}")
        if self.c_min < 0:
            raise ValueError(f"c_min must be >= 0, got {self.c_min}")
        if len(self.out_size) != 2 or min(self.out_size) < 1:
            raise ValueError(f"out_size must be (H, W) with positive sizes, got {self.out_size}")


def buffered_box(
    box: Box | np.ndarray, image_size: tuple[int, int], r: float = 1.1, c_min: float = 10.0
) -> Box:
    """Grow ``box`` to ``r * size + c_min`` per side about its centre, clamped to ``image_size = (H, W)``.

    A box clamped at the border keeps the part inside the image (it is not shifted),
    so the expert stays where the detector put it. The result is never empty.
    """
    h, w = image_size
    x1, y1, x2, y2 = (float(v) for v in box)
    if x2 <= x1 or y2 <= y1:
        raise ValueError(f"empty box {tuple(box)}")
    cx, cy = (x1 + x2) / 2, (y1 + y2) / 2
    bw, bh = r * (x2 - x1) + c_min, r * (y2 - y1) + c_min
    nx1 = int(np.clip(np.floor(cx - bw / 2), 0, w - 1))
    ny1 = int(np.clip(np.floor(cy - bh / 2), 0, h - 1))
    nx2 = int(np.clip(np.ceil(cx + bw / 2), nx1 + 1, w))
    ny2 = int(np.clip(np.ceil(cy + bh / 2), ny1 + 1, h))
    return nx1, ny1, nx2, ny2


def resize_depth(
    depth: np.ndarray, out_size: tuple[int, int], min_valid: float = 0.5
) -> np.ndarray:
    """Resize a depth map (0 = invalid) without mixing valid values with invalid zeros.

    Each output pixel is the mean of the valid source values under it; where less than
    ``min_valid`` of the source area is valid, the output is 0 (invalid).
    """
    h, w = out_size
    d = depth.astype(np.float32)
    valid = (d > 0).astype(np.float32)
    interp = cv2.INTER_AREA if (h <= d.shape[0] and w <= d.shape[1]) else cv2.INTER_LINEAR
    s = cv2.resize(d, (w, h), interpolation=interp)
    v = cv2.resize(valid, (w, h), interpolation=interp)
    out = np.where(v >= min_valid, s / np.maximum(v, 1e-6), 0.0)
    return out.astype(np.float32)


def crop_resize(
    rgb: np.ndarray, depth: np.ndarray, box: Box, out_size: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Cut ``box`` out of an RGB (H, W, 3) uint8 and a depth (H, W) frame and resize to ``out_size``."""
    x1, y1, x2, y2 = box
    h, w = out_size
    rgb_c = cv2.resize(rgb[y1:y2, x1:x2], (w, h), interpolation=cv2.INTER_AREA)
    return rgb_c, resize_depth(depth[y1:y2, x1:x2], out_size)


def crop_sequence(
    frames: list[tuple[np.ndarray, np.ndarray]], box: Box, config: CropConfig
) -> tuple[np.ndarray, np.ndarray]:
    """The same buffered box cut from each (rgb, depth) frame (t-2, t-1, t).

    Returns RGB ``(T, h, w, 3)`` uint8 and depth ``(T, h, w)`` float32 (input units kept).
    """
    size = frames[-1][0].shape[:2]
    b = buffered_box(box, size, config.r, config.c_min)
    cuts = [crop_resize(rgb, depth, b, config.out_size) for rgb, depth in frames]
    return np.stack([c[0] for c in cuts]), np.stack([c[1] for c in cuts])


def mask_others(
    rgb: np.ndarray,
    depth: np.ndarray,
    other_boxes: list[Box] | np.ndarray,
    background: tuple[np.ndarray, np.ndarray],
    own_box: Box | None = None,
    threshold_mm: float = 100.0,
    apart_mm: float = 300.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Paint the boxes of the other experts with the background (RGB and depth); returns copies.

    With ``own_box`` (the expert the input is for), a pixel where another expert's box
    overlaps this expert's own box is kept where it is foreground (its depth differs from
    the background's by more than ``threshold_mm``) and nearer in depth to this expert than
    to the other: where two boxes overlap, the paper's masking erases this expert's own
    pixels with the other's box (a robot half hidden behind another keeps only the rows
    above it). Outside the own box none of this expert's pixels can be, so the rest of the
    other's box is painted as in the paper. Each expert's depth is the median foreground
    depth of the part of its box outside the other's; a box with no such part (one expert
    seen inside the other's box, e.g. a far robot between a near Pioneer's base and its
    camera head) takes the median of its foreground pixels more than ``apart_mm`` from the
    other's depth, and with none such either the other's box is painted whole, as in the
    paper.
    """
    bg_rgb, bg_depth = background
    if bg_rgb.shape != rgb.shape or bg_depth.shape != depth.shape:
        raise ValueError(
            f"background {bg_rgb.shape}/{bg_depth.shape} does not match frame {rgb.shape}/{depth.shape}"
        )
    h, w = depth.shape
    own = None if own_box is None else _clamped(own_box, w, h)
    fg = partial(_foreground, depth, bg_depth, threshold_mm=threshold_mm)
    out_rgb, out_depth = rgb.copy(), depth.copy()
    for box in other_boxes:
        x1, y1, x2, y2 = other = _clamped(box, w, h)
        if x2 <= x1 or y2 <= y1:
            continue
        paint = np.ones((y2 - y1, x2 - x1), bool)
        overlap = None if own is None else _intersection(own, other)
        if overlap is not None:
            z_own = _median_depth(depth, fg, own, exclude=other)
            z_other = _median_depth(depth, fg, other, exclude=own)
            if z_own is None and z_other is not None:  # own box inside the other's
                z_own = _median_depth(depth, fg, own, away_from=(z_other, apart_mm))
            elif z_other is None and z_own is not None:  # the other's box inside own
                z_other = _median_depth(depth, fg, other, away_from=(z_own, apart_mm))
            if z_own is not None and z_other is not None:
                ox1, oy1, ox2, oy2 = overlap
                z = depth[oy1:oy2, ox1:ox2].astype(np.float32)
                keep = fg(overlap) & (np.abs(z - z_own) < np.abs(z - z_other))
                paint[oy1 - y1 : oy2 - y1, ox1 - x1 : ox2 - x1] = ~keep
        out_rgb[y1:y2, x1:x2][paint] = bg_rgb[y1:y2, x1:x2][paint]
        out_depth[y1:y2, x1:x2][paint] = bg_depth[y1:y2, x1:x2][paint]
    return out_rgb, out_depth


def _clamped(box: Box, w: int, h: int) -> Box:
    x1, y1, x2, y2 = (int(v) for v in box)
    return max(x1, 0), max(y1, 0), min(x2, w), min(y2, h)


def _intersection(a: Box, b: Box) -> Box | None:
    x1, y1, x2, y2 = max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3])
    return (x1, y1, x2, y2) if x2 > x1 and y2 > y1 else None


def _foreground(
    depth: np.ndarray, bg_depth: np.ndarray, box: Box, threshold_mm: float
) -> np.ndarray:
    """Foreground mask of ``box``: valid depth more than ``threshold_mm`` off the background's."""
    x1, y1, x2, y2 = box
    d = depth[y1:y2, x1:x2].astype(np.float32)
    b = bg_depth[y1:y2, x1:x2].astype(np.float32)
    return (d > 0) & ((b == 0) | (np.abs(d - b) > threshold_mm))


def _median_depth(
    depth: np.ndarray,
    fg,
    box: Box,
    exclude: Box | None = None,
    away_from: tuple[float, float] | None = None,
) -> float | None:
    """Median depth of the foreground pixels (``fg(box)``) of the non-empty ``box`` outside
    ``exclude``, or with ``away_from=(z, gap)`` of those more than ``gap`` mm from depth
    ``z`` (None: there are none)."""
    x1, y1, x2, y2 = box
    sel = fg(box)
    ix = None if exclude is None else _intersection(box, exclude)
    if ix is not None:
        sel[ix[1] - y1 : ix[3] - y1, ix[0] - x1 : ix[2] - x1] = False
    d = depth[y1:y2, x1:x2]
    if away_from is not None:
        sel &= np.abs(d.astype(np.float32) - away_from[0]) > away_from[1]
    if not sel.any():
        return None
    return float(np.median(d[sel]))


def median_background(frames: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """A background from frames of a static camera: the per-pixel temporal median.

    Depth takes the median of the valid values only, so dropouts do not erase it, and keeps
    the frames' type (uint16 millimetres stay uint16 millimetres). Used
    where no view of the empty scene exists: MOG2 and the live stream seed themselves with
    it, and imported recordings store it as their ``background/``
    (:mod:`sanet.data.recordings.writing`).
    """
    rgbs = np.stack([f[0] for f in frames])
    dtype = np.asarray(frames[0][1]).dtype  # the frames' own unit: uint16 mm or float metres
    depths = np.stack([f[1] for f in frames]).astype(np.float32)
    rgb = np.median(rgbs, axis=0).astype(np.uint8)
    d = np.where(depths > 0, depths, np.nan)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        dm = np.nan_to_num(np.nanmedian(d, axis=0), nan=0.0)
    if dtype.kind in "iu":
        return rgb, np.rint(dm).astype(dtype)
    return rgb, dm.astype(dtype)
