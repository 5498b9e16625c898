"""Keypoint head: where in each crop the labelled point is, read in calibrated world units.

The label of an arm is its tool centre point (TCP), not the middle of the arm: the median
of the expert's back-projected pixels is 15 cm from it (median over 20 simulated episodes;
18 % of X cells right), the arm's pixels farthest from the shoulder 8 cm (78 %), because a
folded elbow can stick out further than the fingertips. This head learns it::

    crop channels (B, T, C, h, w)    world x, y, z of every crop pixel (B, T, 3, h, w), grid units
        |                                              |
    conv 3x3/s2 -> conv 3x3 -> conv 3x3 (dilated) [x (1 + gamma) + beta] -> 1x1 = heat logits,
        upsampled to (h, w)                      gamma, beta = Linear(cond): the sample's context
        -> softmax over the expert's pixels with a depth reading (spatial soft-argmax)
        -> expected world point of the crop, one per heat map (B, T, P, 3)
    its point at t: the position head's base estimate; its motion t-1 -> t: evidence of the
    action (a cartesian task's action is the axis of the largest end-effector displacement)

A second heat map finds a second point; the direction between the two at ``t`` is the
pointing in world coordinates, evidence of the orientation (an arm's class is the signed
axis its gripper points along) and the direction in which the position head corrects the
first point (a soft-argmax over the fingers lands a few cm behind the tool centre point).

Which end of the expert is the labelled point is not a local question: an arm's fingertips
look the same pointing down as pointing up, and the layers above see about 6 cm of it. With
``cond_dim`` the last hidden features are modulated per channel (FiLM) by a context vector
of the whole sample (sanet+ gives the orientation stream's features), so the map can follow
the top of the gripper when it points up and the bottom when it points down.

It needs no keypoint labels: the world point is differentiable in the heat logits, and the
position regression on the point at ``t`` trains them (the same head reads every crop).
At initialisation the heat is almost flat, so the point starts near the mean foreground
point.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from sanet.model.config import KEYPOINT_STEMS
from sanet.model.coordinate import conv_block


class KeypointHead(nn.Module):
    """``(B, T, C, h, w)`` crop channels -> ``(B, T, P, 3)`` world points and ``(B, T)`` validity.

    ``points``: how many points it finds (one heat map each): sanet+ asks for two, the
    labelled point and a second one whose direction from it tells the pointing.
    ``stem``: ``"half"`` (the default) halves the crop in its first conv and keeps ``width``
    channels throughout; ``"full"`` is the layout of checkpoints written before it (a first
    conv at the crop's own size, then ``2 * width`` channels at half size), three times the
    multiply-adds: on an AVX2 CPU it was half of the arm's training step. The heat map is
    at half the crop's size either way.
    """

    STEMS = KEYPOINT_STEMS

    def __init__(
        self,
        in_chans: int,
        width: int = 16,
        batch_norm: bool = True,
        points: int = 1,
        stem: str = "half",
        cond_dim: int = 0,
    ) -> None:
        super().__init__()
        if stem not in self.STEMS:
            raise ValueError(f"keypoint stem must be one of {self.STEMS}, got {stem!r}")
        if stem == "half":  # (B*T, C, h, w) -> (B*T, width, h/2, w/2) at once
            wide = width
            head = [conv_block(in_chans, width, 3, 2, batch_norm)]
            head.append(conv_block(width, wide, 3, 1, batch_norm))
        else:  # at (h, w) first, then (B*T, 2 width, h/2, w/2)
            wide = 2 * width
            head = [conv_block(in_chans, width, 3, 1, batch_norm)]
            head.append(conv_block(width, wide, 3, 2, batch_norm))
        self.net = nn.Sequential(
            *head,
            nn.Conv2d(wide, wide, 3, padding=2, dilation=2),
            nn.ReLU(inplace=True),
            nn.Conv2d(wide, points, 1),
        )
        nn.init.normal_(self.net[-1].weight, std=1e-3)  # ~flat heat: the mean foreground point
        nn.init.zeros_(self.net[-1].bias)
        self.points = points
        self.film = None
        if cond_dim > 0:  # (B, cond_dim) -> per-channel (gamma, beta); starts as the identity
            self.film = nn.Linear(cond_dim, 2 * wide)
            nn.init.zeros_(self.film.weight)
            nn.init.zeros_(self.film.bias)

    def forward(
        self, crops: Tensor, world: Tensor, weight: Tensor, cond: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        """``crops`` (B, T, C, h, w); ``world`` (B, T, 3, h, w) grid units; ``weight``
        (B, T, h, w): 1 on the expert's pixels with a depth reading, else 0; ``cond``
        (B, cond_dim): the context the heat maps are modulated by (needs ``cond_dim``)."""
        b, t_len, _, h, w = crops.shape
        if (cond is None) != (self.film is None):
            raise ValueError("KeypointHead: cond must be given exactly when cond_dim > 0")
        x = self.net[:-2](crops.flatten(0, 1))  # (B*T, wide, h/2, w/2), before the last ReLU
        if self.film is not None:
            gamma, beta = self.film(cond).repeat_interleave(t_len, 0).chunk(2, 1)  # (B*T, wide)
            x = x * (1 + gamma[..., None, None]) + beta[..., None, None]
        heat = self.net[-2:](x)  # (B*T, P, h/2, w/2)
        heat = F.interpolate(heat.float(), size=(h, w), mode="bilinear", align_corners=False)
        heat = heat.view(b, t_len, self.points, h * w)
        mask = (weight.float().flatten(2) > 0).unsqueeze(2)  # (B, T, 1, h*w)
        prob = torch.softmax(heat.masked_fill(~mask, -1e4), dim=-1) * mask
        prob = prob / prob.sum(-1, keepdim=True).clamp_min(1e-12)
        point = torch.einsum("btpn,btcn->btpc", prob, world.float().flatten(3))  # (B, T, P, 3)
        return point, mask.any(-1)[:, :, 0].to(point.dtype)
