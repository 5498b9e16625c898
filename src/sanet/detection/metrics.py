"""How good a detector is: AP at IoU 0.5, box IoU, and time per frame, on recordings.

* **AP50** is the area under the precision-recall curve of all detections ranked by
  score, with the all-point interpolated envelope (PASCAL VOC 2010+, the same
  integration COCO approximates with 101 points). A detection is a true positive when
  its best still-unmatched ground-truth box has IoU >= 0.5.
* Experts that are barely visible (``visible < min_visible``, e.g. behind the other
  expert or half out of the frame) are *ignored*: finding them is not rewarded and not
  punished, as for VOC's "difficult" objects. ``min_visible`` matches the data set's
  sample threshold, so the metric counts the experts SA-Net would be asked about.
* **Mean IoU** of matched pairs, **precision** and **recall** are taken at the
  operating point, the detections with ``score >= score_threshold`` that a box source
  would use.
* **AP50 per size bucket** (:data:`SIZE_BUCKETS`, by box height in pixels: far robots
  under 30 px, 30-60, over 60), COCO's way: ground truth outside the bucket is ignored,
  and so is an unmatched detection whose own height is outside it.
* **False positives per frame** at the operating point: detections that match no
  expert (ignored experts included). With the recording's stored instance masks and
  background, :func:`distractor_boxes` finds what else moves (a person walking by:
  pixels whose depth leaves the background's and that are no expert's), and
  :func:`static_distractor_boxes` where the recorded distractor boxes stand; the false
  positives lying on those are counted apart (``fp_distractor_per_frame``).

Detector time covers ``detect`` only (not PNG decoding).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from sanet.detection.base import (
    Detection,
    Detector,
    as_boxes,
    box_iou,
    cover,
    set_detector_camera,
    valid_box,
)

# (name, min height, max height) in pixels, min inclusive, max exclusive
SIZE_BUCKETS: tuple[tuple[str, float, float], ...] = (
    ("under30", 0.0, 30.0),
    ("30to60", 30.0, 60.0),
    ("over60", 60.0, float("inf")),
)


@dataclass
class FrameTruth:
    """The ground truth of one frame: boxes ``(N, 4)`` and which of them are ignored."""

    boxes: np.ndarray
    ignore: np.ndarray  # (N,) bool


def match_frame(
    pred: np.ndarray, scores: np.ndarray, truth: FrameTruth, iou_threshold: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """Greedy matching by descending score (COCO style).

    Returns per prediction an outcome (1 = true positive, 0 = false positive, -1 =
    ignored: it matched an ignored box) and the IoU of its match (0 if none).
    """
    order = np.argsort(-scores, kind="stable")
    iou = box_iou(pred, truth.boxes)
    taken = np.zeros(len(truth.boxes), bool)
    outcome = np.zeros(len(pred), np.int64)
    matched_iou = np.zeros(len(pred))
    for i in order:
        if len(truth.boxes) == 0:
            break
        cand = np.where(~taken & ~truth.ignore, iou[i], -1.0)
        j = int(np.argmax(cand))
        if cand[j] >= iou_threshold:
            taken[j] = True
            outcome[i], matched_iou[i] = 1, iou[i, j]
        elif np.any(truth.ignore & (iou[i] >= iou_threshold)):
            outcome[i] = -1
    return outcome, matched_iou


def _heights(boxes: np.ndarray) -> np.ndarray:
    return boxes[:, 3] - boxes[:, 1]


def in_bucket(truths: list[FrameTruth], lo: float, hi: float) -> list[FrameTruth]:
    """The ground truth with boxes whose height is outside ``[lo, hi)`` ignored."""
    out = []
    for t in truths:
        h = _heights(t.boxes)
        out.append(FrameTruth(t.boxes, t.ignore | (h < lo) | (h >= hi)))
    return out


def average_precision(
    predictions: list[tuple[np.ndarray, np.ndarray]],
    truths: list[FrameTruth],
    iou_threshold: float = 0.5,
    height_range: tuple[float, float] | None = None,
) -> float:
    """All-point interpolated AP over frames; ``predictions[k] = (boxes (N, 4), scores (N,))``.

    With ``height_range = (lo, hi)``, the AP of the experts whose box height is in
    ``[lo, hi)``: others are ignored, as are unmatched detections outside the range.
    With no positive ground truth the AP is undefined and ``nan`` is returned.
    """
    if height_range is not None:
        truths = in_bucket(truths, *height_range)
    npos = int(sum((~t.ignore).sum() for t in truths))
    all_scores, all_tp = [], []
    for (boxes, scores), truth in zip(predictions, truths, strict=True):
        boxes = as_boxes(boxes)
        outcome, _ = match_frame(boxes, np.asarray(scores, float), truth, iou_threshold)
        if height_range is not None:
            h = _heights(boxes)
            outside = (h < height_range[0]) | (h >= height_range[1])
            outcome = np.where((outcome == 0) & outside, -1, outcome)
        keep = outcome >= 0
        all_scores.append(np.asarray(scores, float)[keep])
        all_tp.append(outcome[keep])
    if npos == 0:
        return float("nan")
    scores = np.concatenate(all_scores) if all_scores else np.zeros(0)
    tp = np.concatenate(all_tp) if all_tp else np.zeros(0)
    if len(scores) == 0:
        return 0.0
    order = np.argsort(-scores, kind="stable")
    tp = tp[order].astype(np.float64)
    ctp, cfp = np.cumsum(tp), np.cumsum(1.0 - tp)
    recall = ctp / npos
    precision = ctp / np.maximum(ctp + cfp, 1e-12)
    # precision envelope: the best precision at any recall >= r, integrated over recall
    r = np.concatenate([[0.0], recall, [1.0]])
    p = np.concatenate([[0.0], precision, [0.0]])
    p = np.maximum.accumulate(p[::-1])[::-1]
    steps = np.where(r[1:] != r[:-1])[0]
    return float(np.sum((r[steps + 1] - r[steps]) * p[steps + 1]))


def operating_point(
    predictions: list[tuple[np.ndarray, np.ndarray]],
    truths: list[FrameTruth],
    score_threshold: float,
    iou_threshold: float = 0.5,
) -> dict[str, float]:
    """Precision, recall and mean matched IoU of the detections with ``score >= threshold``."""
    tp = fp = 0
    ious: list[float] = []
    npos = int(sum((~t.ignore).sum() for t in truths))
    for (boxes, scores), truth in zip(predictions, truths, strict=True):
        scores = np.asarray(scores, float)
        keep = scores >= score_threshold
        outcome, miou = match_frame(as_boxes(boxes)[keep], scores[keep], truth, iou_threshold)
        tp += int((outcome == 1).sum())
        fp += int((outcome == 0).sum())
        ious += miou[outcome == 1].tolist()
    return {
        "precision": tp / (tp + fp) if tp + fp else float("nan"),
        "recall": tp / npos if npos else float("nan"),
        "mean_iou": float(np.mean(ious)) if ious else float("nan"),
    }


def false_positives(
    predictions: list[tuple[np.ndarray, np.ndarray]],
    truths: list[FrameTruth],
    score_threshold: float,
    distractors: list[np.ndarray] | None = None,
    iou_threshold: float = 0.5,
    min_cover: float = 0.3,
) -> dict[str, float]:
    """False positives per frame at the operating point (detections matching no expert).

    With ``distractors`` (per frame, boxes ``(K, 4)`` of things that are not experts),
    also those on a distractor: at least ``min_cover`` of the detection's area lies in
    one distractor's box.
    """
    fp = on = 0
    for k, ((boxes, scores), truth) in enumerate(zip(predictions, truths, strict=True)):
        boxes, scores = as_boxes(boxes), np.asarray(scores, float)
        keep = scores >= score_threshold
        boxes, scores = boxes[keep], scores[keep]
        outcome, _ = match_frame(boxes, scores, truth, iou_threshold)
        # a box on an ignored expert (barely visible) is not a false positive either
        near_ignored = (box_iou(boxes, truth.boxes[truth.ignore]) >= iou_threshold).any(axis=1)
        wrong = (outcome == 0) & ~near_ignored
        fp += int(wrong.sum())
        if distractors is not None and wrong.any():
            on += int((cover(boxes[wrong], as_boxes(distractors[k])) >= min_cover).any(1).sum())
    n = max(len(predictions), 1)
    out = {"fp_per_frame": fp / n}
    if distractors is not None:
        out["fp_distractor_per_frame"] = on / n
    return out


def static_distractor_boxes(episode, task) -> np.ndarray:
    """Pixel boxes ``(K, 4)`` surely holding the static distractors an episode records.

    The patrol world's ``boxes`` scenario records each box's grid cell and size
    (``episode.info["boxes"]``) but not its place inside the cell, so the region is the
    projection of the cell's whole footprint up to the box's height, clipped to the image
    (boxes partly behind the camera are left out).
    """
    cam = episode.camera
    out = []
    for b in episode.info.get("boxes", []) or []:
        cell, size = b.get("cell"), b.get("size")
        if cell is None or size is None or len(cell) != 2 or len(task.cell_size) != 2:
            continue
        cx, cy = task.cell_center(tuple(cell))
        hx, hy = task.cell_size[0] / 2, task.cell_size[1] / 2
        corners = np.array(
            [
                [cx + sx * hx, cy + sy * hy, z]
                for sx in (-1, 1)
                for sy in (-1, 1)
                for z in (0, size[2])
            ]
        )
        uv, depth = cam.project(corners)
        if (depth <= 0.05).any():
            continue
        x1, y1 = np.clip(uv.min(axis=0), 0, [cam.width, cam.height])
        x2, y2 = np.clip(uv.max(axis=0), 0, [cam.width, cam.height])
        if x2 > x1 and y2 > y1:
            out.append([x1, y1, x2, y2])
    return np.array(out, float).reshape(-1, 4)


def distractor_boxes(
    episode,
    t: int,
    depth_diff_mm: float = 80.0,
    depth_diff_rel: float = 0.05,
    min_area: int = 80,
    expert_margin: int = 3,
) -> np.ndarray:
    """Boxes ``(K, 4)`` of the things in frame ``t`` that move and are no expert (people).

    Foreground is where the depth leaves the stored background's by more than
    ``max(depth_diff_mm, depth_diff_rel * depth)``; the experts' stored instance masks
    (grown by ``expert_margin`` px) are taken out, and what is left is grouped into
    connected parts of at least ``min_area`` px. Empty without a stored background.
    Static distractors are part of the background: see :func:`static_distractor_boxes`.
    """
    bg = episode.background()
    if bg is None:
        return np.zeros((0, 4))
    bg_depth = bg[1].astype(np.float32)
    depth = episode.depth_mm(t).astype(np.float32)
    tol = np.maximum(depth_diff_mm, depth_diff_rel * bg_depth)
    fg = (depth > 0) & (bg_depth > 0) & (np.abs(depth - bg_depth) > tol)
    experts = (episode.mask(t) > 0).astype(np.uint8)
    if expert_margin > 0:
        k = 2 * expert_margin + 1
        experts = cv2.dilate(experts, np.ones((k, k), np.uint8))
    fg = cv2.morphologyEx(
        (fg & (experts == 0)).astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)
    )
    _, _, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
    return np.array(
        [[x, y, x + w, y + h] for x, y, w, h, a in stats[1:].tolist() if a >= min_area], float
    ).reshape(-1, 4)


def episode_truth(episode, min_visible: float = 0.25) -> list[FrameTruth]:
    """Per-frame ground truth of an episode from its labels (low-visibility boxes ignored)."""
    boxes: list[list[np.ndarray]] = [[] for _ in range(episode.num_frames)]
    ignore: list[list[bool]] = [[] for _ in range(episode.num_frames)]
    lab = episode.labels
    for k in range(len(lab["frame"])):
        b = np.array([lab["x1"][k], lab["y1"][k], lab["x2"][k], lab["y2"][k]])
        if valid_box(b):
            t = int(lab["frame"][k])
            boxes[t].append(b)
            ignore[t].append(bool(lab["visible"][k] < min_visible))
    return [
        FrameTruth(np.array(b, float).reshape(-1, 4), np.array(i, bool))
        for b, i in zip(boxes, ignore, strict=True)
    ]


def run_detector(
    detector: Detector, episode, use_background: bool = True
) -> tuple[list[list[Detection]], float]:
    """Run ``detector`` over every frame of an episode (given the episode's calibration, as
    the live runtime gives it its stream's); returns detections and seconds spent."""
    set_detector_camera(detector, episode.camera)
    detector.reset(episode.background() if use_background else None)
    out, spent = [], 0.0
    for t in range(episode.num_frames):
        rgb, depth = episode.rgb(t), episode.depth_mm(t)
        t0 = time.perf_counter()
        out.append(detector.detect(rgb, depth))
        spent += time.perf_counter() - t0
    return out, spent


def evaluate_detector(
    detector: Detector | Callable[[Any], Detector],
    episodes: Iterable,
    score_threshold: float = 0.5,
    min_visible: float = 0.25,
    use_background: bool = True,
    distractors: bool = False,
    task=None,
) -> dict[str, float]:
    """AP50 (overall and per :data:`SIZE_BUCKETS`), mean IoU, precision, recall, false
    positives per frame and ms/frame of ``detector`` on ``episodes``.

    ``detector`` may also be a function ``episode -> Detector`` (e.g. the ground-truth
    replay, which is made per episode). ``distractors`` also counts the false positives
    on people and other movers (:func:`distractor_boxes`; needs instance masks) and, with
    the data set's ``task``, on the static boxes an episode records
    (:func:`static_distractor_boxes`).
    """
    preds: list[tuple[np.ndarray, np.ndarray]] = []
    truths: list[FrameTruth] = []
    regions: list[np.ndarray] = []
    spent, frames = 0.0, 0
    for ep in episodes:
        det = detector if isinstance(detector, Detector) else detector(ep)
        dets, s = run_detector(det, ep, use_background)
        spent += s
        frames += len(dets)
        preds += [(as_boxes(d), np.array([x.score for x in d], float)) for d in dets]
        truths += episode_truth(ep, min_visible)
        if distractors:
            static = static_distractor_boxes(ep, task) if task is not None else np.zeros((0, 4))
            regions += [
                np.concatenate([distractor_boxes(ep, t), static]) for t in range(ep.num_frames)
            ]
    metrics = {"ap50": average_precision(preds, truths, 0.5)}
    for name, lo, hi in SIZE_BUCKETS:
        metrics[f"ap50_{name}"] = average_precision(preds, truths, 0.5, (lo, hi))
    metrics.update(operating_point(preds, truths, score_threshold, 0.5))
    metrics.update(
        false_positives(preds, truths, score_threshold, regions if distractors else None)
    )
    metrics["ms_per_frame"] = 1000.0 * spent / max(frames, 1)
    metrics["frames"] = float(frames)
    return metrics
