"""Box sources for the sample cache: which boxes cut each expert's crops.

A *box source* (:data:`BoxSource`) gives, for one episode, each
expert's box per frame ``{expert: (F, 4) int64}`` with ``-1`` rows where the expert was
not found; :func:`sanet.data.dataset.build_cache` cuts the crops with it. Ground truth
(:data:`gt_boxes`) is the upper bound and the default; a detector's
boxes (:func:`detector_box_source`) are what inference will see: the detector runs on
every frame, its detections are tracked (boxes scored just under a trained detector's
operating point may continue a confirmed track, and a confirmed track missed for a frame
or two is carried at its predicted box, as the live front end does) and each box is given to the
labelled expert it is (:func:`sanet.detection.source.expert_boxes`), so that the expert's
labels go with it.

This is the data side of detection: it reads episodes and their labels, which the
detection layer below does not import.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable

import numpy as np

from sanet.data.format import Episode
from sanet.detection.base import Detector, DetectorSpec, label_boxes
from sanet.detection.metrics import run_detector
from sanet.detection.source import expert_boxes, make_detector
from sanet.detection.tracking import (
    TRACKER_VERSION,
    TrackerConfig,
    enable_candidates,
    split_candidates,
    track_episode,
)

# A box source gives, for one episode, each expert's box per frame: {expert: (F, 4) int64},
# rows of -1 where the expert was not found in that frame.
BoxSource = Callable[[Episode], dict[int, np.ndarray]]

# Ground-truth boxes from the labels (-1 rows where the expert is not visible): the box
# source of the upper bounds and the default.
gt_boxes: BoxSource = label_boxes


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
    :func:`~sanet.detection.source.expert_boxes` statistics are appended to it.
    """

    threshold = enable_candidates(detector, tracker or TrackerConfig())

    def source(episode) -> dict[int, np.ndarray]:
        dets, _ = run_detector(detector, episode, use_background)
        found, cands = zip(*(split_candidates(d, threshold) for d in dets), strict=True)
        size = (episode.camera.height, episode.camera.width)
        tracked = track_episode(list(found), tracker, size, list(cands))
        boxes, s = expert_boxes(tracked, gt_boxes(episode), episode.num_frames, match_iou)
        if stats is not None:
            stats.append({"episode": episode.name, **s})
        return boxes

    return source


def box_source(spec: str, **kwargs) -> tuple[BoxSource, str]:
    """A box source for ``build_cache`` and its cache name, from ``"gt"``, ``"mog2"`` or a
    detector checkpoint folder (``kwargs`` go to :func:`detector_box_source`)."""
    if DetectorSpec.parse(spec).kind == "gt":
        return gt_boxes, "gt"
    det, name = make_detector(spec)
    # the tracker decides boxes too (predicted boxes for missed frames): part of the name
    tracker = kwargs.get("tracker") or TrackerConfig()
    key = json.dumps([TRACKER_VERSION, tracker.to_dict()], sort_keys=True).encode()
    name = f"{name}-track-{hashlib.sha256(key).hexdigest()[:8]}"
    return detector_box_source(det, **kwargs), name
