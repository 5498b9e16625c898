"""The second pass over a recording: decode the kept frames and write the episodes.

Colour and depth messages arrive interleaved in bag order; each kept frame is written as
soon as both of its messages have been read (a depth message can serve two colour
frames), measured against the robots' poses (:func:`~sanet.data.recordings.geometry.
measure`), and an episode is finished (labels, background, camera, episode.json) when its
last frame is in. Messages of frames that are not kept are skipped without decoding, and
the pass stops at the last kept frame. PNG encoding runs in a small thread pool (OpenCV
releases the GIL) while the next messages are read.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from sanet.data.format import CameraInfo, DataFormatError, EpisodeWriter, episode_name
from sanet.data.recordings.bagio import Bag, colour_image, depth_image
from sanet.data.recordings.geometry import extent_for, measure, parse_extent
from sanet.data.recordings.labels import Track, label_rows
from sanet.data.recordings.sync import NS, FramePlan
from sanet.detection.crop import median_background
from sanet.tasks.spec import TaskSpec

if TYPE_CHECKING:
    from sanet.data.recordings.config import ImportConfig

BACKGROUND_FRAMES = 25


@dataclass
class EpisodeJob:
    """One episode to write: its index, frames, camera, robot poses and episode.json extras."""

    index: int
    plan: FramePlan
    camera: CameraInfo
    tracks: list[Track]
    info: dict[str, Any]


@dataclass
class _Progress:
    job: EpisodeJob
    root: Path
    writer: EpisodeWriter | None = None
    measures: dict[int, list[dict]] = field(default_factory=dict)
    background: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    pending: list[Future] = field(default_factory=list)
    done: int = 0

    @property
    def background_frames(self) -> set[int]:
        n = len(self.job.plan)
        return set(np.linspace(0, n - 1, min(n, BACKGROUND_FRAMES)).round().astype(int).tolist())


def write_episodes(
    bag: Bag,
    cfg: ImportConfig,
    task: TaskSpec,
    jobs: list[EpisodeJob],
    root: Path,
    notes: list[str],
    progress: bool = True,
    threads: int = 2,
) -> list[str]:
    """Write every job's episode under ``root``; their folder names back."""
    extent = extent_for(task, parse_extent(cfg.extent) if cfg.extent else None)
    rgb_to = {int(r): (j, f) for j, job in enumerate(jobs) for f, r in enumerate(job.plan.rgb)}
    depth_to: dict[int, list[tuple[int, int]]] = {}
    for j, job in enumerate(jobs):
        for f, d in enumerate(job.plan.depth):
            depth_to.setdefault(int(d), []).append((j, f))
    states = [_Progress(job, root) for job in jobs]
    bg_frames = [s.background_frames for s in states]
    rgbs: dict[tuple[int, int], np.ndarray] = {}
    depths: dict[tuple[int, int], np.ndarray] = {}
    remaining = len(rgb_to)
    bar = tqdm(
        total=remaining, unit="frame", desc="import", disable=not progress, dynamic_ncols=True
    )
    pool = ThreadPoolExecutor(max(1, threads))
    try:
        for topic, _, i, raw in bag.raw([cfg.rgb, cfg.depth]):
            ready = []
            if topic == cfg.rgb and i in rgb_to:
                key = rgb_to[i]
                rgbs[key] = colour_image(bag.decode(topic, i, raw), topic)
                ready = [key] if key in depths else []
            elif topic == cfg.depth and i in depth_to:
                d = depth_image(bag.decode(topic, i, raw), topic)
                for key in depth_to[i]:
                    depths[key] = d
                    if key in rgbs:
                        ready.append(key)
            for j, f in ready:
                st = states[j]
                _frame(st, f, rgbs.pop((j, f)), depths.pop((j, f)), extent, bg_frames[j], pool, cfg)
                bar.update(1)
                remaining -= 1
                if st.done == len(st.job.plan):
                    _finish(st, task, cfg, notes)
            if remaining == 0:
                break
        if remaining:
            raise DataFormatError(f"{bag.path}: the bag ended with {remaining} frames not read")
    finally:
        pool.shutdown(wait=True)
        bar.close()
    return [episode_name(job.index) for job in jobs]


def _frame(st: _Progress, f: int, rgb, depth, extent, bg_frames, pool, cfg) -> None:
    cam = st.job.camera
    for img, topic in ((rgb, cfg.rgb), (depth, cfg.depth)):
        if img.shape[:2] != (cam.height, cam.width):
            raise DataFormatError(
                f"topic {topic}: frame {f} decodes to {img.shape[1]}x{img.shape[0]}, the camera "
                f"is {cam.width}x{cam.height}"
            )
    if st.writer is None:
        st.writer = EpisodeWriter(st.root, st.job.index)
    poses = [T[f] if ok[f] else None for T, ok in st.job.tracks]
    mask, st.measures[f] = measure(cam, depth, poses, extent)
    st.pending.append(pool.submit(st.writer.write_frame, f, rgb, depth, mask))
    if f in bg_frames:
        st.background[f] = (rgb, depth)
    st.done += 1
    if len(st.pending) > 8:  # bound the frames held in memory; surface write errors early
        st.pending.pop(0).result()


def _finish(st: _Progress, task: TaskSpec, cfg: Any, notes: list[str]) -> None:
    for fut in st.pending:
        fut.result()
    job = st.job
    stamps = job.plan.stamps
    times = (stamps - stamps[0]) / NS
    measures = [st.measures[f] for f in range(len(stamps))]
    cell = job.camera.observer_cell
    rows = label_rows(task, times, job.tracks, cell, measures, cfg.pointing_axis, notes)
    frames = [st.background[f] for f in sorted(st.background)]
    bg_rgb, bg_depth = median_background(frames)
    st.writer.write_background(bg_rgb, np.rint(bg_depth).astype(np.uint16))
    info = {
        **job.info,
        "index": job.index,
        "frames": len(stamps),
        "num_experts": len(job.tracks),
        "frame_times": np.round(times, 9).tolist(),
        "background": f"temporal median of {len(frames)} frames of the episode (no empty view)",
    }
    st.writer.finish(job.camera, rows, info)
