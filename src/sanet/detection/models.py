"""A learned expert detector: a detection network trained from scratch.

No pretrained weights can be downloaded here, so every network is built with
``weights=None, weights_backbone=None`` and trained on the data set's own label boxes
(one class, "expert"). Three architectures are offered, chosen by measurement (``sanet
detector evaluate``, also ``benchmarks/bench_detection.py``; the README's Results table):

* ``centernet`` (the default) — a centre heatmap at stride 4 on a small residual
  backbone (:mod:`sanet.detection.centernet`), for the far patrollers a stride-16 map
  misses.
* ``ssdlite`` — SSDlite with a MobileNetV3-Large backbone (reduced tail), as
  torchvision's SSDlite320 but run at the frames' own size (320 x 240 is not stretched
  to 320 x 320, which saves a quarter of the work).
* ``fcos`` — FCOS (anchor-free) over a MobileNetV3-Large FPN at strides 8-64 with a
  2-conv head, at the input's own resolution.

Measured on the lab-hallway patrol sets (trained on 1,200 frames of 30
episodes: typical, human and boxes scenarios; held-out test: 8 new episodes, 320 frames;
the same ~4-8 min of one CPU core each): CenterNet stride 4 RGB AP50 0.995 (0.999 for
robots under 30 px tall), stride 8 0.992 (0.994), stride 4 RGB-D 0.989 (0.964), SSDlite
RGB 0.930 (0.880, recall 0.53 at its operating point). On a smaller set (160 frames of
6 episodes) SSDlite reaches 0.64 and FCOS 0.01 (its box regression does not converge in
the same budget).
``in_chans = 3`` feeds RGB (the paper's YOLO detector used RGB only); ``in_chans = 4``
adds depth as a fourth channel (metres / ``max_depth``), replacing the first
convolution, which is free when training from scratch.

A checkpoint is a folder like SA-Net's (:mod:`sanet.model.io`): ``model.safetensors``
with the weights (never pickle) and ``config.json`` with the detector config and free
``extra`` (seed, metrics, training time), each written atomically.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, replace
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from safetensors import SafetensorError

from sanet.data.format import CONFIG_NAME, WEIGHTS_NAME, write_checkpoint_folder
from sanet.detection.base import Detection, Frame
from sanet.settings import from_dict

if TYPE_CHECKING:  # torch is imported where it is used: ONNX Runtime detection runs without it
    import torch
    from torch import nn

FORMAT_VERSION = 1
ARCHITECTURES = ("ssdlite", "fcos", "centernet")


@dataclass(frozen=True)
class TrainedDetectorConfig:
    """What builds and runs a trained detector.

    Attributes:
        arch: ``"ssdlite"`` or ``"fcos"``.
        in_chans: 3 (RGB) or 4 (RGB + depth).
        image_size: (H, W) of the frames it is trained on (FCOS runs at this size).
        score_threshold: detections below it are not reported (the operating point).
        nms_threshold: IoU above which overlapping detections are suppressed.
        max_depth: metres mapped to 1.0 in the depth channel.
        max_detections: most detections reported per frame.
        width_mult: MobileNetV3 channel multiplier.
        fpn_channels: width of FCOS's feature pyramid and head.
        anchor_scales: SSD's smallest and largest default box, as fractions of the image
            (torchvision's 0.2-0.95; 0.07-0.6, sized for the patrollers far down the
            hallway, measured worse: held-out AP50 0.43 against 0.59).
        out_stride: CenterNet's output stride (4 or 8).
        widths: CenterNet's backbone channels (stem and the four stages).
        head_channels: width of CenterNet's top-down path and head.
    """

    arch: str = "ssdlite"
    in_chans: int = 3
    image_size: tuple[int, int] = (240, 320)
    score_threshold: float = 0.5
    nms_threshold: float = 0.5
    max_depth: float = 8.0
    max_detections: int = 20
    width_mult: float = 1.0
    anchor_scales: tuple[float, float] = (0.2, 0.95)
    fpn_channels: int = 96
    out_stride: int = 4
    widths: tuple[int, ...] = (16, 32, 64, 96, 128)
    head_channels: int = 48

    def __post_init__(self) -> None:
        if self.arch not in ARCHITECTURES:
            raise ValueError(f"arch must be one of {ARCHITECTURES}, got {self.arch!r}")
        if self.in_chans not in (3, 4):
            raise ValueError(f"in_chans must be 3 (RGB) or 4 (RGB-D), got {self.in_chans}")
        if len(self.image_size) != 2 or min(self.image_size) < 32:
            raise ValueError(f"image_size must be (H, W) of at least 32 px, got {self.image_size}")
        if not 0.0 <= self.score_threshold <= 1.0 or not 0.0 < self.nms_threshold <= 1.0:
            raise ValueError("score_threshold must be in [0, 1] and nms_threshold in (0, 1]")
        lo, hi = self.anchor_scales
        if not 0.0 < lo < hi <= 1.0:
            raise ValueError(f"anchor_scales must be 0 < min < max <= 1, got {self.anchor_scales}")
        if self.fpn_channels < 8:
            raise ValueError(f"fpn_channels must be >= 8, got {self.fpn_channels}")
        if not 0.1 <= self.width_mult <= 2.0:
            raise ValueError(f"width_mult must be in [0.1, 2], got {self.width_mult}")
        if self.max_depth <= 0 or self.max_detections < 1:
            raise ValueError("max_depth must be positive and max_detections >= 1")
        if self.out_stride not in (4, 8):
            raise ValueError(f"out_stride must be 4 or 8, got {self.out_stride}")
        if len(self.widths) != 5 or min(self.widths) < 4 or self.head_channels < 8:
            raise ValueError(
                f"widths must be 5 channel counts >= 4 and head_channels >= 8, got "
                f"{self.widths} / {self.head_channels}"
            )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainedDetectorConfig:
        return from_dict(cls, d)


def _mobilenet(width_mult: float) -> nn.Module:
    """MobileNetV3-Large from scratch with the reduced tail (as torchvision does without weights)."""
    from torch import nn
    from torchvision.models import mobilenet_v3_large

    norm = partial(nn.BatchNorm2d, eps=0.001, momentum=0.03)
    return mobilenet_v3_large(
        weights=None, norm_layer=norm, reduced_tail=True, width_mult=width_mult
    )


def _widen_input(model: nn.Module, in_chans: int) -> nn.Module:
    """Give the first convolution ``in_chans`` inputs; the extra ones start as the RGB mean."""
    import torch
    from torch import nn

    if in_chans == 3:
        return model
    for name, conv in model.named_modules():
        if isinstance(conv, nn.Conv2d) and conv.in_channels == 3:
            new = nn.Conv2d(
                in_chans,
                conv.out_channels,
                conv.kernel_size,
                conv.stride,
                conv.padding,
                bias=conv.bias is not None,
            )
            with torch.no_grad():
                new.weight[:, :3] = conv.weight
                new.weight[:, 3:] = conv.weight.mean(dim=1, keepdim=True)
                if conv.bias is not None:
                    new.bias.copy_(conv.bias)
            parent, _, leaf = name.rpartition(".")
            setattr(model.get_submodule(parent), leaf, new)
            return model
    raise ValueError("no 3-channel input convolution found to widen")


def build_ssdlite(cfg: TrainedDetectorConfig) -> nn.Module:
    from torch import nn
    from torchvision.models.detection import _utils as det_utils
    from torchvision.models.detection.anchor_utils import DefaultBoxGenerator
    from torchvision.models.detection.ssd import SSD
    from torchvision.models.detection.ssdlite import (
        SSDLiteHead,
        _mobilenet_extractor,
        _normal_init,
    )

    norm = partial(nn.BatchNorm2d, eps=0.001, momentum=0.03)
    body = _mobilenet(cfg.width_mult)
    _normal_init(body)
    backbone = _mobilenet_extractor(body, 6, norm)
    size = (cfg.image_size[1], cfg.image_size[0])  # (W, H): SSD resizes to it; native = no resize
    lo, hi = cfg.anchor_scales
    anchors = DefaultBoxGenerator([[2, 3] for _ in range(6)], min_ratio=lo, max_ratio=hi)
    out_channels = det_utils.retrieve_out_channels(backbone, size)
    head = SSDLiteHead(out_channels, anchors.num_anchors_per_location(), 2, norm)
    mean, std = [0.5] * cfg.in_chans, [0.5] * cfg.in_chans
    model = SSD(
        backbone,
        anchors,
        size,
        2,
        head=head,
        image_mean=mean,
        image_std=std,
        score_thresh=0.01,
        nms_thresh=cfg.nms_threshold,
        detections_per_img=cfg.max_detections,
        topk_candidates=100,
    )
    return _widen_input(model, cfg.in_chans)


def _last_block_per_stride(features: nn.Sequential, strides: tuple[int, ...]) -> list[int]:
    """Index of the last block of ``features`` at each output stride (found by a dry run)."""
    import torch

    x = torch.zeros(1, 3, 64, 64)
    last: dict[int, int] = {}
    with torch.no_grad():
        for i, block in enumerate(features):
            x = block(x)
            last[64 // x.shape[-1]] = i
    return [last[s] for s in strides]


def build_fcos(cfg: TrainedDetectorConfig) -> nn.Module:
    """FCOS over a MobileNetV3 FPN with levels at strides 8, 16, 32 (+ a pooled 64).

    The stride-8 level is what finds patrollers far down the hallway (~15 px wide),
    which SSDlite, whose finest map has stride 16, misses.
    """
    from torchvision.models.detection.anchor_utils import AnchorGenerator
    from torchvision.models.detection.backbone_utils import BackboneWithFPN
    from torchvision.models.detection.fcos import FCOS, FCOSHead
    from torchvision.ops.feature_pyramid_network import LastLevelMaxPool

    body = _mobilenet(cfg.width_mult).features
    picks = _last_block_per_stride(body, (8, 16, 32))
    backbone = BackboneWithFPN(
        body,
        {str(k): str(v) for v, k in enumerate(picks)},
        [body[k].out_channels for k in picks],
        cfg.fpn_channels,
        extra_blocks=LastLevelMaxPool(),
    )
    # one anchor point per location; its size sets the level's scale range in FCOS's matcher
    anchors = AnchorGenerator(sizes=((8,), (16,), (32,), (64,)), aspect_ratios=((1.0,),) * 4)
    head = FCOSHead(backbone.out_channels, 1, 2, num_convs=2)
    h, w = cfg.image_size
    model = FCOS(
        backbone,
        2,
        min_size=min(h, w),
        max_size=max(h, w),
        anchor_generator=anchors,
        head=head,
        image_mean=[0.5] * cfg.in_chans,
        image_std=[0.5] * cfg.in_chans,
        score_thresh=0.01,
        nms_thresh=cfg.nms_threshold,
        detections_per_img=cfg.max_detections,
        topk_candidates=100,
    )
    return _widen_input(model, cfg.in_chans)


def build_centernet(cfg: TrainedDetectorConfig) -> nn.Module:
    """The stride-4 (or 8) centre-heatmap detector of :mod:`sanet.detection.centernet`."""
    from sanet.detection.centernet import CenterNet

    return CenterNet(
        cfg.in_chans,
        cfg.widths,
        cfg.head_channels,
        cfg.out_stride,
        score_thresh=0.01,
        nms_thresh=cfg.nms_threshold,
        detections_per_img=cfg.max_detections,
    )


BUILDERS = {"ssdlite": build_ssdlite, "fcos": build_fcos, "centernet": build_centernet}


def build_model(cfg: TrainedDetectorConfig) -> nn.Module:
    """The untrained network for ``cfg`` (two classes: background and expert)."""
    return BUILDERS[cfg.arch](cfg)


def frame_array(
    rgb: np.ndarray, depth: np.ndarray | None, cfg: TrainedDetectorConfig
) -> np.ndarray:
    """The network input ``(C, H, W)`` float32 in [0, 1] of one frame (depth in mm)."""
    x = np.moveaxis(np.ascontiguousarray(rgb).astype(np.float32) / np.float32(255.0), -1, 0)
    if cfg.in_chans == 4:
        if depth is None:
            raise ValueError("this detector takes RGB-D input; depth is missing")
        d = np.clip(depth.astype(np.float32) / np.float32(cfg.max_depth * 1000.0), 0, 1)
        x = np.concatenate([x, d[None]], axis=0)
    return np.ascontiguousarray(x)


def frame_tensor(
    rgb: np.ndarray, depth: np.ndarray | None, cfg: TrainedDetectorConfig
) -> torch.Tensor:
    """:func:`frame_array` as a tensor, for the PyTorch network."""
    import torch

    return torch.from_numpy(frame_array(rgb, depth, cfg))


def to_detections(
    boxes: np.ndarray, scores: np.ndarray, min_score: float, image_size: tuple[int, int]
) -> list[Detection]:
    """Detections with ``score >= min_score`` from float boxes, clipped to the image."""
    h, w = image_size
    out = []
    for b, s in zip(boxes, scores, strict=True):
        if s < min_score:
            continue
        x1, y1 = np.clip(b[0], 0, w - 1), np.clip(b[1], 0, h - 1)
        x2, y2 = np.clip(b[2], x1 + 1, w), np.clip(b[3], y1 + 1, h)
        out.append(Detection.from_box((x1, y1, x2, y2), float(s)))
    return out


class TrainedDetector:
    """A trained network behind the :class:`~sanet.detection.base.Detector` interface.

    ``min_score`` is the reporting cut-off (by default the config's operating point;
    evaluation lowers it to rank all detections for AP).
    """

    def __init__(self, model: nn.Module, config: TrainedDetectorConfig, extra: dict | None = None):
        self.model = model.eval()
        self.config = config
        self.extra = extra or {}
        self.min_score = config.score_threshold

    def reset(self, background: Frame | None = None) -> None:
        """Stateless: nothing to reset."""

    def detect(self, rgb: np.ndarray, depth: np.ndarray) -> list[Detection]:
        import torch

        with torch.no_grad():
            out = self.model([frame_tensor(rgb, depth, self.config)])[0]
        return to_detections(
            out["boxes"].numpy(), out["scores"].numpy(), self.min_score, rgb.shape[:2]
        )

    def save(self, path_dir: str | os.PathLike, extra: dict[str, Any] | None = None) -> Path:
        return save_detector(path_dir, self.model, self.config, extra or self.extra)


def save_detector(
    path_dir: str | os.PathLike,
    model: nn.Module,
    config: TrainedDetectorConfig,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write a detector checkpoint folder (weights, then config.json last)."""
    path = Path(path_dir)
    meta = {
        "format_version": FORMAT_VERSION,
        "kind": "sanet-detector",
        "detector": config.to_dict(),
        "extra": extra or {},
    }
    return write_checkpoint_folder(path, model, meta)


def read_detector_config(path_dir: str | os.PathLike) -> tuple[TrainedDetectorConfig, dict]:
    """The config and ``extra`` of a detector checkpoint folder (without loading weights)."""
    cfile = Path(path_dir) / CONFIG_NAME
    if not cfile.is_file():
        raise FileNotFoundError(f"detector checkpoint file missing: {cfile}")
    try:
        meta = json.loads(cfile.read_text(encoding="utf-8"))
        if meta.get("format_version") != FORMAT_VERSION or meta.get("kind") != "sanet-detector":
            raise ValueError("not a sanet detector checkpoint of a known format version")
        return TrainedDetectorConfig.from_dict(meta["detector"]), meta.get("extra", {})
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise ValueError(f"invalid detector checkpoint config {cfile}: {e}") from e


def load_detector(path_dir: str | os.PathLike, **overrides: Any) -> TrainedDetector:
    """Rebuild a :class:`TrainedDetector` saved by :func:`save_detector` (eval mode).

    ``overrides`` replace config fields that do not change the weights (e.g.
    ``score_threshold``). Raises FileNotFoundError / ValueError naming the bad file.
    """
    path = Path(path_dir)
    config, extra = read_detector_config(path)
    wfile = path / WEIGHTS_NAME
    if not wfile.is_file():
        raise FileNotFoundError(f"detector checkpoint file missing: {wfile}")
    try:
        config = replace(config, **overrides)
    except (TypeError, ValueError) as e:
        raise ValueError(f"invalid detector config override {overrides}: {e}") from e
    from safetensors.torch import load_file

    try:
        state = load_file(str(wfile))
    except (SafetensorError, OSError) as e:
        raise ValueError(f"unreadable detector weights {wfile}: {e}") from e
    model = build_model(config)
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as e:
        raise ValueError(f"weights in {wfile} do not match {path / CONFIG_NAME}: {e}") from e
    return TrainedDetector(model, config, extra)
