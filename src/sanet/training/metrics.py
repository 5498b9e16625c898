"""Per-head scoring: the one place accuracy, per-class recall and balanced accuracy are computed.

``forward`` is about 78 % of patrol actions, so a model that always says ``forward``
scores 78 % accuracy; its balanced accuracy (the mean of the per-class recalls over the
classes present) is 25 %. Every report shows both.
"""

from __future__ import annotations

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


def summarize_folds(fold_accs: list[dict[str, float]]) -> dict[str, dict[str, float]]:
    """Per head: mean and (population) std of per-fold fractions, in percent."""
    heads = sorted({h for a in fold_accs for h in a})
    out = {}
    for h in heads:
        v = np.array([a[h] for a in fold_accs if h in a and np.isfinite(a[h])]) * 100
        if len(v):
            out[h] = {"mean": float(v.mean()), "std": float(v.std()), "folds": len(v)}
    return out
