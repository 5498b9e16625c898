"""Lightning checkpoints without pickle: tensors in safetensors, everything else in JSON.

Lightning's resumable checkpoint is a nested dict (weights, optimizer state, loop
progress, callback state). :class:`SafetensorsCheckpointIO` stores it as a folder
``NAME.ckpt/`` holding ``tensors.safetensors`` and ``tree.json``, where the JSON keeps
the structure (including integer dict keys, tuples and ``None``) and points at the
tensors by name. Nothing is ever unpickled on load, so a checkpoint from a stranger is
safe to open. The folder is written under a temporary name and renamed into place; the
checkpoint it replaces is first renamed to ``NAME.ckpt.old``, so a process killed between
the two renames leaves one complete checkpoint, which :func:`recover_tree` puts back.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import torch
from lightning.pytorch.plugins.io import CheckpointIO
from safetensors.torch import load_file, save_file

from sanet.data.format import atomic_write_text


def flatten(obj: Any, tensors: dict[str, torch.Tensor]) -> Any:
    """JSON-able structure of ``obj`` with tensors moved into ``tensors``."""
    if isinstance(obj, torch.Tensor):
        key = f"t{len(tensors)}"
        tensors[key] = obj.detach().cpu().contiguous()
        return {"__tensor__": key}
    if isinstance(obj, dict):
        return {"__dict__": [[flatten(k, tensors), flatten(v, tensors)] for k, v in obj.items()]}
    if isinstance(obj, tuple):
        return {"__tuple__": [flatten(v, tensors) for v in obj]}
    if isinstance(obj, list):
        return [flatten(v, tensors) for v in obj]
    if isinstance(obj, (bool, int, float, str)) or obj is None:
        return obj
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalars
        return obj.item()
    if isinstance(obj, torch.dtype | torch.device):
        return str(obj)
    raise TypeError(f"cannot store a {type(obj).__name__} in a checkpoint without pickle")


def unflatten(obj: Any, tensors: dict[str, torch.Tensor]) -> Any:
    if isinstance(obj, dict):
        if "__tensor__" in obj:
            return tensors[obj["__tensor__"]]
        if "__dict__" in obj:
            return {_key(unflatten(k, tensors)): unflatten(v, tensors) for k, v in obj["__dict__"]}
        if "__tuple__" in obj:
            return tuple(unflatten(v, tensors) for v in obj["__tuple__"])
        return {k: unflatten(v, tensors) for k, v in obj.items()}
    if isinstance(obj, list):
        return [unflatten(v, tensors) for v in obj]
    return obj


def _key(k: Any) -> Any:
    return tuple(k) if isinstance(k, list) else k


def save_tree(tree: dict[str, Any], path: str | os.PathLike) -> None:
    path = Path(path)
    tmp = path.with_name(path.name + ".partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    tensors: dict[str, torch.Tensor] = {}
    structure = flatten(tree, tensors)
    # safetensors refuses shared storage; clone views so each tensor owns its memory
    save_file({k: v.clone() for k, v in tensors.items()}, str(tmp / "tensors.safetensors"))
    atomic_write_text(tmp / "tree.json", json.dumps(structure))
    old = path.with_name(path.name + ".old")
    if old.exists():
        shutil.rmtree(old)
    if path.exists():
        os.replace(path, old)
    os.replace(tmp, path)
    if old.exists():
        shutil.rmtree(old)


def recover_tree(path: str | os.PathLike) -> bool:
    """Put back ``path`` from ``path.old`` if a save was killed between its two renames."""
    path = Path(path)
    old = path.with_name(path.name + ".old")
    if not path.exists() and (old / "tree.json").exists():
        os.replace(old, path)
        return True
    return False


def load_tree(path: str | os.PathLike) -> dict[str, Any]:
    path = Path(path)
    try:
        tensors = load_file(str(path / "tensors.safetensors"))
        structure = json.loads((path / "tree.json").read_text())
    except FileNotFoundError as e:
        raise FileNotFoundError(
            f"{path}: not a sanet checkpoint folder ({e.filename} missing)"
        ) from None
    return unflatten(structure, tensors)


class SafetensorsCheckpointIO(CheckpointIO):
    """Lightning checkpoint IO that never pickles (see module docstring)."""

    def save_checkpoint(
        self, checkpoint: dict[str, Any], path: str | os.PathLike, storage_options: Any = None
    ) -> None:
        save_tree(checkpoint, path)

    def load_checkpoint(
        self, path: str | os.PathLike, map_location: Any = None, weights_only: bool | None = None
    ) -> dict[str, Any]:
        return load_tree(path)

    def remove_checkpoint(self, path: str | os.PathLike) -> None:
        shutil.rmtree(path, ignore_errors=True)
