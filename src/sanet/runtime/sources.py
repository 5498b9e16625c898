"""Recorded sources for the runtime: frame folders, data set episodes (and bags, once readable).

A source is a list of :class:`Recording` s; each has a name, its camera calibration, an
optional background (the empty scene, for masking and MOG2) and lazily decoded frames
with timestamps. :func:`open_source` tells the kinds apart:

* a **frame folder**: ``rgb/*.png`` (8-bit colour) and ``depth/*.png`` (16-bit mm,
  0 = invalid) paired by sorted name; optional ``background/rgb.png`` +
  ``background/depth.png`` (else the temporal median of the first frames); optional
  ``camera.json`` (the data set's format) or ``--calibration FILE``; frames are stamped
  ``index / fps``;
* a **data set episode** (a folder with ``episode.json``): its ``camera.json``,
  ``background/`` and the times of ``labels.csv``;
* a **data set** (a folder with ``meta.json``): each complete episode in turn;
* ROS bags / MCAP files: refused with a clear message until the recordings reader exists.

A calibration file is a whole ``camera.json`` or, where the intrinsics come from
elsewhere (ROS camera_info), a JSON object with at least ``T_world_camera`` (4x4).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sanet.data.format import (
    CameraInfo,
    DataFormatError,
    Episode,
    RecordingSet,
    read_json,
    read_png,
)
from sanet.detection.base import Frame
from sanet.detection.crop import median_background

BAG_SUFFIXES = (".bag", ".mcap", ".db3")


@dataclass
class SourceFrame:
    """One decoded frame of a recording, with its index in the recording and its time."""

    index: int
    stamp: float
    rgb: np.ndarray
    depth: np.ndarray
    name: str = ""
    decode_ms: float = 0.0


@dataclass
class Recording:
    """One stream of frames: name, calibration, background, frame paths and times."""

    name: str
    pairs: list[tuple[Path, Path]]
    stamps: list[float]
    camera: CameraInfo | None = None
    background: Frame | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.pairs)

    def frames(self, every: int = 1) -> Iterator[SourceFrame]:
        """Decode every ``every``-th frame in order (the index keeps its place in the recording)."""
        for i in range(0, len(self.pairs), every):
            t0 = time.perf_counter()
            r, d = self.pairs[i]
            rgb, depth = read_png(r, "rgb"), read_png(d, "depth")
            ms = (time.perf_counter() - t0) * 1e3
            yield SourceFrame(i, self.stamps[i], rgb, depth, r.name, ms)


# -- calibration ---------------------------------------------------------------------------
def read_calibration(
    path: str | os.PathLike, intrinsics: dict[str, float] | None = None
) -> CameraInfo:
    """A :class:`CameraInfo` from a camera.json, or from ``T_world_camera`` + ``intrinsics``.

    ``intrinsics`` (``width, height, fx, fy, cx, cy``, e.g. from ROS camera_info) fill in
    what the file does not hold; a file with neither is an error naming what is missing.
    """
    path = Path(path)
    d = read_json(path)
    if not isinstance(d, dict) or "T_world_camera" not in d:
        raise DataFormatError(f"{path}: expected a JSON object with T_world_camera (4x4)")
    if intrinsics:  # the live camera's intrinsics win over the file's
        d = {**d, **intrinsics}
    missing = [k for k in ("width", "height", "fx", "fy", "cx", "cy") if k not in d]
    if missing:
        raise DataFormatError(
            f"{path}: has T_world_camera but no intrinsics {missing}; a frame folder needs a "
            "whole camera.json (fx, fy, cx, cy, width, height, T_world_camera)"
        )
    d.setdefault("observer_cell", [])
    known = set(CameraInfo.__dataclass_fields__)
    return CameraInfo.from_dict({k: v for k, v in d.items() if k in known}, str(path))


# -- folders and episodes --------------------------------------------------------------------
def frame_pairs(folder: str | os.PathLike) -> list[tuple[Path, Path]]:
    """(rgb, depth) PNG paths of a frame folder, paired by sorted name."""
    folder = Path(folder)
    rgb = sorted((folder / "rgb").glob("*.png"))
    depth = sorted((folder / "depth").glob("*.png"))
    if not rgb:
        raise DataFormatError(f"{folder}/rgb: no PNG frames (expected rgb/*.png and depth/*.png)")
    if [p.stem for p in rgb] != [p.stem for p in depth]:
        raise DataFormatError(
            f"{folder}: rgb/ and depth/ must hold the same file names ({len(rgb)} vs {len(depth)})"
        )
    return list(zip(rgb, depth, strict=True))


def folder_background(folder: str | os.PathLike, pairs: list[tuple[Path, Path]], n: int = 30):
    """The folder's stored background, else the temporal median of ``n`` frames spread over it."""
    bg = Path(folder) / "background"
    if (bg / "rgb.png").exists():
        return read_png(bg / "rgb.png", "rgb"), read_png(bg / "depth.png", "depth")
    step = max(1, len(pairs) // n)
    return median_background(
        [(read_png(r, "rgb"), read_png(d, "depth")) for r, d in pairs[::step][:n]]
    )


def folder_recording(
    folder: str | os.PathLike, calibration: str | os.PathLike | None = None, fps: float = 30.0
) -> Recording:
    folder = Path(folder)
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    pairs = frame_pairs(folder)
    camera = None
    if calibration is not None:
        camera = read_calibration(calibration)
    elif (folder / "camera.json").exists():
        camera = read_calibration(folder / "camera.json")
    stamps = [i / fps for i in range(len(pairs))]
    return Recording(folder.name, pairs, stamps, camera, folder_background(folder, pairs))


def episode_recording(path: str | os.PathLike, calibration: str | os.PathLike | None = None):
    ep = Episode(path)
    pairs = frame_pairs(ep.path)
    if len(pairs) != ep.num_frames:
        raise DataFormatError(
            f"{ep.path}: {len(pairs)} frames on disk, labels.csv has {ep.num_frames}"
        )
    stamps = [float("nan")] * len(pairs)
    for f, t in zip(ep.labels["frame"], ep.labels["time"], strict=True):
        stamps[int(f)] = float(t)
    stamps = [t if np.isfinite(t) else i / 30.0 for i, t in enumerate(stamps)]
    camera = read_calibration(calibration) if calibration is not None else ep.camera
    bg = ep.background() or folder_background(ep.path, pairs)
    return Recording(ep.name, pairs, stamps, camera, bg, {"episode": ep.info})


def open_source(
    path: str | os.PathLike,
    calibration: str | os.PathLike | None = None,
    fps: float = 30.0,
    episodes: list[str] | None = None,
) -> list[Recording]:
    """The recordings of a frame folder, an episode, a data set (``episodes``: a subset)."""
    path = Path(path)
    if path.suffix in BAG_SUFFIXES or (path / "metadata.yaml").exists():
        raise ValueError(
            f"{path}: ROS bags and MCAP files are not readable yet (the recordings reader is "
            "another issue); export the frames to rgb/ and depth/ PNG folders, or use the "
            "ROS 2 node on a live replay"
        )
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such frame folder, episode or data set")
    if (path / "meta.json").exists():
        rs = RecordingSet(path)
        names = [p.name for p in rs.episode_paths]
        if episodes:
            unknown = sorted(set(episodes) - set(names))
            if unknown:
                raise ValueError(f"{path}: no episodes {unknown} (it has {len(names)})")
            names = [n for n in names if n in episodes]
        if not names:
            raise DataFormatError(f"{path}: the data set has no complete episode")
        return [episode_recording(path / "episodes" / n, calibration) for n in names]
    if (path / "episode.json").exists():
        return [episode_recording(path, calibration)]
    return [folder_recording(path, calibration, fps)]
