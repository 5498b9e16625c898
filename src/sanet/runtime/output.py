"""Where offline results go: a JSONL file and an annotated video, neither losing earlier results.

Both are written under a temporary name beside the target and renamed over it only when
the run completes (:meth:`commit`), so an interrupted or failed run never truncates a
file that was already there: a JSONL file keeps the lines of the frames done so far in
``OUT.partial`` (flushed after every frame), and says so. An existing target is refused
unless ``overwrite`` is given (and even then it stays intact until the new one is whole).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np

from sanet.runtime.schema import FrameResult, class_label
from sanet.tasks.spec import TaskSpec

VIDEO_CODECS = {".mp4": "mp4v", ".avi": "MJPG"}


def _target(path: str | os.PathLike, overwrite: bool) -> Path:
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path}: already exists; pass --overwrite to replace it")
    if path.is_dir():
        raise ValueError(f"{path}: is a folder, expected a file name")
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


class JsonlWriter:
    """JSON lines into ``PATH.partial``, renamed to ``PATH`` by :meth:`commit`."""

    def __init__(self, path: str | os.PathLike, overwrite: bool = False):
        self.path = _target(path, overwrite)
        self.partial = self.path.with_name(self.path.name + ".partial")
        self._f = open(self.partial, "w", encoding="utf-8")  # noqa: SIM115 (closed by commit/abort)
        self.lines = 0

    def write(self, records: list[dict]) -> None:
        self._f.write("".join(json.dumps(r) + "\n" for r in records))
        self._f.flush()
        self.lines += len(records)

    def commit(self) -> Path:
        self._f.close()
        os.replace(self.partial, self.path)
        return self.path

    def abort(self) -> Path:
        """Close, keeping what was written in ``PATH.partial`` (returned)."""
        self._f.close()
        return self.partial


class VideoWriter:
    """An annotated video (``.mp4``: mp4v, ``.avi``: MJPG), opened on its first frame."""

    def __init__(self, path: str | os.PathLike, fps: float, overwrite: bool = False):
        self.path = _target(path, overwrite)
        if self.path.suffix not in VIDEO_CODECS:
            raise ValueError(f"{self.path}: video must end in {' or '.join(VIDEO_CODECS)}")
        self.tmp = self.path.with_name(".partial." + self.path.name)
        self.fps, self._w, self.frames = fps, None, 0

    def write(self, bgr: np.ndarray) -> None:
        if self._w is None:
            fourcc = cv2.VideoWriter_fourcc(*VIDEO_CODECS[self.path.suffix])
            h, w = bgr.shape[:2]
            self._w = cv2.VideoWriter(str(self.tmp), fourcc, float(self.fps), (w, h))
            if not self._w.isOpened():
                raise ValueError(f"{self.path}: OpenCV cannot write this video format here")
            self._size = (h, w)
        if bgr.shape[:2] != self._size:
            bgr = cv2.resize(bgr, self._size[::-1])
        self._w.write(bgr)
        self.frames += 1

    def commit(self) -> Path | None:
        if self._w is None:
            return None
        self._w.release()
        os.replace(self.tmp, self.path)
        return self.path

    def abort(self) -> None:
        if self._w is not None:
            self._w.release()
        self.tmp.unlink(missing_ok=True)


def _colour(track_id: int | None) -> tuple[int, int, int]:
    if track_id is None:
        return (200, 200, 200)
    hue = (track_id * 47) % 180
    hsv = np.uint8([[[hue, 220, 255]]])
    return tuple(int(v) for v in cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0, 0])


def annotate(rgb: np.ndarray, result: FrameResult, task: TaskSpec) -> np.ndarray:
    """A BGR copy of ``rgb`` with each expert's box, track id and labels drawn on it."""
    img = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    scale = max(0.35, img.shape[0] / 640)
    for e in result.experts:
        c = _colour(e.track_id)
        x1, y1, x2, y2 = e.box
        cv2.rectangle(img, (x1, y1), (x2 - 1, y2 - 1), c, 2 if img.shape[0] > 200 else 1)
        labels = {h: class_label(task, h, i) for h, i in e.labels.items()}
        cell = ",".join(str(labels[h]) for h in ("X", "Y", "Z") if h in labels)
        lines = [f"#{e.track_id} ({cell})", f"{labels.get('theta', '')} {labels.get('action', '')}"]
        for k, text in enumerate(lines):
            y = max(10, y1 - 4 - int(14 * scale) * (len(lines) - 1 - k))
            cv2.putText(img, text, (x1, y), cv2.FONT_HERSHEY_SIMPLEX, scale, c, 1, cv2.LINE_AA)
    status = f"{result.source} #{result.frame} {result.latency_ms:.1f} ms"
    if not result.found:
        status += f" ({result.reason})"
    white = (255, 255, 255)
    org = (4, img.shape[0] - 6)
    cv2.putText(img, status, org, cv2.FONT_HERSHEY_SIMPLEX, scale, white, 1, cv2.LINE_AA)
    return img
