"""The background of a static camera's frames: the per-pixel temporal median.

Used where no view of the empty scene exists: imported recordings store it as their
``background/`` (see :mod:`sanet.data.recordings`), and the detection layer seeds
background subtraction and masking with it (re-exported as
``sanet.detection.crop.median_background``).
"""

from __future__ import annotations

import warnings

import numpy as np


def median_background(frames: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """A background from frames of a static camera: the per-pixel temporal median.

    Depth takes the median of the valid values only, so dropouts do not erase it.
    """
    rgbs = np.stack([f[0] for f in frames])
    depths = np.stack([f[1] for f in frames]).astype(np.float32)
    rgb = np.median(rgbs, axis=0).astype(np.uint8)
    d = np.where(depths > 0, depths, np.nan)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        dm = np.nanmedian(d, axis=0)
    return rgb, np.nan_to_num(dm, nan=0.0).astype(depths.dtype)
