"""Tiny seeded configs, tasks and inputs for the SA-Net model tests (seconds on CPU)."""

from __future__ import annotations

import dataclasses

import torch

from sanet.model import ModelConfig, SANet
from sanet.tasks import TaskSpec

# A 3D pick-and-place style task: 5 x 5 x 4 cells of 4 cm, one action per signed axis.
ARM = TaskSpec(
    name="arm",
    grid_shape=(5, 5, 4),
    cell_size=(0.04, 0.04, 0.04),
    origin=(0.0, 0.0, 0.0),
    orientations=("point+x", "point-x", "point+y", "point-y", "point+z", "point-z"),
    actions=("+x", "-x", "+y", "-y", "+z", "-z"),
    motion="cartesian",
)

TINY = ModelConfig(frame_size=(60, 80), crop_size=(50, 75), filters=8, fc_dim=32, dropout=0.1)


def tiny(**changes) -> ModelConfig:
    """The tiny test config with some fields changed."""
    return dataclasses.replace(TINY, **changes)


def make_inputs(
    cfg: ModelConfig, batch: int = 2, seed: int = 0
) -> tuple[torch.Tensor, torch.Tensor]:
    """Random normalised RGB-D inputs, with some invalid (zero) depth pixels."""
    g = torch.Generator().manual_seed(seed)
    frame = torch.rand(batch, cfg.in_chans, *cfg.frame_size, generator=g)
    crops = torch.rand(batch, cfg.seq_len, cfg.in_chans, *cfg.crop_size, generator=g)
    if cfg.in_chans == 4:
        frame[:, 3, :5] = 0.0  # a band with no depth reading
        crops[:, :, 3, :, :4] = 0.0
    return frame, crops


def make_targets(model: SANet, batch: int, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    sizes = model.task.head_sizes()
    return {h: torch.randint(0, sizes[h], (batch,), generator=g) for h in model.heads}


def make_plus_inputs(cfg: ModelConfig, task, batch: int = 2, seed: int = 0) -> dict:
    """Random calibrated inputs for ``sanet+``: RGB-D + foreground, a level camera 1 m up
    looking along +x, box geometry of an object 3 m ahead."""
    from sanet.model.geometry import NUM_GEOMETRY

    g = torch.Generator().manual_seed(seed)
    frame = torch.rand(batch, 5, *cfg.frame_size, generator=g)
    crops = torch.rand(batch, cfg.seq_len, 5, *cfg.crop_size, generator=g)
    frame[:, 4], crops[:, :, 4] = (frame[:, 4] > 0.5).float(), (crops[:, :, 4] > 0.5).float()
    frame[:, 3, :5] = 0.0
    h, w = cfg.frame_size
    K = torch.tensor([[40.0, 40.0, (w - 1) / 2, (h - 1) / 2]]).repeat(batch, 1)
    pose = torch.tensor([[[0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 1.0]]])
    geo = torch.rand(batch, cfg.seq_len, NUM_GEOMETRY, generator=g)
    geo[..., 0] += 3.0
    return {
        "frame": frame,
        "crops": crops,
        "geometry": geo,
        "frame_K": K,
        "crop_K": K * 0.9,
        "pose": pose.repeat(batch, 1, 1),
    }
