"""Tiny seeded fixtures for the runtime tests: a randomly initialised SA-Net checkpoint.

The runtime needs the same model in every path it compares (ONNX vs eager, the ROS node
vs ``sanet predict``), not an accurate one, so the checkpoint is a seeded random
``SANet`` saved with :func:`sanet.model.io.save_checkpoint` and the run config that
``sanet train`` would store beside it.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import torch

from sanet.model import SANet, build_model
from sanet.model.io import save_checkpoint
from sanet.tasks import PATROL, TaskSpec
from sanet.training.config import RunConfig


def make_model(
    path: str | Path,
    frame_size: tuple[int, int] = (48, 64),
    crop_size: tuple[int, int] = (30, 45),
    seed: int = 0,
    filters: int = 8,
    fc_dim: int = 32,
    arch: str = "paper",
    task: TaskSpec = PATROL,
    plus: dict | None = None,
) -> Path:
    """A random (seeded) SA-Net checkpoint folder for ``task`` with its run config
    (``plus``: the sanet+ switches besides the tiny ``geo_dim``)."""
    plus = {"geo_dim": 8, **(plus or {})} if arch == "sanet+" else None
    run = RunConfig.make(
        frame_size=frame_size, crop_size=crop_size, seed=seed, arch=arch, plus=plus
    )
    run.model.filters, run.model.fc_dim = filters, fc_dim
    torch.manual_seed(seed)
    model: SANet = build_model(task, run.model).eval()
    return save_checkpoint(path, model, extra={"run": run.to_dict(), "seed": seed})


def frame_folder(episode: Path, out: Path, background: bool = True) -> Path:
    """A raw frame folder (rgb/, depth/[, background/]) copied from a data set episode."""
    for sub in ("rgb", "depth") + (("background",) if background else ()):
        shutil.copytree(episode / sub, out / sub)
    return out
