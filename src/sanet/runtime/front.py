"""The live front end: detect, track and build one SA-Net input per expert, frame by frame.

:class:`ExpertStream` runs a detector and the IoU tracker on each frame and, once it has
the ``T`` frames a sample needs, turns the tracked detections into one input per
detected expert (:func:`expert_inputs`; a confirmed track its detector missed for a
frame or two counts, at its predicted box), the other experts painted over with the
background (:func:`sanet.data.samples.build_sample`, the same code that cuts the training
samples). No detection means an empty result, never a made-up state. The streaming
runtime (:mod:`sanet.runtime.stream`) puts the network behind it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from sanet.data.samples import SampleConfig, build_sample
from sanet.detection.base import (
    Detection,
    Detector,
    Frame,
    as_boxes,
    box_iou,
    set_detector_camera,
)
from sanet.detection.crop import Box, median_background
from sanet.detection.tracking import (
    IoUTracker,
    TrackerConfig,
    enable_candidates,
    split_candidates,
)


@dataclass
class ExpertInput:
    """One detected expert's SA-Net input (compact arrays, see ``build_sample``)."""

    track_id: int | None
    box: Box
    score: float
    sample: dict[str, np.ndarray]
    predicted: bool = False  # the box is the track's prediction (its detector missed it)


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
    camera=None,
    task=None,
) -> list[ExpertInput]:
    """One SA-Net input per expert detected in the last of ``frames`` (oldest first).

    ``detections[k]`` are frame ``k``'s (tracked) detections. Each expert's crops use
    its box in the last frame; in every frame the *other* experts' boxes are masked
    with ``background``. An empty list means no expert was found. ``camera`` (a
    ``CameraInfo``) and ``task`` are needed for calibrated (sanet+) inputs.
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
                d.track_id,
                d.box,
                d.score,
                build_sample(frames, d.box, others, background, cfg, camera, task),
                d.predicted,
            )
        )
    return out


@dataclass
class FrontResult:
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
    ``camera`` (the stream's ``CameraInfo``) and ``task`` are what calibrated (sanet+)
    inputs are computed from; set them per stream. ``max_experts`` (the observed-robot
    count, 0: any) keeps the best-scored detections, and the tracker's candidates and
    predicted boxes only while the frame has fewer than that.
    """

    def __init__(
        self,
        detector: Detector,
        cfg: SampleConfig,
        background: Frame | None = None,
        tracker: TrackerConfig | None = None,
        warmup_frames: int = 30,
        camera=None,
        task=None,
        max_experts: int = 0,
    ):
        self.camera, self.task = camera, task
        self.max_experts = max_experts  # the observed-robot count (0: any)
        if warmup_frames < 1:
            raise ValueError(f"warmup_frames must be >= 1, got {warmup_frames}")
        self.detector, self.cfg, self.background = detector, cfg, background
        self.tracker = IoUTracker(tracker)
        # a trained detector also returns the tracker's candidates (under its operating point)
        self._threshold = enable_candidates(detector, self.tracker.config)
        self.warmup_frames = warmup_frames
        self.reset(background)

    def set_camera(self, camera) -> None:
        """The stream's calibration (a ``CameraInfo`` or None), for calibrated inputs and for
        a detector that reads it (one with ``set_camera``: MOG2 drops the floor by it)."""
        self.camera = camera
        set_detector_camera(self.detector, camera)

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

    def step(self, rgb: np.ndarray, depth: np.ndarray) -> FrontResult:
        dets, cands = split_candidates(self.detector.detect(rgb, depth), self._threshold)
        n = self.max_experts
        if n and len(dets) > n:  # the observed-robot count: the best-scored detections
            dets = sorted(dets, key=lambda d: -d.score)[:n]
        dets = self.tracker.update(dets, depth.shape[:2], cands)
        if n:  # detections first, then candidates that continued a track, then predictions
            dets = dets[:n]
        self.history.append(((rgb, depth), dets))
        if self.needs_background:
            self._warmup.append((rgb, depth))
            if len(self._warmup) < self.warmup_frames:
                return FrontResult(dets)
            self.background = median_background(self._warmup)
            self._warmup = []
        if len(self.history) < self.cfg.num_frames or not dets:
            return FrontResult(dets)
        frames = [f for f, _ in self.history]
        return FrontResult(
            dets,
            expert_inputs(
                frames,
                [d for _, d in self.history],
                self.background,
                self.cfg,
                self.camera,
                self.task,
            ),
        )
