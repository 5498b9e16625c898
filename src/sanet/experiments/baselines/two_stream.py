"""The two-stream CNN of Rezazadegan et al. (2017), the paper's Table 2 action baseline.

Two VGG-style networks, trained from scratch, look at one sample each::

    crop_rgb[t]      (B, 3, H, W) --> spatial VGG  --> logits_s (B, A) --.
                                                                        +--> fused (B, A)
    flow t-2..t      (B, 4, H, W) --> temporal VGG --> logits_t (B, A) --'

* **Inputs**: the sample cache's buffered crop at ``t`` (RGB) and the Farneback flow of
  ``t-2 -> t-1 -> t`` (:mod:`.flow`), both resized to ``input_size``. Depth is not used:
  the baseline is an RGB method.
* **Streams**: the VGG-11 layout (configuration "A": 8 convs 3x3 in 5 blocks, max-pool
  2x2 after each block) with every width divided by ``width_div`` (8 by default: 8-16-
  32-32-64-64-64-64 filters), batch norm after each conv (as torchvision's
  ``vgg11_bn``, which trains from scratch without the original's staged init), an
  adaptive average pool to the map left by the 5 pools (``1 x 2`` at the default
  48 x 72 input) and VGG's three-layer classifier with ``fc_dim`` hidden units and
  dropout: 0.36 M parameters for both streams. Training runs at ~175 samples/s on one
  busy CPU core (``benchmarks/bench_baselines.py``), so a fold of ~1500 samples x 6
  epochs takes one to three minutes. No ImageNet weights (none can be downloaded).
* **Fusion**: ``"average"`` of the two streams' softmax (Simonyan & Zisserman's late
  fusion), or ``"learned"``: a linear layer over both streams' logits. Each stream has
  its own cross-entropy (plus the learned fusion's), so both learn on their own.
* **Training**: AdamW with a cosine schedule, seeded; the best epoch by validation
  accuracy of the fused prediction on the fold's validation episodes is kept; folds and
  validation episodes are the CV engine's (:mod:`sanet.training.cv`), as SA-Net's. No augmentation:
  flips would swap ``turn_left`` and ``turn_right``.
* **Target**: the action only, as in the paper.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from sanet.data.dataset import SampleCache
from sanet.experiments.baselines.flow import FlowConfig

VGG11 = (64, "M", 128, "M", 256, 256, "M", 512, 512, "M", 512, 512, "M")


@dataclass
class TwoStreamConfig:
    """Network and optimisation settings of the two-stream baseline."""

    input_size: tuple[int, int] = (48, 72)
    width_div: int = 8
    fc_dim: int = 128
    dropout: float = 0.5
    fusion: str = "average"
    flow_scale: float = 2.0  # flow pixels mapped to 1.0 at the input
    flow: FlowConfig = field(default_factory=FlowConfig)
    epochs: int = 6
    batch_size: int = 64
    lr: float = 2e-3
    weight_decay: float = 1e-4
    val_fraction: float = 0.15
    seed: int = 0
    threads: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.flow, dict):
            self.flow = FlowConfig(**{**self.flow, "size": tuple(self.flow["size"])})
        self.input_size = tuple(self.input_size)
        if tuple(self.flow.size) != self.input_size:
            raise ValueError(f"flow size {self.flow.size} must equal input_size {self.input_size}")
        if min(self.input_size) < 32:
            raise ValueError(
                f"input_size must be at least 32 px per side (5 pools), got {self.input_size}"
            )
        if self.width_div < 1 or 64 % self.width_div or self.fc_dim < 1:
            raise ValueError("width_div must divide 64 and fc_dim must be >= 1")
        if self.fusion not in ("average", "learned"):
            raise ValueError(f"fusion must be 'average' or 'learned', got {self.fusion!r}")
        if self.epochs < 1 or self.batch_size < 1 or self.lr <= 0 or self.flow_scale <= 0:
            raise ValueError("epochs, batch_size, lr and flow_scale must be positive")
        if not 0.0 <= self.val_fraction < 1.0 or not 0.0 <= self.dropout < 1.0:
            raise ValueError("val_fraction and dropout must be in [0, 1)")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def vgg_features(layout: tuple[int | str, ...], in_chans: int, width_div: int) -> nn.Sequential:
    """torchvision's ``vgg.make_layers`` (batch norm) with ``in_chans`` and widths / ``width_div``."""
    layers: list[nn.Module] = []
    c = in_chans
    for v in layout:
        if v == "M":
            layers.append(nn.MaxPool2d(kernel_size=2, stride=2))
        else:
            out = int(v) // width_div
            layers += [nn.Conv2d(c, out, 3, padding=1), nn.BatchNorm2d(out), nn.ReLU(inplace=True)]
            c = out
    return nn.Sequential(*layers)


class VGGStream(nn.Module):
    """One stream: VGG features, adaptive average pool, VGG's three-layer classifier."""

    def __init__(self, in_chans: int, num_classes: int, cfg: TwoStreamConfig):
        super().__init__()
        self.features = vgg_features(VGG11, in_chans, cfg.width_div)
        pool = (max(1, cfg.input_size[0] // 32), max(1, cfg.input_size[1] // 32))
        self.pool = nn.AdaptiveAvgPool2d(pool)  # the map left by 5 pools (VGG: 7 x 7)
        width = 512 // cfg.width_div
        self.classifier = nn.Sequential(
            nn.Linear(width * pool[0] * pool[1], cfg.fc_dim),
            nn.ReLU(inplace=True),
            nn.Dropout(cfg.dropout),
            nn.Linear(cfg.fc_dim, cfg.fc_dim),
            nn.ReLU(inplace=True),
            nn.Dropout(cfg.dropout),
            nn.Linear(cfg.fc_dim, num_classes),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, C, H, W) -> (B, classes)
        return self.classifier(torch.flatten(self.pool(self.features(x)), 1))


class TwoStreamNet(nn.Module):
    """Spatial (RGB, 3 channels) and temporal (stacked flow, ``flow_chans``) streams, late fusion."""

    def __init__(self, num_classes: int, cfg: TwoStreamConfig, flow_chans: int = 4):
        super().__init__()
        self.spatial = VGGStream(3, num_classes, cfg)
        self.temporal = VGGStream(flow_chans, num_classes, cfg)
        self.fusion = cfg.fusion
        self.fuse = nn.Linear(2 * num_classes, num_classes) if cfg.fusion == "learned" else None

    def forward(self, rgb: torch.Tensor, flow: torch.Tensor) -> dict[str, torch.Tensor]:
        s = self.spatial(rgb)  # (B, A)
        t = self.temporal(flow)  # (B, A)
        if self.fuse is not None:
            fused = self.fuse(torch.cat([s, t], 1))
        else:  # log of the mean of the softmaxes: argmax and NLL of the average fusion
            fused = torch.log((F.softmax(s, 1) + F.softmax(t, 1)) / 2 + 1e-12)
        return {"spatial": s, "temporal": t, "fused": fused}

    def loss(
        self, out: dict[str, torch.Tensor], y: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, float]]:
        parts = {
            "spatial": F.cross_entropy(out["spatial"], y),
            "temporal": F.cross_entropy(out["temporal"], y),
        }
        if self.fuse is not None:
            parts["fused"] = F.cross_entropy(out["fused"], y)
        total = sum(parts.values())
        return total, {k: float(v.detach()) for k, v in parts.items()}


def load_inputs(
    cache: SampleCache, indices: np.ndarray, cfg: TwoStreamConfig, flow: np.ndarray
) -> tuple[torch.Tensor, torch.Tensor]:
    """Normalised network inputs of cached samples: rgb ``(N, 3, H, W)``, flow ``(N, 4, H, W)``."""
    H, W = cfg.input_size
    crops = cache.arrays["crop_rgb"]
    rgb = (
        np.stack(
            [
                cv2.resize(np.asarray(crops[i, -1]), (W, H), interpolation=cv2.INTER_AREA)
                for i in indices
            ]
        )
        if len(indices)
        else np.zeros((0, H, W, 3), np.uint8)
    )
    x = torch.from_numpy(rgb).permute(0, 3, 1, 2).float().div_(255.0).sub_(0.5).div_(0.25)
    fl = torch.from_numpy(np.asarray(flow[np.sort(indices)] if len(indices) else flow[:0]))
    order = np.argsort(np.argsort(indices))  # flow rows were read in sorted order
    return x, fl[order].float().div_(cfg.flow_scale)


@torch.no_grad()
def predict_proba(
    model: TwoStreamNet, rgb: torch.Tensor, flow: torch.Tensor, bs: int = 256
) -> dict[str, np.ndarray]:
    """Class probabilities of the fused, spatial and temporal predictions."""
    model.eval()
    out: dict[str, list[np.ndarray]] = {}
    for i in range(0, len(rgb), bs):
        for k, v in model(rgb[i : i + bs], flow[i : i + bs]).items():
            out.setdefault(k, []).append(F.softmax(v, 1).numpy())
    return {k: np.concatenate(v) for k, v in out.items()}


def train_two_stream(
    rgb: torch.Tensor,
    flow: torch.Tensor,
    y: torch.Tensor,
    num_classes: int,
    cfg: TwoStreamConfig,
    val: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
) -> tuple[TwoStreamNet, list[dict[str, float]]]:
    """Train a seeded two-stream net; keeps the epoch with the best fused validation accuracy."""
    threads = torch.get_num_threads()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    try:
        return _train(rgb, flow, y, num_classes, cfg, val)
    finally:
        torch.set_num_threads(threads)


def _train(
    rgb: torch.Tensor,
    flow: torch.Tensor,
    y: torch.Tensor,
    num_classes: int,
    cfg: TwoStreamConfig,
    val: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None,
) -> tuple[TwoStreamNet, list[dict[str, float]]]:
    torch.manual_seed(cfg.seed)
    g = torch.Generator().manual_seed(cfg.seed)
    model = TwoStreamNet(num_classes, cfg, flow_chans=flow.shape[1])
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps = cfg.epochs * max(1, math.ceil(len(y) / cfg.batch_size))
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=steps)
    history: list[dict[str, float]] = []
    best: tuple[float, dict[str, torch.Tensor]] | None = None
    for epoch in range(cfg.epochs):
        model.train()
        t0, total, n = time.time(), 0.0, 0
        for b in torch.randperm(len(y), generator=g).split(cfg.batch_size):
            loss, _ = model.loss(model(rgb[b], flow[b]), y[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total, n = total + loss.item() * len(b), n + len(b)
        row = {"epoch": epoch, "train_loss": total / max(n, 1), "seconds": time.time() - t0}
        if val is not None and len(val[2]):
            p = predict_proba(model, val[0], val[1])
            row["val_acc"] = float(np.mean(p["fused"].argmax(1) == val[2].numpy()))
            if best is None or row["val_acc"] > best[0]:
                best = (row["val_acc"], {k: v.clone() for k, v in model.state_dict().items()})
        history.append(row)
    if best is not None:
        model.load_state_dict(best[1])
    return model.eval(), history
