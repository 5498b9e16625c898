"""Dense optical flow of the cached crop sequences: the two-stream CNN's temporal input.

Rezazadegan et al.'s temporal stream reads stacked optical flow. Here it is OpenCV's
Farneback flow between consecutive buffered crops ``t-2 -> t-1`` and ``t-1 -> t`` of a
sample (the same crops SA-Net sees: one box at ``t`` cuts all three frames, other
experts masked), computed on the crops' grey values at the crop resolution, then
resized to the network's input size with the vectors scaled to its pixels. With 3
frames that is 2 fields, i.e. 4 channels ``(dx, dy, dx, dy)``, oldest pair first.

Flow is computed once per sample cache and flow config and stored beside the cache as
``KEY.flow-HASH.npy`` (float16, ``(N, 2 (T-1), H, W)``, memory-mapped when read), written
to a temporary name and renamed into place so an interrupted run leaves nothing that
looks complete.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm import tqdm

from sanet.data.dataset import SampleCache
from sanet.data.format import atomic_file, atomic_write_json, dumps_json


@dataclass(frozen=True)
class FlowConfig:
    """Farneback parameters (OpenCV's names) and the output size ``(H, W)``."""

    size: tuple[int, int] = (48, 72)
    pyr_scale: float = 0.5
    levels: int = 3
    winsize: int = 11
    iterations: int = 3
    poly_n: int = 5
    poly_sigma: float = 1.1

    def __post_init__(self) -> None:
        if len(self.size) != 2 or min(self.size) < 8:
            raise ValueError(f"flow size must be (H, W) of at least 8 px, got {self.size}")
        if not 0.0 < self.pyr_scale < 1.0:
            raise ValueError(f"pyr_scale must be in (0, 1), got {self.pyr_scale}")
        if self.levels < 1 or self.winsize < 3 or self.iterations < 1:
            raise ValueError("levels, iterations must be >= 1 and winsize >= 3")
        if self.poly_n not in (5, 7):
            raise ValueError(f"poly_n must be 5 or 7 (OpenCV), got {self.poly_n}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def key(self) -> str:
        return hashlib.sha256(dumps_json(self.to_dict()).encode()).hexdigest()[:10]


def farneback(prev_rgb: np.ndarray, next_rgb: np.ndarray, cfg: FlowConfig) -> np.ndarray:
    """Dense flow ``(h, w, 2)`` float32 (pixels) from one RGB image to the next."""
    a = cv2.cvtColor(np.ascontiguousarray(prev_rgb), cv2.COLOR_RGB2GRAY)
    b = cv2.cvtColor(np.ascontiguousarray(next_rgb), cv2.COLOR_RGB2GRAY)
    return cv2.calcOpticalFlowFarneback(
        a,
        b,
        None,
        cfg.pyr_scale,
        cfg.levels,
        cfg.winsize,
        cfg.iterations,
        cfg.poly_n,
        cfg.poly_sigma,
        0,
    )


def sequence_flow(crops_rgb: np.ndarray, cfg: FlowConfig) -> np.ndarray:
    """Stacked flow ``(2 (T-1), H, W)`` float32 of a crop sequence ``(T, h, w, 3)``.

    Channels are ``dx, dy`` of each consecutive pair, oldest first, in pixels of the
    output size (vectors scaled by the resize ratio).
    """
    crops_rgb = np.asarray(crops_rgb)
    if crops_rgb.ndim != 4 or crops_rgb.shape[0] < 2 or crops_rgb.shape[-1] != 3:
        raise ValueError(f"need crops (T >= 2, h, w, 3), got {crops_rgb.shape}")
    H, W = cfg.size
    h, w = crops_rgb.shape[1:3]
    scale = np.array([W / w, H / h], dtype=np.float32)
    out = []
    for i in range(len(crops_rgb) - 1):
        fl = farneback(crops_rgb[i], crops_rgb[i + 1], cfg)
        fl = cv2.resize(fl, (W, H), interpolation=cv2.INTER_AREA) * scale
        out.extend([fl[..., 0], fl[..., 1]])
    return np.stack(out).astype(np.float32)


def flow_path(cache: SampleCache, cfg: FlowConfig) -> Path:
    return cache.path.parent / f"{cache.path.name}.flow-{cfg.key()}.npy"


def flow_cache(cache: SampleCache, cfg: FlowConfig, progress: bool = False) -> np.ndarray:
    """Stacked flow of every sample of a cache, ``(N, 2 (T-1), H, W)`` float16 (memory-mapped).

    Computed on first use and stored beside the cache; later calls only map the file.
    """
    path = flow_path(cache, cfg)
    if path.exists():
        return np.load(path, mmap_mode="r")
    crops = cache.arrays["crop_rgb"]
    n, T = crops.shape[:2]
    if T < 2:
        raise ValueError(f"{cache.path}: optical flow needs at least 2 frames per sample, got {T}")
    with atomic_file(path, ".npy") as tmp:
        arr = np.lib.format.open_memmap(
            tmp, mode="w+", dtype=np.float16, shape=(n, 2 * (T - 1), *cfg.size)
        )
        for i in tqdm(range(n), desc="optical flow", disable=not progress, unit="sample"):
            arr[i] = sequence_flow(crops[i], cfg)
        arr.flush()
        del arr
        atomic_write_json(
            path.with_suffix(".json"),
            {"flow": cfg.to_dict(), "samples": n, "cache": str(cache.path)},
        )
    return np.load(path, mmap_mode="r")
