"""One interface for every expert detector, and the box arithmetic they share.

A detector sees one RGB-D frame and returns the experts it found as
:class:`Detection` s (pixel box, confidence, and a track id once a tracker has given
one). Detectors that keep state across frames (background models, the ground-truth
replay) start a new recording with :meth:`Detector.reset`, optionally handing them the
scene's stored background so they need no warm-up.

Boxes follow :data:`sanet.detection.crop.Box`: ``x1, y1`` inclusive, ``x2, y2``
exclusive, in pixels, so a box's area is ``(x2 - x1) * (y2 - y1)``. A box array of an
expert over an episode is ``(F, 4)`` int64 with rows of ``-1`` where the expert was not
found (see :func:`label_boxes` and :data:`sanet.data.dataset.BoxSource`).

The ground-truth "detector" replays the label boxes of one episode: it is the upper
bound of every detection metric and the box source for ablations that isolate SA-Net
from detection errors.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from sanet.detection.crop import Box

Frame = tuple[np.ndarray, np.ndarray]  # (rgb (H, W, 3) uint8, depth (H, W) uint16 mm)


@dataclass(frozen=True)
class Detection:
    """One detected expert: integer pixel box, confidence in [0, 1], optional track id
    (``predicted``: not detected in this frame but carried by its track, see
    :meth:`sanet.detection.tracking.IoUTracker.update`)."""

    x1: int
    y1: int
    x2: int
    y2: int
    score: float = 1.0
    track_id: int | None = None
    predicted: bool = False  # a tracker's predicted box for a frame its detector missed

    def __post_init__(self) -> None:
        if self.x2 <= self.x1 or self.y2 <= self.y1:
            raise ValueError(f"empty detection box {self.box}")

    @property
    def box(self) -> Box:
        return (self.x1, self.y1, self.x2, self.y2)

    @property
    def area(self) -> int:
        return (self.x2 - self.x1) * (self.y2 - self.y1)

    def with_track(self, track_id: int | None) -> Detection:
        return replace(self, track_id=track_id)

    @classmethod
    def from_box(
        cls, box: Box | np.ndarray, score: float = 1.0, track_id: int | None = None
    ) -> Detection:
        """A detection from a float or int box, rounded outward to whole pixels."""
        x1, y1, x2, y2 = (float(v) for v in box)
        return cls(
            int(np.floor(x1)),
            int(np.floor(y1)),
            max(int(np.ceil(x2)), int(np.floor(x1)) + 1),
            max(int(np.ceil(y2)), int(np.floor(y1)) + 1),
            float(score),
            track_id,
        )


@runtime_checkable
class Detector(Protocol):
    """Anything that finds experts in one RGB-D frame.

    ``detect`` returns an empty list when no expert is found (never a made-up box).
    ``reset`` starts a new recording; ``background`` is the scene without experts, if
    stored, which a background model may use instead of learning from warm-up frames.
    A detector that reads the camera's calibration also has ``set_camera(camera)``
    (MOG2: the floor is never an expert); the runtime calls it when a stream's
    calibration is known.
    """

    def detect(self, rgb: np.ndarray, depth: np.ndarray) -> list[Detection]: ...

    def reset(self, background: Frame | None = None) -> None: ...


@dataclass(frozen=True)
class DetectorSpec:
    """A detector as a command or a config names it, in one grammar for all of them:
    ``"gt"`` (the labels' own boxes: evaluation and training only), ``"mog2"``, a trained
    detector's checkpoint folder, or ``"mog2+FOLDER"`` (MOG2's boxes kept where that
    checkpoint agrees). ``kind`` is ``gt``, ``mog2``, ``checkpoint`` or ``verified``."""

    kind: str
    path: Path | None = None

    @classmethod
    def parse(cls, text: str, check: bool = True) -> DetectorSpec:
        """The spec of ``text``; with ``check``, a folder that does not exist is refused."""
        if text in ("gt", "mog2"):
            return cls(text)
        verified = text.startswith("mog2+")
        folder = Path(text[len("mog2+") :] if verified else text)
        if check and not folder.is_dir():
            raise FileNotFoundError(
                f"{text}: not 'gt', 'mog2', 'mog2+FOLDER' or a detector checkpoint folder"
            )
        return cls("verified" if verified else "checkpoint", folder)

    def __str__(self) -> str:
        if self.path is None:
            return self.kind
        return f"mog2+{self.path}" if self.kind == "verified" else str(self.path)

    @property
    def short(self) -> str:
        """The name a table shows: a checkpoint by its folder's name."""
        if self.path is None:
            return self.kind
        return ("mog2+" if self.kind == "verified" else "") + self.path.name


def set_detector_camera(detector: Detector, camera) -> None:
    """Hand ``camera`` (a ``CameraInfo`` or None) to a detector that reads the calibration
    (the optional ``set_camera`` of :class:`Detector`); others ignore it."""
    setter = getattr(detector, "set_camera", None)
    if setter is not None:
        setter(camera)


# -- box arithmetic --------------------------------------------------------------------
def as_boxes(dets: list[Detection] | np.ndarray) -> np.ndarray:
    """``(N, 4)`` float64 boxes of detections (or of an array of boxes)."""
    if isinstance(dets, np.ndarray):
        return dets.reshape(-1, 4).astype(np.float64)
    return np.array([d.box for d in dets], dtype=np.float64).reshape(-1, 4)


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU ``(N, M)`` of boxes ``a (N, 4)`` and ``b (M, 4)`` (x2, y2 exclusive)."""
    a, b = as_boxes(np.asarray(a)), as_boxes(np.asarray(b))
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    ix1 = np.maximum(a[:, None, 0], b[None, :, 0])
    iy1 = np.maximum(a[:, None, 1], b[None, :, 1])
    ix2 = np.minimum(a[:, None, 2], b[None, :, 2])
    iy2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(ix2 - ix1, 0, None) * np.clip(iy2 - iy1, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def cover(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(N, M)``: the share of each box of ``a`` lying inside each box of ``b``."""
    a, b = as_boxes(a), as_boxes(b)
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    iw = np.clip(
        np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None
    )
    ih = np.clip(
        np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None
    )
    area = np.maximum((a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1]), 1e-12)
    return iw * ih / area[:, None]


def valid_box(b: np.ndarray | Box) -> bool:
    """True for a real box; False for a ``-1`` "not found" row or an empty box."""
    return bool(b[0] >= 0 and b[2] > b[0] and b[3] > b[1])


# -- ground truth ----------------------------------------------------------------------
def label_boxes(episode) -> dict[int, np.ndarray]:
    """Each expert's label box per frame ``{expert: (F, 4) int64}`` (-1 rows: no label).

    ``episode`` is a :class:`~sanet.data.format.Episode` (anything with ``num_frames``,
    ``num_experts`` and ``rows(expert)``); it is not imported here, detection sits below
    the data layer.
    """
    out = {}
    for e in range(episode.num_experts):
        r = episode.rows(e)
        boxes = np.full((episode.num_frames, 4), -1, dtype=np.int64)
        boxes[r["frame"]] = np.stack([r["x1"], r["y1"], r["x2"], r["y2"]], axis=1)
        out[e] = boxes
    return out


class GroundTruthDetector:
    """Replays one episode's label boxes frame by frame (the upper bound of detection).

    Built from a box dict ``{expert: (F, 4)}`` such as :func:`label_boxes` gives; each :meth:`detect` call returns the boxes of the next frame with the expert
    index as track id, and the frame is ignored. :meth:`reset` rewinds to frame 0.
    Experts whose ``visible`` fraction is below ``min_visible`` (if ``visible`` is given)
    are left out, as a real detector would miss them.
    """

    def __init__(
        self,
        boxes: dict[int, np.ndarray],
        visible: dict[int, np.ndarray] | None = None,
        min_visible: float = 0.0,
    ):
        self.boxes = boxes
        self.visible = visible
        self.min_visible = min_visible
        self.num_frames = max((len(b) for b in boxes.values()), default=0)
        self.frame = 0

    @classmethod
    def for_episode(cls, episode, min_visible: float = 0.0) -> GroundTruthDetector:
        """The replay of an :class:`~sanet.data.format.Episode`'s labels."""
        visible = {}
        for e in range(episode.num_experts):
            r = episode.rows(e)
            v = np.zeros(episode.num_frames)
            v[r["frame"]] = r["visible"]
            visible[e] = v
        return cls(label_boxes(episode), visible, min_visible)

    def reset(self, background: Frame | None = None) -> None:
        self.frame = 0

    def detect(self, rgb: np.ndarray, depth: np.ndarray) -> list[Detection]:
        t = self.frame
        self.frame += 1
        out = []
        for e, b in sorted(self.boxes.items()):
            if t >= len(b) or not valid_box(b[t]):
                continue
            if self.visible is not None and self.visible[e][t] < self.min_visible:
                continue
            out.append(Detection.from_box(b[t], 1.0, e))
        return out
