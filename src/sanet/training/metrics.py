"""Per-head scoring: the one place accuracy, per-class recall and balanced accuracy are computed.

``forward`` is about 78 % of patrol actions, so a model that always says ``forward``
scores 78 % accuracy; its balanced accuracy (the mean of the per-class recalls over the
classes present) is 25 %. Every report shows both.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def confusion_matrix(y: np.ndarray, pred: np.ndarray, n: int) -> np.ndarray:
    """Counts ``[true, predicted]`` of an ``n``-class head."""
    m = np.zeros((n, n), dtype=np.int64)
    np.add.at(m, (np.asarray(y, dtype=np.int64), np.asarray(pred, dtype=np.int64)), 1)
    return m


def per_class_recall(conf: np.ndarray) -> np.ndarray:
    """Recall of every class (NaN for classes with no true sample)."""
    conf = np.asarray(conf, dtype=np.float64)
    support = conf.sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(support > 0, np.diag(conf) / support, np.nan)


def balanced_accuracy(y: np.ndarray, pred: np.ndarray, n: int | None = None) -> float:
    """Mean recall over the classes present in ``y`` (NaN when ``y`` is empty)."""
    y, pred = np.asarray(y), np.asarray(pred)
    if len(y) == 0:
        return float("nan")
    n = n or int(max(y.max(), pred.max())) + 1
    return float(np.nanmean(per_class_recall(confusion_matrix(y, pred, n))))


@dataclass
class HeadScore:
    """How one head did on a set of samples."""

    accuracy: float
    balanced: float
    recall: list[float]  # per class, NaN where the class has no sample
    confusion: list[list[int]]

    @classmethod
    def of(cls, y: np.ndarray, pred: np.ndarray, n: int) -> HeadScore:
        conf = confusion_matrix(y, pred, n)
        acc = float(np.mean(np.asarray(y) == np.asarray(pred))) if len(y) else float("nan")
        rec = per_class_recall(conf)
        bal = float(np.nanmean(rec)) if np.any(np.isfinite(rec)) else float("nan")
        return cls(acc, bal, [float(r) for r in rec], conf.tolist())


def score(
    task, y: dict[str, np.ndarray], pred: dict[str, np.ndarray], heads: Sequence[str]
) -> dict[str, HeadScore]:
    """:class:`HeadScore` per head; a prediction of -1 ("no answer") is wrong."""
    sizes = task.head_sizes()
    out = {}
    for h in heads:
        if h not in pred:
            continue
        n = sizes[h]
        p = np.asarray(pred[h])
        s = HeadScore.of(y[h], np.where(p < 0, n, p), n + 1)  # class n: "no answer"
        s.recall = s.recall[:n]
        s.confusion = [row[:n] for row in s.confusion[:n]]
        out[h] = s
    return out


def summarize_folds(fold_accs: list[dict[str, float]]) -> dict[str, dict[str, float]]:
    """Per head: mean and (population) std of per-fold fractions, in percent."""
    heads = sorted({h for a in fold_accs for h in a})
    out = {}
    for h in heads:
        v = np.array([a[h] for a in fold_accs if h in a and np.isfinite(a[h])]) * 100
        if len(v):
            out[h] = {"mean": float(v.mean()), "std": float(v.std()), "folds": len(v)}
    return out


# -- segments: what a trajectory's consumer sees ------------------------------------------
SEGMENT_OVERLAPS = (0.10, 0.25, 0.50)


def _runs(labels: np.ndarray) -> list[tuple[int, int, int]]:
    """``(label, start, stop)`` of every run of equal labels (``stop`` exclusive)."""
    cuts = np.flatnonzero(np.diff(labels) != 0) + 1
    starts = np.r_[0, cuts]
    stops = np.r_[cuts, len(labels)]
    return [(int(labels[a]), int(a), int(b)) for a, b in zip(starts, stops, strict=True)]


def _edit_distance(a: list[int], b: list[int]) -> int:
    """Levenshtein distance between two label sequences."""
    row = list(range(len(b) + 1))
    for i, x in enumerate(a, 1):
        prev, row[0] = row[0], i
        for j, y in enumerate(b, 1):
            prev, row[j] = row[j], min(row[j] + 1, row[j - 1] + 1, prev + (x != y))
    return row[-1]


def sequences(tracks: np.ndarray, frames: np.ndarray) -> list[np.ndarray]:
    """Indices of every unbroken run of consecutive frames of one track, in frame order."""
    n = len(frames)
    frames = np.asarray(frames)
    _, tid = np.unique(np.asarray(tracks).reshape(n, -1), axis=0, return_inverse=True)
    out = []
    for t in np.unique(tid):
        sel = np.flatnonzero(tid.ravel() == t)
        sel = sel[np.argsort(frames[sel], kind="stable")]
        out += [s for s in np.split(sel, np.flatnonzero(np.diff(frames[sel]) != 1) + 1) if len(s)]
    return out


def segment_scores(
    y: np.ndarray, pred: np.ndarray, tracks: np.ndarray, frames: np.ndarray, tolerance: int = 1
) -> dict[str, float]:
    """Segment-level scores of per-frame labels, as action segmentation reports them.

    A trajectory's consumer (an IRL learner, a behaviour parser) sees segments (turn left,
    drive, stop, ...), not frames; a frame score cannot tell a segment missed from one
    decoded a frame late. Over every unbroken run of consecutive frames of a track:

    * ``edit``: the segmental edit score, ``100 * (1 - d / max(len))`` with ``d`` the
      Levenshtein distance between the true and the predicted segment label sequences,
      averaged over the runs (Lea et al., CVPR 2017);
    * ``f1@10`` / ``f1@25`` / ``f1@50``: a predicted segment is a hit when its
      intersection over union with a true segment of the same label, not yet matched, is at
      least 0.10 / 0.25 / 0.50; F1 of hits over predicted and true segments, pooled;
    * ``tolerant``: the share of frames whose predicted label is the true label of a frame
      at most ``tolerance`` frames away in the same run (errors only in the timing of an
      action change are forgiven);
    * ``segments``: the number of true segments.

    Fractions in ``[0, 1]``, like the accuracies (the edit score too).
    """
    y, pred = np.asarray(y), np.asarray(pred)
    hits = {k: 0 for k in SEGMENT_OVERLAPS}
    n_true = n_pred = 0
    edits, tolerant = [], 0
    for sel in sequences(tracks, frames):
        ys, ps = y[sel], pred[sel]
        true, found = _runs(ys), _runs(ps)
        n_true, n_pred = n_true + len(true), n_pred + len(found)
        d = _edit_distance([r[0] for r in true], [r[0] for r in found])
        edits.append(1.0 - d / max(len(true), len(found)))
        for k in SEGMENT_OVERLAPS:
            used = np.zeros(len(true), bool)
            for lab, a, b in found:
                iou = np.array(
                    [
                        (min(b, tb) - max(a, ta)) / (max(b, tb) - min(a, ta))
                        if tl == lab and not used[i]
                        else 0.0
                        for i, (tl, ta, tb) in enumerate(true)
                    ]
                )
                i = int(np.argmax(iou))
                if iou[i] >= k:
                    used[i] = True
                    hits[k] += 1
        for t in range(len(ys)):
            near = ys[max(0, t - tolerance) : t + tolerance + 1]
            tolerant += bool(np.any(near == ps[t]))
    out = {f"f1@{round(100 * k)}": 2 * hits[k] / max(1, n_true + n_pred) for k in hits}
    out["edit"] = float(np.mean(edits)) if edits else float("nan")
    out["tolerant"] = tolerant / len(y) if len(y) else float("nan")
    out["segments"] = float(n_true)
    return out
