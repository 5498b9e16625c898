"""The baselines as cross-validation methods: they plug into :func:`sanet.training.cv.run_cv`.

The CV engine hands every method the same folds of the same sample cache and scores
their outputs with the same function, so SA-Net, its ablations, ``sanet+`` and these
baselines are compared on identical test samples.

* :class:`CentroidMethod`: calibrated on the fold's training and validation episodes
  (it has nothing to stop early, so SA-Net's validation episodes are training episodes
  here), hard labels for the test samples, ``-1`` (wrong) where its marker was not found.
* :class:`TwoStreamMethod`: the two-stream CNN, action only, trained on the fold's
  training samples with the best epoch kept by validation accuracy.
"""

from __future__ import annotations

import os
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import save_file

from sanet.data.dataset import SampleCache
from sanet.data.format import atomic_write_json
from sanet.experiments.baselines.centroid import episode_blobs, predict_from_blobs
from sanet.experiments.baselines.centroid_eval import (
    CalibrationGrid,
    _episode,
    calibrate,
    scoring_samples,
)
from sanet.experiments.baselines.flow import flow_cache
from sanet.experiments.baselines.two_stream import (
    TwoStreamConfig,
    load_inputs,
    predict_proba,
    train_two_stream,
)
from sanet.training.cv import CVResult, Fold, FoldOutput, plan_folds, run_cv


class CentroidMethod:
    """The centroid method of Bogert & Doshi (see :mod:`.centroid`)."""

    label = "Centroid (Bogert & Doshi)"

    def __init__(self, root: str | os.PathLike, grid: CalibrationGrid | None = None):
        self.root, self.grid = Path(root), grid or CalibrationGrid()

    def config(self) -> dict[str, Any]:
        from dataclasses import asdict

        return {"method": "centroid", "grid": asdict(self.grid)}

    def run_fold(self, cache: SampleCache, fold: Fold, out_dir: Path) -> FoldOutput:
        t0 = time.time()
        samples = scoring_samples(self.root, cache)
        cfg = calibrate(self.root, fold.train_episodes + fold.val_episodes, self.grid, samples)
        t1 = time.time()
        task = cache.task
        heads = (*task.state_heads, "action")
        labels = {h: np.full(len(fold.test), -1, np.int64) for h in heads}
        meta = cache.meta[fold.test]
        detected = 0
        for name in fold.test_episodes:
            ei = cache.episode_names.index(name)
            ep = _episode(self.root, name)
            pred = predict_from_blobs(ep, task, cfg, episode_blobs(ep, [cfg])[0])
            rows = np.flatnonzero(meta[:, 0] == ei)
            f, e = meta[rows, 1], meta[rows, 2]
            for h in heads:
                labels[h][rows] = pred[h][f, e]
            detected += int(pred["detected"][f, e].sum())
        atomic_write_json(out_dir / "centroid_config.json", cfg.to_dict())
        info = {
            "detection_rate": detected / max(1, len(fold.test)),
            "calibrate_s": t1 - t0,
            "test_s": time.time() - t1,
            "train_accuracy": cfg.info["train_accuracy"],
        }
        return FoldOutput(labels=labels, info=info)


class TwoStreamMethod:
    """The two-stream CNN of Rezazadegan et al. (see :mod:`.two_stream`), action only."""

    label = "Two-stream CNN (Rezazadegan et al.)"

    def __init__(self, cfg: TwoStreamConfig | None = None, seed: int = 0, progress: bool = False):
        self.cfg = replace(cfg or TwoStreamConfig(), seed=seed)
        self.progress = progress
        self._flow: tuple[str, np.ndarray] | None = None

    def config(self) -> dict[str, Any]:
        return {"method": "two_stream", "two_stream": self.cfg.to_dict()}

    def run_fold(self, cache: SampleCache, fold: Fold, out_dir: Path) -> FoldOutput:
        t0 = time.time()
        if self._flow is None or self._flow[0] != str(cache.path):
            self._flow = (str(cache.path), flow_cache(cache, self.cfg.flow, progress=self.progress))
        flow = self._flow[1]
        y = torch.from_numpy(cache.targets("action").astype(np.int64))
        ncls = cache.task.head_sizes()["action"]
        xs = {
            k: load_inputs(cache, idx, self.cfg, flow)
            for k, idx in (("tr", fold.train), ("va", fold.val), ("te", fold.test))
        }
        model, hist = train_two_stream(
            *xs["tr"], y[fold.train], ncls, self.cfg, (*xs["va"], y[fold.val])
        )
        p = predict_proba(model, *xs["te"])
        save_file(
            {k: v.contiguous() for k, v in model.state_dict().items()},
            str(out_dir / "two_stream.safetensors"),
        )
        atomic_write_json(
            out_dir / "config.json",
            {
                "two_stream": self.cfg.to_dict(),
                "fold": fold.index,
                "num_classes": ncls,
                "actions": list(cache.task.actions),
            },
        )
        streams = {k: float(np.mean(v.argmax(1) == y[fold.test].numpy())) for k, v in p.items()}
        return FoldOutput(
            probs={"action": p["fused"]},
            info={"history": hist, "stream_accuracy": streams, "train_seconds": time.time() - t0},
        )


def centroid_cv(
    root: str | os.PathLike,
    cache: SampleCache,
    out_dir: str | os.PathLike,
    folds: int = 5,
    seed: int = 0,
    split: str = "episode",
    grid: CalibrationGrid | None = None,
) -> CVResult:
    """k-fold CV of the centroid method on the folds SA-Net gets with the same seed."""
    plan = plan_folds(root, cache, split, folds, seed, val_fraction=0.15)
    return run_cv(root, cache, CentroidMethod(root, grid), plan, out_dir, split=split, seed=seed)


def two_stream_cv(
    root: str | os.PathLike,
    cache: SampleCache,
    out_dir: str | os.PathLike,
    folds: int = 5,
    seed: int = 0,
    cfg: TwoStreamConfig | None = None,
    progress: bool = False,
) -> CVResult:
    """k-fold CV of the two-stream CNN (action only) on SA-Net's folds."""
    method = TwoStreamMethod(cfg, seed, progress)
    plan = plan_folds(root, cache, "episode", folds, seed, method.cfg.val_fraction)
    return run_cv(root, cache, method, plan, out_dir, seed=seed)
