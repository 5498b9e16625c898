"""Checkpoints as a folder: ``model.safetensors`` (weights) + ``config.json`` (everything else).

``config.json`` holds the task spec, the model config and free-form ``extra`` (seed,
epoch, metrics...), so a checkpoint rebuilds its own network without any outside
knowledge. Weights are stored with safetensors, never pickled: loading a checkpoint can
not run code. Each file is written by the data format's checkpoint writer (shared with the detectors)
through its atomic writer (a temporary
name, then one rename), so an interrupted save never leaves a half-written file under the
real name.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from safetensors import SafetensorError
from safetensors.torch import load_file

from sanet.data.format import CONFIG_NAME, WEIGHTS_NAME, write_checkpoint_folder
from sanet.model.build import build_model
from sanet.model.config import ModelConfig
from sanet.model.sanet import SANet
from sanet.tasks.spec import TaskSpec

FORMAT_VERSION = 1


def save_checkpoint(
    path_dir: str | os.PathLike,
    model: SANet,
    task: TaskSpec | None = None,
    config: ModelConfig | None = None,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write ``model`` (and its task/config, by default the model's own) to ``path_dir``.

    ``extra`` must be JSON-serialisable. Returns the checkpoint folder.
    """
    path = Path(path_dir)
    task = task or model.task
    config = config or model.config
    meta = {
        "format_version": FORMAT_VERSION,
        "task": task.to_dict(),
        "model": config.to_dict(),
        "extra": extra or {},
    }
    write_checkpoint_folder(path, model, meta)
    return path


def load_checkpoint(
    path_dir: str | os.PathLike, map_location: str = "cpu"
) -> tuple[SANet, TaskSpec, ModelConfig, dict[str, Any]]:
    """Rebuild the network saved by ``save_checkpoint``; returns (model, task, config, extra).

    The model is returned in eval mode. Raises FileNotFoundError for a missing file and
    ValueError for an unreadable or mismatched one, naming the file.
    """
    path = Path(path_dir)
    config_file, weights_file = path / CONFIG_NAME, path / WEIGHTS_NAME
    for f in (config_file, weights_file):
        if not f.is_file():
            raise FileNotFoundError(f"checkpoint file missing: {f}")
    try:
        meta = json.loads(config_file.read_text(encoding="utf-8"))
        if meta.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"unsupported format_version {meta.get('format_version')!r}")
        task = TaskSpec.from_dict(meta["task"])
        config = ModelConfig.from_dict(meta["model"])
        extra = meta.get("extra", {})
    except (json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError) as e:
        raise ValueError(f"invalid checkpoint config {config_file}: {e}") from e

    try:
        state = load_file(str(weights_file), device=map_location)
    except (SafetensorError, OSError) as e:
        raise ValueError(f"unreadable checkpoint weights {weights_file}: {e}") from e
    model = build_model(task, config)
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as e:
        raise ValueError(f"weights in {weights_file} do not match {config_file}: {e}") from e
    model.to(map_location).eval()
    return model, task, config, extra
