"""Shared crop encoder and orientation stream: which way the expert faces.

The crops of the detected expert at t-2, t-1, t go through time-distributed layers (the
same 2D layers applied to every time step). The first three of them -- TD-Conv 3x3/s2,
TD-Conv 3x3/s2, TD max-pool 4x4/s3 -- are shared with the action stream
(``CropEncoder``). The orientation stream adds one TD-Conv, flattens time and space into
one vector, and concatenates it with the coordinate stream's whole-image features before
the theta head: position in the corridor hints at the likely heading.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from sanet.model.config import ModelConfig
from sanet.model.coordinate import conv_block, fc, pool_relu


class TimeDistributed(nn.Module):
    """Apply a 2D module to every step of a ``(B, T, C, H, W)`` sequence (Keras-style)."""

    def __init__(self, module: nn.Module) -> None:
        super().__init__()
        self.module = module

    def forward(self, x: Tensor) -> Tensor:
        t_len = x.shape[1]
        return self.module(x.flatten(0, 1)).unflatten(0, (-1, t_len))


def td_conv(in_ch: int, out_ch: int, config: ModelConfig, relu: bool = True) -> TimeDistributed:
    return TimeDistributed(
        conv_block(in_ch, out_ch, config.crop_kernel, config.crop_stride, config.batch_norm, relu)
    )


class CropEncoder(nn.Module):
    """The three layers shared by orientation and action: (B, T, C, h, w) -> (B, T, F, h', w')."""

    def __init__(self, config: ModelConfig, in_chans: int | None = None) -> None:
        super().__init__()
        f = config.filters
        self.layers = nn.Sequential(
            td_conv(in_chans or config.net_in_chans, f, config),
            td_conv(f, f, config, relu=False),
            TimeDistributed(pool_relu(*config.crop_pool)),  # = ReLU then max-pool
        )
        self.out_shape = config.feature_shapes()["crop_encoder"]

    def forward(self, crops: Tensor) -> Tensor:
        return self.layers(crops)


class OrientationStream(nn.Module):
    """Encoded crops (+ coordinate features) -> orientation features and theta logits."""

    def __init__(self, config: ModelConfig, coord_dim: int, num_orientations: int) -> None:
        super().__init__()
        self.conv = td_conv(config.filters, config.filters, config)
        c, h, w = config.feature_shapes()["orientation"]
        self.fc = fc(config.time_steps * c * h * w, config.fc_dim, config.dropout)
        self.num_features = config.fc_dim
        self.head = nn.Linear(config.fc_dim + coord_dim, num_orientations)

    def forward_features(self, enc: Tensor) -> Tensor:
        return self.forward_steps(enc)[0]

    def forward_steps(self, enc: Tensor) -> tuple[Tensor, Tensor]:
        """The orientation features and the per-step maps they come from ``(B, T, C, h, w)``."""
        x = self.conv(enc)  # (B, T, C, h, w)
        return self.fc(x.flatten(1)), x  # (B, fc_dim): time and space in one vector

    def forward_head(self, feats: Tensor, coord_feats: Tensor) -> Tensor:
        return self.head(torch.cat([feats, coord_feats], dim=1))  # (B, N_theta)
