"""Stratified k-fold cross-validation, split by episode (paper Section 4.2, Table 2).

The paper splits frames; consecutive frames of a recording are near-identical, so a
frame split puts almost the same image on both sides and measures memory, not
recognition. Here every episode lies wholly in one fold. Folds are *stratified* by
the episode's vantage point and scenario: episodes of each stratum are dealt out in
turn (in a seeded shuffle), each to the fold that holds the fewest samples among the
folds with the fewest episodes of that stratum, so every fold sees every vantage point
and folds are of similar size. Inside each training part, a further stratified share
of episodes is held out for validation (early stopping, best checkpoint); the test fold
is never looked at during training.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sanet.data.dataset import SampleCache, build_cache, gt_sample_counts
from sanet.data.format import RecordingSet, atomic_write_json
from sanet.training.config import RunConfig
from sanet.training.fit import fit, predict
from sanet.training.report import confusion_matrix, summarize_folds


def episode_strata(root: str | os.PathLike) -> dict[str, str]:
    """Stratum (``vantage/scenario``) of each episode of a data set, by episode name."""
    out = {}
    for ep in RecordingSet(root).episodes():
        out[ep.name] = f"{ep.camera.vantage or '?'}/{ep.info.get('scenario', 'typical')}"
    return out


def stratified_episode_folds(
    episodes: list[str], strata: dict[str, str], sizes: dict[str, int], k: int, seed: int = 0
) -> list[list[str]]:
    """Deal episodes into ``k`` folds, balanced per stratum and by sample count."""
    if k < 2:
        raise ValueError(f"need at least 2 folds, got {k}")
    if len(episodes) < k:
        raise ValueError(
            f"{len(episodes)} episodes cannot fill {k} folds split by episode; generate more episodes"
        )
    rng = np.random.default_rng(seed)
    folds: list[list[str]] = [[] for _ in range(k)]
    load = np.zeros(k)
    by_stratum: dict[str, list[str]] = {}
    for e in sorted(episodes):
        by_stratum.setdefault(strata.get(e, "?"), []).append(e)
    for s in sorted(by_stratum):
        eps = list(by_stratum[s])
        rng.shuffle(eps)
        count = np.zeros(k)
        for e in eps:
            cand = np.flatnonzero(count == count.min())
            f = int(cand[np.argmin(load[cand])])
            folds[f].append(e)
            count[f] += 1
            load[f] += sizes.get(e, 0)
    return [sorted(f) for f in folds]


def fold_plan(
    names: list[str],
    strata: dict[str, str],
    sizes: dict[str, int],
    folds: int,
    seed: int,
    val_fraction: float,
) -> list[tuple[list[str], list[str], list[str]]]:
    """(train, validation, test) episode names of every fold: the one split all methods share.

    Test folds come from :func:`stratified_episode_folds`; inside each training part a
    stratified ``val_fraction`` of episodes (seeded by ``seed + fold``) is held out for
    validation. SA-Net, its ablations and the baselines all call this, so they are
    trained and scored on identical episodes.
    """
    split = stratified_episode_folds(names, strata, sizes, folds, seed)
    plan = []
    for f, test_eps in enumerate(split):
        train_eps = [n for g, fold in enumerate(split) if g != f for n in fold]
        val_eps: list[str] = []
        if val_fraction > 0 and len(train_eps) >= 2:
            kv = max(2, round(1 / val_fraction))
            val_eps = stratified_episode_folds(
                train_eps, strata, sizes, min(kv, len(train_eps)), seed + f
            )[0]
            train_eps = [n for n in train_eps if n not in val_eps]
        plan.append((train_eps, val_eps, test_eps))
    return plan


def cache_episodes(
    root: str | os.PathLike, cache: SampleCache
) -> tuple[list[str], dict[str, str], dict[str, int]]:
    """Episode names of a cache with their strata and sample counts (the inputs of :func:`fold_plan`)."""
    strata = episode_strata(root)
    names = [n for n in cache.episode_names if n in strata]
    sizes = {n: int(np.sum(cache.meta[:, 0] == cache.episode_names.index(n))) for n in names}
    return names, strata, sizes


@dataclass
class CVResult:
    folds: list[dict[str, Any]] = field(default_factory=list)
    summary: dict[str, dict[str, float]] = field(default_factory=dict)
    summary_end_to_end: dict[str, dict[str, float]] | None = (
        None  # detector boxes: misses count wrong
    )
    seconds: float = 0.0


def episode_indices(cache: SampleCache, names: list[str]) -> np.ndarray:
    ids = [cache.episode_names.index(n) for n in names]
    return np.flatnonzero(np.isin(cache.meta[:, 0], ids))


def cross_validate(
    root: str | os.PathLike,
    run: RunConfig,
    out_dir: str | os.PathLike,
    folds: int = 5,
    cache: SampleCache | None = None,
    progress: bool = True,
    label: str = "SA-Net",
    only_folds: list[int] | None = None,
) -> CVResult:
    """k-fold CV of SA-Net on a data set; writes per-fold models, predictions and ``cv.json``."""
    t0 = time.time()
    out = Path(out_dir)
    cache = cache or SampleCache(build_cache(root, run.sample, progress=progress))
    names, strata, sizes = cache_episodes(root, cache)
    # with detector boxes a missed expert makes no sample: count it wrong end to end
    gt_counts = gt_sample_counts(root, run.sample) if run.sample.boxes != "gt" else None
    plan = fold_plan(names, strata, sizes, folds, run.train.seed, run.train.val_fraction)
    result = CVResult()
    for f, (train_eps, val_eps, test_eps) in enumerate(plan):
        if only_folds is not None and f not in only_folds:
            continue
        tr, va, te = (episode_indices(cache, e) for e in (train_eps, val_eps, test_eps))
        fr = fit(cache, tr, va, run, out / f"fold{f}", progress=progress,
                 extra={"fold": f, "test_episodes": test_eps, "val_episodes": val_eps})  # fmt: skip
        probs = predict(fr.model, cache, te)
        fold = {"fold": f, "test_episodes": test_eps, "val_episodes": val_eps, "train_samples": len(tr),
                "val_samples": len(va), "test_samples": len(te), "epochs_run": fr.epochs_run, "accuracy": {},
                "confusion": {}}  # fmt: skip
        for h, p in probs.items():
            y = cache.targets(h)[te]
            pred = p.argmax(1)
            fold["accuracy"][h] = float(np.mean(pred == y)) if len(y) else float("nan")
            fold["confusion"][h] = confusion_matrix(y, pred, p.shape[1]).tolist()
        if gt_counts is not None:
            n_gt = sum(gt_counts.get(e, 0) for e in test_eps)
            fold["gt_test_samples"] = n_gt
            fold["accuracy_end_to_end"] = {h: a * len(te) / n_gt if n_gt else float("nan")
                                           for h, a in fold["accuracy"].items()}  # fmt: skip
        np.savez_compressed(out / f"fold{f}" / "test_predictions.npz", indices=te,
                            **{f"prob_{h}": p for h, p in probs.items()})  # fmt: skip
        result.folds.append(fold)
    result.summary = summarize_folds([f["accuracy"] for f in result.folds])
    if gt_counts is not None:
        result.summary_end_to_end = summarize_folds(
            [f["accuracy_end_to_end"] for f in result.folds]
        )
    result.seconds = time.time() - t0
    atomic_write_json(out / "cv.json", {
        "label": label, "folds": result.folds, "summary": result.summary,
        "summary_end_to_end": result.summary_end_to_end, "boxes": run.sample.boxes, "seconds": result.seconds,
        "run": run.to_dict(), "data": str(root), "num_samples": len(cache), "num_episodes": len(names),
        "split": "stratified by vantage/scenario, split by episode",
    })  # fmt: skip
    return result
