"""Coordinate stream: where is the expert, from the single full frame at time t.

Five convs (32 filters, 3x9, stride 1, 'same') with max-pools after conv 1, 3 and 5
extract whole-image features, two FC layers condense them. From those shared features
the relative-distance heads (dX, dY[, dZ]: expert cell minus observer cell) are
classified first; their pre-softmax logits are concatenated with the features into one
more FC that feeds the absolute coordinate heads (X, Y[, Z]). The relative offsets tell
the net where the observer stands, so it can generalise over vantage points.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from sanet.model.config import ModelConfig


def fc(in_dim: int, out_dim: int, dropout: float) -> nn.Sequential:
    """A hidden fully connected layer: Linear -> ReLU -> Dropout."""
    return nn.Sequential(nn.Linear(in_dim, out_dim), nn.ReLU(inplace=True), nn.Dropout(dropout))


def conv_block(
    in_ch: int,
    out_ch: int,
    kernel: int | tuple[int, int],
    stride: int,
    batch_norm: bool,
    relu: bool = True,
) -> nn.Sequential:
    """Conv ('same'-style padding) -> [BatchNorm] -> ReLU (``relu=False``: the ReLU is the
    caller's, see :func:`pool_relu`)."""
    kh, kw = (kernel, kernel) if isinstance(kernel, int) else kernel
    conv = nn.Conv2d(in_ch, out_ch, (kh, kw), stride, (kh // 2, kw // 2), bias=not batch_norm)
    norm = [nn.BatchNorm2d(out_ch)] if batch_norm else []
    return nn.Sequential(conv, *norm, *([nn.ReLU(inplace=True)] if relu else []))


def pool_relu(kernel, stride=None) -> nn.Sequential:
    """Max-pool then ReLU: the paper's "conv -> ReLU -> max-pool" computed in the cheaper
    order. ReLU is monotone, so ``max(relu(x)) == relu(max(x))`` exactly (gradients too),
    and the ReLU runs on the pooled map (4-12x smaller: ~15 % of a CPU training step). No
    parameters, so checkpoints are unchanged."""
    return nn.Sequential(nn.MaxPool2d(kernel, stride), nn.ReLU(inplace=True))


class CoordinateStream(nn.Module):
    """Full frame -> whole-image features and coordinate logits.

    Args:
        config: model sizes.
        coord_classes: classes of each absolute head, e.g. ``{"X": 18, "Y": 6}``.
        relative_classes: classes of each relative head, e.g. ``{"dX": 35, "dY": 11}``;
            empty when the relative part is ablated.
        in_chans: channels of the frame (default: the paper's, ``config.net_in_chans``).
        fuse_extra: width of extra features concatenated into the fusion FC (``sanet+``).
    """

    def __init__(
        self,
        config: ModelConfig,
        coord_classes: dict[str, int],
        relative_classes: dict[str, int],
        in_chans: int | None = None,
        fuse_extra: int = 0,
    ) -> None:
        super().__init__()
        f, (kh, kw) = config.filters, config.coord_kernel
        layers: list[nn.Module] = []
        pools = iter(config.coord_pools)
        for i in range(5):
            in_ch = (in_chans or config.net_in_chans) if i == 0 else f
            pooled = i in (0, 2, 4)  # pools after conv 1, 3, 5
            layers.append(conv_block(in_ch, f, (kh, kw), 1, config.batch_norm, relu=not pooled))
            if pooled:
                k, s = next(pools)
                layers.append(pool_relu(k, s))
        self.convs = nn.Sequential(*layers)
        c, h, w = config.feature_shapes()["coordinate"]
        self.fc = nn.Sequential(
            fc(c * h * w, config.fc_dim, config.dropout),
            fc(config.fc_dim, config.fc_dim, config.dropout),
        )
        self.num_features = config.fc_dim

        self.relative_heads = nn.ModuleDict(
            {k: nn.Linear(config.fc_dim, n) for k, n in relative_classes.items()}
        )
        fused = config.fc_dim + sum(relative_classes.values()) + fuse_extra
        self.fuse = fc(fused, config.fc_dim, config.dropout)  # the "additional FC" of the paper
        self.coord_heads = nn.ModuleDict(
            {k: nn.Linear(config.fc_dim, n) for k, n in coord_classes.items()}
        )

    def forward_features(self, frame: Tensor) -> Tensor:
        x = self.convs(frame)  # (B, C, h, w)
        return self.fc(x.flatten(1))  # (B, fc_dim)

    def forward_head(self, feats: Tensor, extra: Tensor | None = None) -> dict[str, Tensor]:
        """Relative logits first, then absolute logits conditioned on them (and ``extra``)."""
        rel = {k: head(feats) for k, head in self.relative_heads.items()}  # each (B, 2N-1)
        parts = [feats, *rel.values()] + ([extra] if extra is not None else [])
        fused = self.fuse(torch.cat(parts, dim=1))  # (B, fc_dim)
        out = {k: head(fused) for k, head in self.coord_heads.items()}  # each (B, N)
        return out | rel

    def forward(self, frame: Tensor) -> tuple[Tensor, dict[str, Tensor]]:
        feats = self.forward_features(frame)
        return feats, self.forward_head(feats)
