"""A CenterNet-style detector for small, far robots: a heatmap of expert centres at stride 4.

SSDlite's finest feature map has stride 16, so a patroller 15 px wide far down the hallway
falls between its default boxes; this network instead predicts, for every 4 x 4 pixel
cell of the frame, how likely an expert's box centre lies in it, with the box's size and
the centre's sub-cell offset (Zhou et al., "Objects as Points", 2019). A centre is a
local maximum of the heatmap (a 3 x 3 max-pool replaces most of NMS), so there are no
anchors to size: any box at least one cell tall has a centre cell.

::

    image (B, C, H, W) ──stem s2──► c1 ──s2──► c2 (H/4) ──s2──► c3 (H/8) ──s2──► c4 (H/16) ──s2──► c5 (H/32)
                                                │                 │                  │                 │
                                                └── lateral 1x1 ◄─┴── upsample + add ◄┴── ... ◄────────┘
                                                         │ (FPN-style top-down, out_stride 4 or 8)
                                                    3x3 conv ──► 1x1 ──► heat (1) | log-size (2) | offset (2)

The backbone is a small residual network of plain 3 x 3 convolutions (which run far more
efficiently on a CPU than depthwise ones at these widths); its stride-32 level gives the
receptive field for a robot close to the camera (120 px tall at 320 x 240). Training:

* **heatmap**: the penalty-reduced focal loss of CenterNet on an elliptical Gaussian per box
  (sigma = ``gauss_alpha`` * side / 6 per axis, as TTFNet, at least half a cell), so a tall
  narrow robot gets a tall narrow peak;
* **size and offset**: L1 on ``log(side / stride)`` and on the centre's offset inside its
  cell, at every cell whose Gaussian value is at least 0.5 (weighted by it), not only at
  the centre: more cells per box teach the size faster, which matters from scratch.

The module speaks torchvision's detection interface (``model(images, targets)`` -> losses
in training, ``model(images)`` -> ``[{"boxes", "scores", "labels"}]`` in eval), so
:mod:`sanet.detection.fit`, :class:`~sanet.detection.models.TrainedDetector` and the
ONNX export treat it like SSDlite.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torchvision.ops import nms


def conv_bn(cin: int, cout: int, k: int = 3, stride: int = 1, act: bool = True) -> nn.Sequential:
    layers: list[nn.Module] = [
        nn.Conv2d(cin, cout, k, stride, k // 2, bias=False),
        nn.BatchNorm2d(cout),
    ]
    if act:
        layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


class Residual(nn.Module):
    """Two 3 x 3 convolutions with an identity shortcut (ResNet's basic block)."""

    def __init__(self, c: int):
        super().__init__()
        self.body = nn.Sequential(conv_bn(c, c), conv_bn(c, c, act=False))

    def forward(self, x: Tensor) -> Tensor:
        return F.relu(x + self.body(x))


class CenterNet(nn.Module):
    """Centre heatmap + box size + offset at ``out_stride`` (4 or 8); see the module docstring.

    Args:
        in_chans: 3 (RGB) or 4 (RGB-D), inputs in [0, 1] (normalised inside).
        widths: channels of the stem and the four stages (strides 2, 4, 8, 16, 32).
        head_channels: width of the top-down path and the head.
        out_stride: 4 or 8, the stride of the output maps.
        score_thresh, nms_thresh, detections_per_img: decoding (eval mode).
        gauss_alpha: the heatmap Gaussians' size relative to the box (TTFNet's 0.54).
    """

    def __init__(
        self,
        in_chans: int = 3,
        widths: tuple[int, ...] = (16, 32, 64, 96, 128),
        head_channels: int = 48,
        out_stride: int = 4,
        score_thresh: float = 0.01,
        nms_thresh: float = 0.5,
        detections_per_img: int = 20,
        topk_candidates: int = 100,
        gauss_alpha: float = 0.54,
    ):
        super().__init__()
        if len(widths) != 5 or out_stride not in (4, 8):
            raise ValueError("CenterNet needs 5 widths and out_stride 4 or 8")
        self.in_chans, self.out_stride = in_chans, out_stride
        self.score_thresh, self.nms_thresh = score_thresh, nms_thresh
        self.detections_per_img, self.topk_candidates = detections_per_img, topk_candidates
        self.gauss_alpha = gauss_alpha
        self.stem = conv_bn(in_chans, widths[0], stride=2)
        self.stages = nn.ModuleList(
            nn.Sequential(conv_bn(widths[i], widths[i + 1], stride=2), Residual(widths[i + 1]))
            for i in range(4)
        )
        first = 0 if out_stride == 4 else 1  # stage index whose output has out_stride
        self.first = first
        self.lateral = nn.ModuleList(
            conv_bn(widths[i + 1], head_channels, k=1, act=False) for i in range(first, 4)
        )
        self.smooth = conv_bn(head_channels, head_channels)
        self.head = nn.Sequential(
            conv_bn(head_channels, head_channels), nn.Conv2d(head_channels, 5, 1)
        )
        with torch.no_grad():  # heat prior 0.1 (focal loss init), sizes/offsets start at 0
            self.head[-1].weight.mul_(0.01)
            self.head[-1].bias.zero_()
            self.head[-1].bias[0] = -math.log((1 - 0.1) / 0.1)

    # -- network -------------------------------------------------------------------------
    def forward_maps(self, x: Tensor) -> Tensor:
        """Raw output maps ``(B, 5, H / s, W / s)``: heat logit, log w, log h, dx, dy."""
        x = (x - 0.5) / 0.5
        feats = []
        x = self.stem(x)
        for stage in self.stages:
            x = stage(x)
            feats.append(x)
        feats = feats[self.first :]
        p = self.lateral[-1](feats[-1])
        for lat, f in zip(list(self.lateral)[-2::-1], feats[-2::-1], strict=True):
            p = lat(f) + F.interpolate(p, size=f.shape[-2:], mode="nearest")
        return self.head(self.smooth(p))

    def forward(
        self, images: list[Tensor], targets: list[dict[str, Tensor]] | None = None
    ) -> dict[str, Tensor] | list[dict[str, Tensor]]:
        x = torch.stack(list(images))  # (B, C, H, W); frames of one data set share a size
        maps = self.forward_maps(x)
        if self.training:
            if targets is None:
                raise ValueError("CenterNet needs targets in training mode")
            return self.loss(maps, [t["boxes"] for t in targets])
        return self.decode(maps)

    # -- training ------------------------------------------------------------------------
    def encode(self, boxes: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """Targets ``(6, h, w)`` of one frame's boxes: heat, log w, log h, dx, dy, weight."""
        h, w = shape
        s = float(self.out_stride)
        out = np.zeros((6, h, w), np.float32)
        ys, xs = np.arange(h, dtype=np.float32) + 0.5, np.arange(w, dtype=np.float32) + 0.5
        owner = np.zeros((h, w), np.float32)  # the Gaussian value of the box owning each cell
        jj, ii = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        rows = np.asarray(boxes, np.float32).reshape(-1, 4).tolist()
        for x1, y1, x2, y2 in sorted(rows, key=lambda b: -(b[2] - b[0]) * (b[3] - b[1])):
            bw, bh = (x2 - x1) / s, (y2 - y1) / s
            if bw <= 0 or bh <= 0:
                continue
            cx, cy = (x1 + x2) / 2 / s, (y1 + y2) / 2 / s
            sx = max(self.gauss_alpha * bw / 6, 0.5)
            sy = max(self.gauss_alpha * bh / 6, 0.5)
            g = np.exp(
                -((xs[None, :] - cx) ** 2) / (2 * sx * sx)
                - ((ys[:, None] - cy) ** 2) / (2 * sy * sy)
            )
            ci, cj = min(int(cy), h - 1), min(int(cx), w - 1)
            g[ci, cj] = 1.0
            out[0] = np.maximum(out[0], g)
            mine = (g >= 0.5) & (g > owner)  # a cell regresses the box whose Gaussian is highest
            owner = np.where(mine, g, owner)
            out[1] = np.where(mine, np.log(bw), out[1])
            out[2] = np.where(mine, np.log(bh), out[2])
            out[3] = np.where(mine, cx - jj, out[3])
            out[4] = np.where(mine, cy - ii, out[4])
        out[5] = owner
        return out

    def loss(self, maps: Tensor, boxes: list[Tensor]) -> dict[str, Tensor]:
        """Focal heatmap loss and weighted L1 size/offset losses, each per expert."""
        h, w = maps.shape[-2:]
        t = torch.from_numpy(np.stack([self.encode(b.numpy(), (h, w)) for b in boxes]))
        maps = maps.float()
        heat_t, weight = t[:, 0], t[:, 5]
        pos = heat_t.eq(1.0).float()
        num = pos.sum().clamp(min=1.0)
        logit = maps[:, 0]
        p = torch.sigmoid(logit).clamp(1e-4, 1 - 1e-4)
        pos_loss = -F.logsigmoid(logit) * (1 - p) ** 2 * pos
        neg_loss = -F.logsigmoid(-logit) * p**2 * (1 - heat_t) ** 4 * (1 - pos)
        wsum = weight.sum().clamp(min=1e-6)
        size = (F.l1_loss(maps[:, 1:3], t[:, 1:3], reduction="none").sum(1) * weight).sum() / wsum
        offset = (F.l1_loss(maps[:, 3:5], t[:, 3:5], reduction="none").sum(1) * weight).sum() / wsum
        return {"heatmap": (pos_loss.sum() + neg_loss.sum()) / num, "size": size, "offset": offset}

    # -- inference -----------------------------------------------------------------------
    def decode(self, maps: Tensor) -> list[dict[str, Tensor]]:
        """Boxes at the heatmap's local maxima, best first (at most ``detections_per_img``)."""
        maps = maps.float()
        b, _, h, w = maps.shape
        s = float(self.out_stride)
        heat = torch.sigmoid(maps[:, 0:1])
        peaks = heat * (F.max_pool2d(heat, 3, 1, 1) == heat).to(heat.dtype)
        k = min(self.topk_candidates, h * w)
        scores, idx = peaks.flatten(1).topk(k, dim=1)  # (B, K)
        out = []
        for i in range(b):
            rest = maps[i, 1:].flatten(1)[:, idx[i]]  # (4, K)
            cx = (torch.remainder(idx[i], w).to(maps.dtype) + rest[2]) * s
            cy = (torch.div(idx[i], w, rounding_mode="floor").to(maps.dtype) + rest[3]) * s
            bw, bh = rest[0].clamp(max=6.0).exp() * s, rest[1].clamp(max=6.0).exp() * s
            boxes = torch.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], dim=1)
            sc = scores[i]
            keep = sc >= self.score_thresh
            boxes, sc = boxes[keep], sc[keep]
            keep = nms(boxes, sc, self.nms_thresh)[: self.detections_per_img]
            boxes, sc = boxes[keep], sc[keep]
            out.append(
                {"boxes": boxes, "scores": sc, "labels": torch.ones_like(sc, dtype=torch.int64)}
            )
        return out
