"""Teacher-student from few labels: a lab labels its own recordings (paper Section 3.4).

The paper trained a Faster R-CNN teacher on a few hand-labelled frames, let it label the
rest, and trained the fast YOLO detector on those labels. Here, with what a static
observer offers:

* **Teacher, no labels**: MOG2 background subtraction (:mod:`sanet.detection.mog2`)
  finds whatever moves; two checks that need no labels keep the robots: a box must
  belong to a track seen in at least ``min_track_hits`` frames (:mod:`sanet.detection.
  tracking`; flicker and noise do not persist), and, with the camera's calibration
  (:class:`~sanet.data.format.CameraInfo`), the top of the box must lie below
  ``max_top_m`` metres above the floor (a TurtleBot is about 0.5 m tall, a person 1.7 m).
* **Student**: trained from scratch (:func:`~sanet.detection.fit.train_detector`) on
  every frame of the recordings, taught the teacher's boxes, and the true boxes on the
  N hand-labelled frames.
* **Verified teacher** (``teacher="verified"``, the paper's idea of a teacher trained on
  the hand labels): the same MOG2 boxes, each kept only if a detector trained on the N
  labelled frames agrees it is a robot (:class:`VerifiedMOG2`, which is also a detector
  of its own: ``mog2+DIR`` as a box source, where DIR is a fully trained detector).
  Boxes the verifier is sure of and MOG2 missed are added, and a MOG2 blob holding two
  of the verifier's robots (two patrollers whose silhouettes touch) is split into them.
  Measured, a verifier trained from scratch on 10 frames is too weak: it rejected half
  the robots (the teacher's recall on the pool fell from 0.95 to 0.44), so the default
  teacher needs no labels and the labels go to the student.

Which frames are "labelled" is :func:`~sanet.detection.fit.pick_frames`' seeded draw
(mostly frames that show a robot, as a person labelling would choose). In simulation
every frame has true boxes, so the teacher's boxes are scored too
(:func:`pseudo_label_quality`).
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from sanet.data.format import CameraInfo, Episode
from sanet.detection.base import Detection, Detector, Frame, as_boxes, box_iou, cover
from sanet.detection.metrics import average_precision, episode_truth, operating_point
from sanet.detection.mog2 import BackgroundSubtractionDetector, MOG2Config
from sanet.detection.tracking import IoUTracker, TrackerConfig


@dataclass(frozen=True)
class TeacherConfig:
    """How the teacher's boxes are made and checked (see the module docstring).

    Attributes:
        min_track_hits: a box is kept when its track is found in at least this many frames.
        max_top_m: the highest a robot's top may be above the floor (``None``: no check).
        verify_score: a MOG2 box is kept when a verifier detection at least this confident
            overlaps it (IoU >= ``verify_iou``, or lies inside it).
        add_score: verifier detections no MOG2 box explains are added from this score.
        split_cover: a verifier box lies inside a MOG2 box when this share of it does.
        same_iou: from this IoU on, the verifier's box and MOG2's are the same robot and
            MOG2's box is kept; below it (MOG2's blob holds more, e.g. a person touching
            the robot) the verifier's box is.
    """

    min_track_hits: int = 3
    max_top_m: float | None = 1.0
    verify_score: float = 0.3
    verify_iou: float = 0.3
    add_score: float = 0.7
    split_cover: float = 0.7
    same_iou: float = 0.5
    mog2: MOG2Config = field(default_factory=MOG2Config)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)

    def __post_init__(self) -> None:
        if self.min_track_hits < 1:
            raise ValueError(f"min_track_hits must be >= 1, got {self.min_track_hits}")
        if self.max_top_m is not None and self.max_top_m <= 0:
            raise ValueError(f"max_top_m must be positive or None, got {self.max_top_m}")
        for k in ("verify_score", "verify_iou", "add_score", "split_cover", "same_iou"):
            if not 0.0 <= getattr(self, k) <= 1.0:
                raise ValueError(f"{k} must be in [0, 1], got {getattr(self, k)}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class VerifiedMOG2:
    """MOG2's boxes that a trained detector agrees are experts (people and noise dropped).

    The box is MOG2's (tight on a static camera) where the two agree on the extent, else
    the verifier's; the score is the verifier's. Verifier detections at ``add_score`` or
    more that no kept box overlaps are added; a MOG2 box holding two or more verifier
    boxes is replaced by them.
    """

    def __init__(
        self,
        verifier: Detector,
        config: TeacherConfig | None = None,
        mog2: Detector | None = None,
    ):
        self.config = config or TeacherConfig()
        self.verifier = verifier
        self.mog2 = mog2 or BackgroundSubtractionDetector(self.config.mog2)
        if hasattr(verifier, "min_score"):
            verifier.min_score = min(self.config.verify_score, self.config.add_score)

    def reset(self, background: Frame | None = None) -> None:
        self.mog2.reset(background)
        self.verifier.reset(background)

    def detect(self, rgb: np.ndarray, depth: np.ndarray) -> list[Detection]:
        c = self.config
        props = self.mog2.detect(rgb, depth)
        dets = [d for d in self.verifier.detect(rgb, depth) if d.score >= c.verify_score]
        pb, vb = as_boxes(props), as_boxes(dets)
        iou, inside = box_iou(pb, vb), cover(vb, pb).T  # (P, V) both
        out: list[Detection] = []
        for i, p in enumerate(props):
            within = np.flatnonzero(inside[i] >= c.split_cover)
            agree = np.flatnonzero((iou[i] >= c.verify_iou) | (inside[i] >= c.split_cover))
            if len(within) >= 2:  # a merged blob: the verifier's boxes split it
                out += [dets[j] for j in within]
            elif len(agree):
                best = max(agree, key=lambda j: dets[j].score)
                if iou[i, best] >= c.same_iou:  # they agree on the extent: MOG2's tight box
                    out.append(Detection(p.x1, p.y1, p.x2, p.y2, dets[best].score))
                else:  # the blob holds more than the robot (a person touching it, a shadow)
                    out.append(dets[best])
        kept = as_boxes(out)
        for d in dets:
            if d.score >= c.add_score and not (box_iou(as_boxes([d]), kept) >= c.verify_iou).any():
                out.append(d)
        return out


def top_height(det: Detection, depth: np.ndarray, camera: CameraInfo) -> float | None:
    """Height (world z, the floor at 0) of the top edge of ``det``, seen at the box's depth.

    The box's depth is the 30th percentile of its valid depths (the nearer pixels: the
    object, not the wall behind it). None when the box has no valid depth.
    """
    d = depth[det.y1 : det.y2, det.x1 : det.x2].astype(np.float64)
    d = d[d > 0]
    if d.size == 0:
        return None
    z = float(np.percentile(d, 30)) * camera.depth_scale
    u = (det.x1 + det.x2) / 2
    p = np.array([(u - camera.cx) / camera.fx * z, (det.y1 - camera.cy) / camera.fy * z, z, 1.0])
    return float((np.asarray(camera.T_world_camera, float) @ p)[2])


def pseudo_label(
    episode: Episode, teacher: Detector, config: TeacherConfig
) -> list[list[Detection]]:
    """The teacher's checked detections of every frame of ``episode`` (a list per frame)."""
    teacher.reset(episode.background())
    tracker = IoUTracker(config.tracker)
    frames = []
    for t in range(episode.num_frames):
        depth = episode.depth_mm(t)
        dets = teacher.detect(episode.rgb(t), depth)
        if config.max_top_m is not None:
            tops = [top_height(d, depth, episode.camera) for d in dets]
            dets = [
                d for d, h in zip(dets, tops, strict=True) if h is None or h <= config.max_top_m
            ]
        frames.append(tracker.update(dets))
    hits = Counter(d.track_id for dets in frames for d in dets)
    return [[d for d in dets if hits[d.track_id] >= config.min_track_hits] for dets in frames]


def pseudo_label_quality(
    episodes: list[Episode], labels: list[list[list[Detection]]], min_visible: float = 0.25
) -> dict[str, float]:
    """AP50, precision and recall of the teacher's boxes against the true boxes."""
    preds, truths = [], []
    for ep, per_frame in zip(episodes, labels, strict=True):
        preds += [(as_boxes(d), np.array([x.score for x in d], float)) for d in per_frame]
        truths += episode_truth(ep, min_visible)
    out = {"ap50": average_precision(preds, truths)}
    out.update(operating_point(preds, truths, 0.0))
    return out


TEACHERS = ("mog2", "verified")


@dataclass
class PoolLabels:
    """A teacher's boxes on a pool of recordings, and the frames labelled by hand."""

    episodes: list[Episode]
    labels: list[list[list[Detection]]]  # per episode, per frame
    labelled: set[tuple[Path, int]]  # (episode folder, frame) with true boxes
    quality: dict[str, float]  # the teacher's boxes against the true boxes
    info: dict[str, Any]


def label_pool(
    pool: Sequence[str | os.PathLike],
    true_labels: int,
    teacher: str = "mog2",
    teacher_config: TeacherConfig | None = None,
    det_cfg=None,
    cfg=None,
    log=print,
    verifier_image_steps: int = 1500,
) -> PoolLabels:
    """Draw ``true_labels`` frames to label by hand and let a teacher label the whole pool.

    ``teacher``: ``"mog2"`` (MOG2 + tracking + the height check; the hand labels are
    for the student only) or ``"verified"`` (the same MOG2 boxes kept only where a
    detector trained on the hand-labelled frames agrees, :class:`VerifiedMOG2`; ``det_cfg``
    and ``cfg``, a :class:`~sanet.detection.fit.DetectorTrainConfig` whose epochs are
    raised to ``verifier_image_steps`` frames seen, train it).
    """
    from sanet.detection.fit import (
        DetectorTrainConfig,
        gt_labels,
        load_episodes,
        pick_frames,
        train_detector,
    )

    if teacher not in TEACHERS:
        raise ValueError(f"teacher must be one of {TEACHERS}, got {teacher!r}")
    if teacher == "verified" and true_labels < 1:
        raise ValueError("the verified teacher needs true labels to train its verifier (N >= 1)")
    tc = teacher_config or TeacherConfig()
    cfg = cfg or DetectorTrainConfig()
    episodes = load_episodes(pool)
    labelled: set[tuple[Path, int]] = set()
    if true_labels > 0:
        picks = pick_frames(episodes, cfg, gt_labels(cfg.min_visible), n=true_labels)
        labelled = {(episodes[e].path.resolve(), t) for e, t in picks}
    info: dict[str, Any] = {"kind": teacher, "true_labels": true_labels, "config": tc.to_dict()}
    labeller: Detector = BackgroundSubtractionDetector(tc.mog2)
    if teacher == "verified":
        epochs = max(cfg.epochs, -(-verifier_image_steps // true_labels))
        vcfg = replace(cfg, epochs=epochs, val_fraction=0.0, max_images=true_labels)
        log(f"verifier: {len(labelled)} labelled frames, {epochs} epochs")
        verifier, vm = train_detector(pool, det_cfg, vcfg, None, log, frames=sorted(labelled))
        labeller = VerifiedMOG2(verifier, tc)
        info["verifier"] = {"train_seconds": vm["train_seconds"], "epochs": epochs}
    labels = [pseudo_label(ep, labeller, tc) for ep in episodes]
    quality = pseudo_label_quality(episodes, labels, cfg.min_visible)
    log(f"teacher {teacher} on the pool: " + ", ".join(f"{k} {v:.3f}" for k, v in quality.items()))
    info["labelled_frames"] = [[str(p), t] for p, t in sorted(labelled)]
    info["quality"] = quality
    return PoolLabels(episodes, labels, labelled, quality, info)


def train_student(
    pool: Sequence[str | os.PathLike],
    det_cfg,
    cfg,
    true_labels: int,
    out: str | os.PathLike | None = None,
    teacher_config: TeacherConfig | None = None,
    teacher: str = "mog2",
    log=print,
    verifier_image_steps: int = 1500,
):
    """Label the recordings of ``pool`` with a teacher (:func:`label_pool`) and train a
    student on every frame of them: the true boxes on the ``true_labels`` hand-labelled
    frames, the teacher's elsewhere. ``cfg`` is a
    :class:`~sanet.detection.fit.DetectorTrainConfig` (its ``val_fraction`` is set to
    0: the pool is all training data). Returns ``(student, metrics)``; the metrics
    include the teacher's quality on the pool against the true boxes (``"teacher"``).
    """
    from sanet.detection.fit import gt_labels, train_detector

    cfg = replace(cfg, val_fraction=0.0)
    got = label_pool(
        pool, true_labels, teacher, teacher_config, det_cfg, cfg, log, verifier_image_steps
    )
    gt = gt_labels(cfg.min_visible)
    boxes = {
        ep.path.resolve(): [as_boxes(d).astype(np.float32) for d in per]
        for ep, per in zip(got.episodes, got.labels, strict=True)
    }

    def taught(ep: Episode, t: int) -> np.ndarray:
        key = ep.path.resolve()
        return gt(ep, t) if (key, t) in got.labelled else boxes[key][t]

    extra = {"teacher": got.info}
    student, metrics = train_detector(pool, det_cfg, cfg, out, log, labels=taught, extra=extra)
    metrics["teacher"] = got.quality
    return student, metrics
