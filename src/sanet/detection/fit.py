"""Training a detector on a recorded data set's label boxes (one class: expert).

Episodes are split first (a seeded fraction held out), so evaluation never sees a
frame of a training episode: consecutive frames are nearly identical and a frame-level
split would overstate accuracy. Training frames are drawn at random from all training
episodes (``max_images`` in all, mostly frames that show an expert), decoded once and
kept in memory. The
targets of a frame are the label boxes of experts with ``visible >= min_visible``;
barely visible experts are neither taught as objects nor counted against the
detector when it is evaluated (see :mod:`sanet.detection.metrics`).

Where the boxes come from is a *label function* ``(episode, frame) -> (N, 4)``: the label
boxes by default, or a teacher's pseudo-labels (:mod:`sanet.detection.pseudo`, the
paper's teacher-student recipe: a teacher labels unlabelled recordings, the student
trains on its boxes). Several data sets may be trained on together (e.g. typical
patrols with recordings in which a person walks by, which teach that a person is not a
robot).

Augmentation: horizontal flips (a hallway seen mirrored is still a hallway) and a
brightness/contrast jitter like the sensor's exposure changes.

Speed: on CPUs with native bfloat16 (AVX512-BF16 / AMX) the forward pass runs under bf16
autocast with channels-last tensors (``precision="auto"``): measured for CenterNet at
batch 8 on one thread, 17 ms of CPU per image against 48 ms in fp32 (2.8x). Losses are
computed in fp32. SSDlite (torchvision's MobileNetV3 + SSDLite head) stays channels-first:
with bf16 + channels-last, 1 process in 10 (the tests' tiny training, repeated by a
throwaway script) got NaN losses from its first step on (PyTorch 2.14.1, this CPU), none in
10 with fp32 or with bf16 channels-first. A step whose loss is
not finite is skipped and counted (``skipped_steps`` in the metrics), never applied.
"""

from __future__ import annotations

import functools
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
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
    precision: str = "auto"  # "auto" (bf16 where the CPU has it natively), "bf16" or "fp32"
    channels_last: bool = True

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
        if self.precision not in ("auto", "bf16", "fp32"):
            raise ValueError(f"precision must be auto, bf16 or fp32, got {self.precision!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


# (episode, frame index) -> the boxes (N, 4) float32 to teach in that frame
LabelFn = Callable[[Episode, int], np.ndarray]


@functools.cache
def cpu_has_bf16() -> bool:
    """True when the CPU computes bfloat16 natively (AVX512-BF16 or AMX-BF16).

    The same test as ``sanet.training.config.cpu_has_bf16``, which this layer may not import.
    """
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    line = next((x for x in text.splitlines() if x.startswith("flags")), "")
    return bool(set(line.partition(":")[2].split()) & {"avx512_bf16", "amx_bf16"})


def use_bf16(cfg: DetectorTrainConfig) -> bool:
    return cfg.precision == "bf16" or (cfg.precision == "auto" and cpu_has_bf16())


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


def gt_labels(min_visible: float) -> LabelFn:
    """The label function of the ground truth: :func:`frame_boxes` at ``min_visible``."""
    return lambda ep, t: frame_boxes(ep, t, min_visible)


def pick_frames(
    episodes: list[Episode], cfg: DetectorTrainConfig, labels: LabelFn, n: int | None = None
) -> list[tuple[int, int]]:
    """``n`` (default ``max_images``) (episode index, frame) pairs drawn at random, sorted.

    Frames showing an expert are preferred: at most ``empty_fraction`` of the draw is
    empty frames (many recordings are mostly an empty hallway, which teaches little).
    """
    n = cfg.max_images if n is None else n
    full, empty = [], []
    for ei, ep in enumerate(episodes):
        for t in range(ep.num_frames):
            (full if len(labels(ep, t)) else empty).append((ei, t))
    rng = np.random.default_rng(cfg.seed)
    n_empty = min(len(empty), int(round(cfg.empty_fraction * n)))
    n_full = min(len(full), n - n_empty)
    n_empty = min(len(empty), n - n_full)  # top up when few frames show experts
    pick = [full[i] for i in rng.choice(len(full), n_full, replace=False)] if n_full else []
    pick += [empty[i] for i in rng.choice(len(empty), n_empty, replace=False)] if n_empty else []
    return sorted(pick)


def load_frames(
    episodes: list[Episode],
    cfg: DetectorTrainConfig,
    det_cfg: TrainedDetectorConfig,
    labels: LabelFn | None = None,
    picks: list[tuple[int, int]] | None = None,
) -> list[tuple[torch.Tensor, np.ndarray]]:
    """(input tensor, boxes) pairs of the ``picks`` (default :func:`pick_frames`), decoded once.

    ``labels`` gives each frame's boxes (default: the label boxes, :func:`gt_labels`).
    """
    labels = labels or gt_labels(cfg.min_visible)
    picks = pick_frames(episodes, cfg, labels) if picks is None else picks
    out = []
    for ei, t in picks:
        ep = episodes[ei]
        x = frame_tensor(ep.rgb(t), ep.depth_mm(t), det_cfg)
        out.append((x, np.asarray(labels(ep, t), np.float32).reshape(-1, 4)))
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
    bf16 = use_bf16(cfg)
    from torchvision.models.detection.ssd import SSD

    channels_last = cfg.channels_last and not isinstance(model, SSD)  # see the module docstring
    fmt = torch.channels_last if channels_last else torch.contiguous_format
    model.to(memory_format=fmt)
    model.train()
    step, skipped, last = 0, 0, {}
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
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                losses = model(xs, ts)
            loss = sum(losses.values())
            opt.zero_grad(set_to_none=True)
            if torch.isfinite(loss):
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
                opt.step()
            else:  # never let one bad batch turn every weight into NaN
                skipped += 1
                log(f"step {step + 1}: loss is {float(loss)}; step skipped")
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
    model.to(memory_format=torch.contiguous_format)
    model.eval()
    return {**last, "skipped_steps": skipped}


def load_episodes(roots: Sequence[str | os.PathLike]) -> list[Episode]:
    """The complete episodes of several data sets, in order (each must have some)."""
    episodes: list[Episode] = []
    for root in roots:
        eps = RecordingSet(root).episodes()
        if not eps:
            raise ValueError(f"{root}: the data set has no complete episodes")
        episodes += eps
    return episodes


def train_detector(
    root: str | os.PathLike | Sequence[str | os.PathLike],
    det_cfg: TrainedDetectorConfig,
    cfg: DetectorTrainConfig,
    out: str | os.PathLike | None = None,
    log=print,
    labels: LabelFn | None = None,
    extra: dict[str, Any] | None = None,
    frames: list[tuple[Path, int]] | None = None,
) -> tuple[TrainedDetector, dict[str, Any]]:
    """Train on the training episodes of ``root`` (one data set or several), evaluate on the
    held-out ones, save to ``out``.

    ``labels`` replaces the label boxes as what is taught (pseudo-labels); held-out
    episodes are always scored against the label boxes. ``frames`` (episode folder, frame
    index) fixes which frames are taught (default: ``max_images`` drawn by
    :func:`pick_frames`); frames of held-out episodes are refused. ``extra`` is recorded
    in the checkpoint. Returns the detector and the metrics (AP50 etc. on held-out
    episodes, training time).
    """
    roots = [root] if isinstance(root, str | os.PathLike) else list(root)
    episodes = load_episodes(roots)
    train_idx, val_idx = split_episodes(len(episodes), cfg.val_fraction, cfg.seed)
    h, w = episodes[0].rgb(0).shape[:2]
    if tuple(det_cfg.image_size) != (h, w):
        det_cfg = replace(det_cfg, image_size=(h, w))
    t0 = time.perf_counter()
    picks = None
    if frames is not None:
        where = {episodes[i].path.resolve(): k for k, i in enumerate(train_idx)}
        missing = [str(p) for p, _ in frames if Path(p).resolve() not in where]
        if missing:
            raise ValueError(f"frames asked for outside the training episodes: {missing[:3]}")
        picks = sorted((where[Path(p).resolve()], int(t)) for p, t in frames)
    data = load_frames([episodes[i] for i in train_idx], cfg, det_cfg, labels, picks)
    log(
        f"{len(data)} training frames from {len(train_idx)} episodes, "
        f"{len(val_idx)} held out ({time.perf_counter() - t0:.1f} s to load)"
    )
    torch.manual_seed(cfg.seed)
    model = build_model(det_cfg)
    t0 = time.perf_counter()
    losses = fit(model, data, cfg, log)
    train_s = time.perf_counter() - t0
    detector = TrainedDetector(model, det_cfg)
    metrics: dict[str, Any] = {"train_seconds": train_s, "train_images": len(data), **losses}
    metrics["train_precision"] = "bf16" if use_bf16(cfg) else "fp32"
    if val_idx:
        detector.min_score = 0.05  # rank everything for AP; the operating point is reported too
        metrics.update(
            evaluate_detector(
                detector, [episodes[i] for i in val_idx], det_cfg.score_threshold, cfg.min_visible
            )
        )
        detector.min_score = det_cfg.score_threshold
    roots_used = [str(Path(r).resolve()) for r in roots]
    info = {
        "seed": cfg.seed,
        "train": cfg.to_dict(),
        "metrics": metrics,
        "data": roots_used[0] if len(roots_used) == 1 else roots_used,
        "train_episodes": [episodes[i].name for i in train_idx],
        "heldout_episodes": [episodes[i].name for i in val_idx],
        "heldout_paths": [str(episodes[i].path.resolve()) for i in val_idx],
        **(extra or {}),
    }
    detector.extra = info
    if out is not None:
        save_detector(out, model, det_cfg, info)
    return detector, metrics
