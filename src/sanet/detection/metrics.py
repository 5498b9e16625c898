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

Detector time covers ``detect`` only (not PNG decoding).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from sanet.detection.base import Detection, Detector, as_boxes, box_iou, valid_box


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


def average_precision(
    predictions: list[tuple[np.ndarray, np.ndarray]],
    truths: list[FrameTruth],
    iou_threshold: float = 0.5,
) -> float:
    """All-point interpolated AP over frames; ``predictions[k] = (boxes (N, 4), scores (N,))``.

    With no positive ground truth the AP is undefined and ``nan`` is returned.
    """
    npos = int(sum((~t.ignore).sum() for t in truths))
    all_scores, all_tp = [], []
    for (boxes, scores), truth in zip(predictions, truths, strict=True):
        outcome, _ = match_frame(as_boxes(boxes), np.asarray(scores, float), truth, iou_threshold)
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
    """Run ``detector`` over every frame of an episode; returns detections and seconds spent."""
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
) -> dict[str, float]:
    """AP50, mean IoU, precision, recall and ms/frame of ``detector`` on ``episodes``.

    ``detector`` may also be a function ``episode -> Detector`` (e.g. the ground-truth
    replay, which is made per episode).
    """
    preds: list[tuple[np.ndarray, np.ndarray]] = []
    truths: list[FrameTruth] = []
    spent, frames = 0.0, 0
    for ep in episodes:
        det = detector if isinstance(detector, Detector) else detector(ep)
        dets, s = run_detector(det, ep, use_background)
        spent += s
        frames += len(dets)
        preds += [(as_boxes(d), np.array([x.score for x in d], float)) for d in dets]
        truths += episode_truth(ep, min_visible)
    metrics = {"ap50": average_precision(preds, truths, 0.5)}
    metrics.update(operating_point(preds, truths, score_threshold, 0.5))
    metrics["ms_per_frame"] = 1000.0 * spent / max(frames, 1)
    metrics["frames"] = float(frames)
    return metrics
