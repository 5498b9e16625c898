"""From detections to SA-Net inputs: box sources for the data set cache, and per-expert inputs.

Two consumers need the same thing, boxes per expert:

* **Training** (:func:`sanet.data.dataset.build_cache`) cuts its crops with a *box
  source* ``Episode -> {expert: (F, 4)}``. :func:`detector_box_source` makes one from
  any detector: it runs the detector on every frame, tracks the detections, and
  decides which labelled expert each detected box is. Labels are used *only* for
  that decision (whose state labels go with the box); the box itself is the
  detector's, so training sees the boxes inference will see. A frame where an
  expert was not found is a ``-1`` row, and the cache makes no sample from it.
* **Inference** has no labels: :func:`expert_inputs` (and the streaming
  :class:`ExpertStream`) turn one frame's tracked detections into one SA-Net input per
  detected expert, the other experts painted over with the background
  (:func:`sanet.data.samples.build_sample`). No detection means an empty result, never
  a made-up state.

Which expert a box is: per frame, detections and the experts' label boxes are matched
by the Hungarian method on IoU (a pair needs IoU >= ``match_iou``), with a bonus for
the expert that the detection's whole track matched most often, so a track's identity
settles ambiguous frames (crossings) without forcing a wrong box on an expert.
"""

from __future__ import annotations

import hashlib
import json
from collections import Counter, deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from sanet.data.dataset import BoxSource, gt_boxes
from sanet.data.samples import SampleConfig, build_sample
from sanet.detection.base import Detection, Detector, Frame, as_boxes, box_iou, valid_box
from sanet.detection.crop import Box, median_background
from sanet.detection.metrics import run_detector
from sanet.detection.tracking import IoUTracker, TrackerConfig, track_episode

TRACK_BONUS = 0.5  # added to the IoU of a (detection, expert) pair that agrees with the track


def _gt_frame(gt: dict[int, np.ndarray], t: int) -> tuple[list[int], np.ndarray]:
    experts = [e for e in sorted(gt) if valid_box(gt[e][t])]
    return experts, np.array([gt[e][t] for e in experts], float).reshape(-1, 4)


def _match(iou: np.ndarray, bonus: np.ndarray, match_iou: float) -> list[tuple[int, int]]:
    if iou.size == 0:
        return []
    rows, cols = linear_sum_assignment(-(iou + bonus))
    return [(r, c) for r, c in zip(rows, cols, strict=True) if iou[r, c] >= match_iou]


def track_experts(
    tracked: list[list[Detection]], gt: dict[int, np.ndarray], match_iou: float = 0.3
) -> dict[int, int]:
    """Track id -> the expert its detections matched most often (tracks that never matched are absent)."""
    votes: dict[int, Counter] = {}
    for t, dets in enumerate(tracked):
        experts, gboxes = _gt_frame(gt, t)
        iou = box_iou(as_boxes(dets), gboxes)
        for d, g in _match(iou, np.zeros_like(iou), match_iou):
            if dets[d].track_id is not None:
                votes.setdefault(dets[d].track_id, Counter())[experts[g]] += 1
    return {tid: c.most_common(1)[0][0] for tid, c in votes.items()}


def expert_boxes(
    tracked: list[list[Detection]],
    gt: dict[int, np.ndarray],
    num_frames: int,
    match_iou: float = 0.3,
) -> tuple[dict[int, np.ndarray], dict[str, float]]:
    """Each expert's detected box per frame ``{expert: (F, 4) int64}`` (-1 rows: not found).

    Also returns statistics: ``found`` (fraction of labelled boxes given a detected
    box) and ``track_agreement`` (fraction of those whose track's expert agrees).
    """
    owner = track_experts(tracked, gt, match_iou)
    out = {e: np.full((num_frames, 4), -1, np.int64) for e in gt}
    labelled = found = agree = 0
    for t in range(num_frames):
        dets = tracked[t] if t < len(tracked) else []
        experts, gboxes = _gt_frame(gt, t)
        labelled += len(experts)
        iou = box_iou(as_boxes(dets), gboxes)
        bonus = np.array(
            [[TRACK_BONUS * (owner.get(d.track_id) == e) for e in experts] for d in dets]
        ).reshape(iou.shape)
        for di, gi in _match(iou, bonus, match_iou):
            out[experts[gi]][t] = dets[di].box
            found += 1
            agree += int(owner.get(dets[di].track_id) == experts[gi])
    stats = {
        "found": found / labelled if labelled else float("nan"),
        "track_agreement": agree / found if found else float("nan"),
    }
    return out, stats


def detector_box_source(
    detector: Detector,
    tracker: TrackerConfig | None = None,
    match_iou: float = 0.3,
    use_background: bool = True,
    stats: list[dict[str, float]] | None = None,
) -> BoxSource:
    """A :data:`~sanet.data.dataset.BoxSource` that detects and tracks, for ``build_cache``.

    ``use_background`` hands the episode's stored background to the detector's
    ``reset`` (MOG2 needs no warm-up then). If ``stats`` is a list, each episode's
    :func:`expert_boxes` statistics are appended to it.
    """

    def source(episode) -> dict[int, np.ndarray]:
        dets, _ = run_detector(detector, episode, use_background)
        boxes, s = expert_boxes(
            track_episode(dets, tracker), gt_boxes(episode), episode.num_frames, match_iou
        )
        if stats is not None:
            stats.append({"episode": episode.name, **s})
        return boxes

    return source


def make_detector(
    spec: str, onnx: bool = False, episode=None, threads: int | None = None
) -> tuple[Detector, str]:
    """A detector and a name for its boxes from ``"gt"``, ``"mog2"``, a checkpoint folder, or
    ``"mog2+FOLDER"`` (MOG2's boxes checked by that checkpoint, :class:`~sanet.detection.
    pseudo.VerifiedMOG2`).

    ``"gt"`` needs the ``episode`` whose labels it replays. ``onnx`` runs a checkpoint's
    exported ``model.onnx`` with ONNX Runtime (``threads``: its intra-op threads). The name (part of the sample cache key)
    changes whenever the detector's config or weights change, so a cache is never
    reused for different boxes.
    """
    if spec == "gt":
        if episode is None:
            raise ValueError("the ground-truth detector replays one episode's labels; pass it")
        from sanet.detection.base import GroundTruthDetector

        return GroundTruthDetector.for_episode(episode), "gt"
    if spec == "mog2":
        from sanet.detection.mog2 import BackgroundSubtractionDetector

        det = BackgroundSubtractionDetector()
        key = json.dumps(det.config.to_dict(), sort_keys=True)
        return det, "mog2-" + _digest(key.encode())
    if spec.startswith("mog2+"):  # MOG2's boxes, kept where a trained detector agrees
        from sanet.detection.pseudo import TeacherConfig, VerifiedMOG2

        verifier, name = make_detector(spec[len("mog2+") :], onnx, episode, threads)
        cfg = TeacherConfig()
        key = json.dumps(cfg.to_dict(), sort_keys=True, default=str)
        return VerifiedMOG2(verifier, cfg), f"mog2-{_digest(key.encode())}+{name}"
    from sanet.detection.trained import CONFIG_NAME, WEIGHTS_NAME, load_detector

    path = Path(spec)
    if not path.is_dir():
        raise FileNotFoundError(
            f"{spec}: not 'gt', 'mog2', 'mog2+FOLDER' or a detector checkpoint folder"
        )
    digest = _digest((path / CONFIG_NAME).read_bytes() + (path / WEIGHTS_NAME).read_bytes())
    if onnx:
        from sanet.detection.export import OnnxDetector

        det: Detector = OnnxDetector.from_checkpoint(path, threads)
    else:
        det = load_detector(path)
    return det, f"detector-{det.config.arch}-{digest}"


def box_source(spec: str, **kwargs) -> tuple[BoxSource, str]:
    """A box source for ``build_cache`` and its cache name, from ``"gt"``, ``"mog2"`` or a
    detector checkpoint folder (``kwargs`` go to :func:`detector_box_source`)."""
    if spec == "gt":
        return gt_boxes, "gt"
    det, name = make_detector(spec)
    return detector_box_source(det, **kwargs), name


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:12]


# -- inference: one input per detected expert --------------------------------------------
@dataclass
class ExpertInput:
    """One detected expert's SA-Net input (compact arrays, see ``build_sample``)."""

    track_id: int | None
    box: Box
    score: float
    sample: dict[str, np.ndarray]


def _same_expert(d: Detection, dets: list[Detection]) -> int | None:
    """Index in ``dets`` of the detection that is ``d``'s expert (by track id, else best IoU)."""
    if d.track_id is not None:
        return next((i for i, x in enumerate(dets) if x.track_id == d.track_id), None)
    iou = box_iou(as_boxes([d]), as_boxes(dets))[0] if dets else np.zeros(0)
    return int(np.argmax(iou)) if iou.size and iou.max() > 0 else None


def expert_inputs(
    frames: list[Frame],
    detections: list[list[Detection]],
    background: Frame | None,
    cfg: SampleConfig,
) -> list[ExpertInput]:
    """One SA-Net input per expert detected in the last of ``frames`` (oldest first).

    ``detections[k]`` are frame ``k``'s (tracked) detections. Each expert's crops use
    its box in the last frame; in every frame the *other* experts' boxes are masked
    with ``background``. An empty list means no expert was found.
    """
    if len(frames) != cfg.num_frames or len(detections) != len(frames):
        raise ValueError(f"need {cfg.num_frames} frames and as many detection lists")
    out = []
    for i, d in enumerate(detections[-1]):
        others = []
        for k, dets in enumerate(detections):
            me = i if k == len(detections) - 1 else _same_expert(d, dets)
            others.append([x.box for j, x in enumerate(dets) if j != me])
        out.append(
            ExpertInput(
                d.track_id, d.box, d.score, build_sample(frames, d.box, others, background, cfg)
            )
        )
    return out


@dataclass
class FrameResult:
    """What one streamed frame gave: its tracked detections and the experts' inputs."""

    detections: list[Detection]
    inputs: list[ExpertInput] = field(default_factory=list)

    @property
    def found(self) -> bool:
        """False when no expert could be given to SA-Net in this frame."""
        return bool(self.inputs)


class ExpertStream:
    """Detect, track and build per-expert inputs frame by frame (the live pipeline's front end).

    Until ``cfg.num_frames`` frames have been seen, results have detections but no
    inputs (``found`` is False). Masking needs the scene's background: without a stored
    one (and with ``cfg.mask_others``), the first ``warmup_frames`` frames are collected
    and their per-pixel median becomes the background; until then no inputs are made.
    """

    def __init__(
        self,
        detector: Detector,
        cfg: SampleConfig,
        background: Frame | None = None,
        tracker: TrackerConfig | None = None,
        warmup_frames: int = 30,
    ):
        if warmup_frames < 1:
            raise ValueError(f"warmup_frames must be >= 1, got {warmup_frames}")
        self.detector, self.cfg, self.background = detector, cfg, background
        self.tracker = IoUTracker(tracker)
        self.warmup_frames = warmup_frames
        self.reset(background)

    def reset(self, background: Frame | None = None) -> None:
        """Start a new recording (``background``: the scene without experts, for masking)."""
        self.background = background if background is not None else self.background
        self.detector.reset(self.background)
        self.tracker.reset()
        self.history: deque[tuple[Frame, list[Detection]]] = deque(maxlen=self.cfg.num_frames)
        self._warmup: list[Frame] = []

    @property
    def needs_background(self) -> bool:
        return self.cfg.mask_others and self.background is None

    def step(self, rgb: np.ndarray, depth: np.ndarray) -> FrameResult:
        dets = self.tracker.update(self.detector.detect(rgb, depth))
        self.history.append(((rgb, depth), dets))
        if self.needs_background:
            self._warmup.append((rgb, depth))
            if len(self._warmup) < self.warmup_frames:
                return FrameResult(dets)
            self.background = median_background(self._warmup)
            self._warmup = []
        if len(self.history) < self.cfg.num_frames or not dets:
            return FrameResult(dets)
        frames = [f for f, _ in self.history]
        return FrameResult(
            dets, expert_inputs(frames, [d for _, d in self.history], self.background, self.cfg)
        )
