"""Action stream: what the expert is doing, from how the crops change over time.

On top of the shared crop encoder, two ConvLSTM layers (32 kernels 3x3, stride 2)
compose spatio-temporal features; the last hidden state is flattened and concatenated
with all state features (coordinate and orientation) before one FC and the action head.
Orientation alone cannot tell "moving towards the observer" from "stopped", hence the
recurrent part; position and heading make some actions more likely, hence the fusion.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from sanet.model.config import ModelConfig
from sanet.model.convlstm import ConvLSTM
from sanet.model.coordinate import fc


class ActionStream(nn.Module):
    """Encoded crops (+ state features) -> motion features and action logits."""

    def __init__(self, config: ModelConfig, state_dim: int, num_actions: int) -> None:
        super().__init__()
        f, k, s = config.filters, config.crop_kernel, config.crop_stride
        self.lstm1 = ConvLSTM(f, f, k, s, return_sequence=True)
        self.lstm2 = ConvLSTM(f, f, k, s, return_sequence=False)
        c, h, w = config.feature_shapes()["action"]
        self.num_features = c * h * w
        self.fc = fc(self.num_features + state_dim, config.fc_dim, config.dropout)
        self.head = nn.Linear(config.fc_dim, num_actions)

    def forward_features(self, enc: Tensor) -> Tensor:
        x = self.lstm1(enc)  # (B, T, C, h/2, w/2)
        x = self.lstm2(x)  # (B, C, h/4, w/4): last hidden state
        return x.flatten(1)  # (B, C*h*w)

    def fused(self, feats: Tensor, coord_feats: Tensor, orient_feats: Tensor) -> Tensor:
        """Motion and state features through the stream's FC: ``(B, fc_dim)``."""
        return self.fc(torch.cat([feats, coord_feats, orient_feats], dim=1))

    def forward_head(self, feats: Tensor, coord_feats: Tensor, orient_feats: Tensor) -> Tensor:
        return self.head(self.fused(feats, coord_feats, orient_feats))  # (B, N_action)
