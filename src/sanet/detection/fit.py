"""Training a detector on a recorded data set's label boxes (one class: expert).

Episodes are split first (a seeded fraction held out), so evaluation never sees a
frame of a training episode: consecutive frames are nearly identical and a frame-level
split would overstate accuracy. Training frames are drawn at random from all training
episodes (``max_images`` in all, mostly frames that show an expert), decoded once and
kept in memory. The
targets of a frame are the label boxes of experts with ``visible >= min_visible``;
barely visible experts are neither taught as objects nor counted against the
detector when it is evaluated (see :mod:`sanet.detection.metrics`).

The paper trained a Faster R-CNN on 500 labelled frames and used its boxes to train
YOLO (teacher to student). That is not offered here: in simulation every frame is
labelled, so pseudo-labels cannot beat the labels; it was not measured.

Augmentation: horizontal flips (a hallway seen mirrored is still a hallway) and a
brightness/contrast jitter like the sensor's exposure changes.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sanet.data.format import Episode, RecordingSet
from sanet.detection.base import valid_box
from sanet.detection.metrics import evaluate_detector
from sanet.detection.models import (
    TrainedDetector,
    TrainedDetectorConfig,
    build_model,
    frame_tensor,
    save_detector,
)


@dataclass(frozen=True)
class DetectorTrainConfig:
    """How a detector is trained (optimiser AdamW with a one-cycle learning rate)."""

    epochs: int = 12
    batch_size: int = 8
    lr: float = 2e-3
    weight_decay: float = 1e-4
    max_images: int = 160
    empty_fraction: float = 0.1  # share of training frames without any visible expert
    val_fraction: float = 0.25
    min_visible: float = 0.25
    hflip: bool = True
    jitter: float = 0.2
    seed: int = 0
    max_steps: int | None = None  # stop early after this many optimiser steps (tests)

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1 or self.max_images < 1:
            raise ValueError("epochs, batch_size and max_images must be >= 1")
        if self.lr <= 0 or self.weight_decay < 0:
            raise ValueError("lr must be positive and weight_decay >= 0")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        if not 0.0 <= self.empty_fraction <= 1.0:
            raise ValueError(f"empty_fraction must be in [0, 1], got {self.empty_fraction}")
        if not 0.0 <= self.min_visible <= 1.0 or not 0.0 <= self.jitter < 1.0:
            raise ValueError("min_visible must be in [0, 1] and jitter in [0, 1)")
        if self.max_steps is not None and self.max_steps < 1:
            raise ValueError("max_steps must be >= 1 or None")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def split_episodes(n: int, val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """Seeded split of ``n`` episode indices into (train, held-out); both sorted.

    With ``val_fraction > 0`` and at least two episodes, at least one is held out.
    """
    order = np.random.default_rng(seed).permutation(n)
    k = 0 if val_fraction == 0 or n < 2 else max(1, int(round(val_fraction * n)))
    return sorted(int(i) for i in order[k:]), sorted(int(i) for i in order[:k])


def frame_boxes(episode: Episode, t: int, min_visible: float) -> np.ndarray:
    """The label boxes ``(N, 4)`` float32 of the experts visible enough in frame ``t``."""
    lab = episode.labels
    sel = (lab["frame"] == t) & (lab["visible"] >= min_visible)
    boxes = np.stack([lab[k][sel] for k in ("x1", "y1", "x2", "y2")], axis=1).reshape(-1, 4)
    return np.array([b for b in boxes if valid_box(b)], np.float32).reshape(-1, 4)


def load_frames(
    episodes: list[Episode], cfg: DetectorTrainConfig, det_cfg: TrainedDetectorConfig
) -> list[tuple[torch.Tensor, np.ndarray]]:
    """``max_images`` (input tensor, boxes) pairs drawn at random from ``episodes``.

    Frames showing an expert are preferred: at most ``empty_fraction`` of the draw is
    empty frames (many recordings are mostly an empty hallway, which teaches little).
    """
    full, empty = [], []
    for ei, ep in enumerate(episodes):
        for t in range(ep.num_frames):
            (full if len(frame_boxes(ep, t, cfg.min_visible)) else empty).append((ei, t))
    rng = np.random.default_rng(cfg.seed)
    n_empty = min(len(empty), int(round(cfg.empty_fraction * cfg.max_images)))
    n_full = min(len(full), cfg.max_images - n_empty)
    n_empty = min(len(empty), cfg.max_images - n_full)  # top up when few frames show experts
    pick = [full[i] for i in rng.choice(len(full), n_full, replace=False)] if n_full else []
    pick += [empty[i] for i in rng.choice(len(empty), n_empty, replace=False)] if n_empty else []
    out = []
    for ei, t in sorted(pick):
        ep = episodes[ei]
        x = frame_tensor(ep.rgb(t), ep.depth_mm(t), det_cfg)
        out.append((x, frame_boxes(ep, t, cfg.min_visible)))
    return out


def _augment(
    x: torch.Tensor, boxes: np.ndarray, cfg: DetectorTrainConfig, g: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    b = torch.from_numpy(boxes.copy())
    if cfg.hflip and float(torch.rand(1, generator=g)) < 0.5:
        w = x.shape[-1]
        x = x.flip(-1)
        b = torch.stack([w - b[:, 2], b[:, 1], w - b[:, 0], b[:, 3]], dim=1) if len(b) else b
    if cfg.jitter > 0:
        gain = 1.0 + (float(torch.rand(1, generator=g)) * 2 - 1) * cfg.jitter
        contrast = 1.0 + (float(torch.rand(1, generator=g)) * 2 - 1) * cfg.jitter
        rgb = x[:3]
        mean = rgb.mean()
        x = x.clone()
        x[:3] = (((rgb - mean) * contrast + mean) * gain).clamp(0.0, 1.0)
    return x, b.reshape(-1, 4)


def fit(
    model: torch.nn.Module,
    frames: list[tuple[torch.Tensor, np.ndarray]],
    cfg: DetectorTrainConfig,
    log=print,
) -> dict[str, float]:
    """Train ``model`` in place on ``frames``; returns the last epoch's mean losses."""
    torch.manual_seed(cfg.seed)
    g = torch.Generator().manual_seed(cfg.seed)
    steps_per_epoch = math.ceil(len(frames) / cfg.batch_size)
    total = cfg.epochs * steps_per_epoch
    if cfg.max_steps is not None:
        total = min(total, cfg.max_steps)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=total)
    model.train()
    step, last = 0, {}
    for epoch in range(cfg.epochs):
        order = torch.randperm(len(frames), generator=g).tolist()
        sums: dict[str, float] = {}
        t0 = time.perf_counter()
        for s in range(steps_per_epoch):
            batch = [frames[i] for i in order[s * cfg.batch_size : (s + 1) * cfg.batch_size]]
            xs, ts = [], []
            for x, boxes in batch:
                x, b = _augment(x, boxes, cfg, g)
                xs.append(x)
                ts.append({"boxes": b, "labels": torch.ones(len(b), dtype=torch.int64)})
            losses = model(xs, ts)
            loss = sum(losses.values())
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            opt.step()
            sched.step()
            for k, v in losses.items():
                sums[k] = sums.get(k, 0.0) + float(v.detach())
            step += 1
            if step >= total:
                break
        last = {k: v / (s + 1) for k, v in sums.items()}
        log(
            f"epoch {epoch + 1}/{cfg.epochs}: "
            + ", ".join(f"{k} {v:.3f}" for k, v in last.items())
            + f" ({time.perf_counter() - t0:.1f} s)"
        )
        if step >= total:
            break
    model.eval()
    return last


def train_detector(
    root: str | os.PathLike,
    det_cfg: TrainedDetectorConfig,
    cfg: DetectorTrainConfig,
    out: str | os.PathLike | None = None,
    log=print,
) -> tuple[TrainedDetector, dict[str, Any]]:
    """Train on the training episodes of ``root``, evaluate on the held-out ones, save to ``out``.

    Returns the detector and the metrics (AP50 etc. on held-out episodes, training time).
    """
    rs = RecordingSet(root)
    episodes = rs.episodes()
    if not episodes:
        raise ValueError(f"{root}: the data set has no complete episodes")
    train_idx, val_idx = split_episodes(len(episodes), cfg.val_fraction, cfg.seed)
    h, w = episodes[0].rgb(0).shape[:2]
    if tuple(det_cfg.image_size) != (h, w):
        from dataclasses import replace

        det_cfg = replace(det_cfg, image_size=(h, w))
    t0 = time.perf_counter()
    frames = load_frames([episodes[i] for i in train_idx], cfg, det_cfg)
    log(
        f"{len(frames)} training frames from {len(train_idx)} episodes, "
        f"{len(val_idx)} held out ({time.perf_counter() - t0:.1f} s to load)"
    )
    torch.manual_seed(cfg.seed)
    model = build_model(det_cfg)
    t0 = time.perf_counter()
    losses = fit(model, frames, cfg, log)
    train_s = time.perf_counter() - t0
    detector = TrainedDetector(model, det_cfg)
    metrics: dict[str, Any] = {"train_seconds": train_s, "train_images": len(frames), **losses}
    if val_idx:
        detector.min_score = 0.05  # rank everything for AP; the operating point is reported too
        metrics.update(
            evaluate_detector(
                detector, [episodes[i] for i in val_idx], det_cfg.score_threshold, cfg.min_visible
            )
        )
        detector.min_score = det_cfg.score_threshold
    extra = {
        "seed": cfg.seed,
        "train": cfg.to_dict(),
        "metrics": metrics,
        "data": str(Path(root).resolve()),
        "train_episodes": [episodes[i].name for i in train_idx],
        "heldout_episodes": [episodes[i].name for i in val_idx],
    }
    detector.extra = extra
    if out is not None:
        save_detector(out, model, det_cfg, extra)
    return detector, metrics
