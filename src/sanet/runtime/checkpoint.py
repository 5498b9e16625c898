"""What the runtime needs from a checkpoint folder, read from its JSON without loading torch.

A SA-Net checkpoint (:mod:`sanet.model.io`) is ``model.safetensors`` + ``config.json``
whose ``extra.run.sample`` (written by ``sanet train``) says how the model's inputs are
cut. The ONNX path of the runtime needs only that JSON and the ``.onnx`` file exported
from the weights, so it reads the config here instead of through ``sanet.model`` or
``sanet.training``: importing either loads PyTorch, which alone takes ~600 MB of
resident memory with this project's torch build (measured: 730 MB RSS after ``import
torch`` against 143 MB for numpy + OpenCV + SciPy + ONNX Runtime).

The file names and format version repeat :mod:`sanet.model.io`'s (a test checks they agree).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sanet.data.samples import SampleConfig
from sanet.tasks.spec import TaskSpec

WEIGHTS_NAME = "model.safetensors"
CONFIG_NAME = "config.json"
FORMAT_VERSION = 1
DETECTOR_KIND = "sanet-detector"


@dataclass(frozen=True)
class ModelInfo:
    """A SA-Net checkpoint as the runtime sees it.

    Attributes:
        path: the checkpoint folder.
        task: the task spec (class names, grid).
        sample: how inputs are cut (frame and crop sizes, masking, frames per sequence).
        heads: the network's output heads, in the model's order.
        digest: hash of the weights and config.json bytes; names the cached ONNX export.
        arch: ``"sanet+"`` (calibrated inputs) or ``"paper"`` (the paper's network).
    """

    path: Path
    task: TaskSpec
    sample: SampleConfig
    heads: tuple[str, ...]
    digest: str
    arch: str = "paper"


def checkpoint_digest(path_dir: str | os.PathLike) -> str:
    """16 hex digits of sha256 over ``config.json`` and ``model.safetensors`` (any checkpoint)."""
    path = Path(path_dir)
    h = hashlib.sha256()
    for name in (CONFIG_NAME, WEIGHTS_NAME):
        f = path / name
        if not f.is_file():
            raise FileNotFoundError(f"checkpoint file missing: {f}")
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()[:16]


def _read_config(path: Path) -> dict[str, Any]:
    cfile = path / CONFIG_NAME
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: no such checkpoint folder")
    if not cfile.is_file():
        raise FileNotFoundError(f"checkpoint file missing: {cfile}")
    try:
        meta = json.loads(cfile.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{cfile}: not a checkpoint config (invalid JSON: {e})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{cfile}: not a checkpoint config (expected a JSON object)")
    return meta


def is_detector_checkpoint(path_dir: str | os.PathLike) -> bool:
    """True when ``path_dir`` holds a trained detector's checkpoint (not SA-Net's)."""
    try:
        return _read_config(Path(path_dir)).get("kind") == DETECTOR_KIND
    except (FileNotFoundError, ValueError):
        return False


def read_model_info(model_dir: str | os.PathLike) -> ModelInfo:
    """Task, sample config and heads of a SA-Net checkpoint saved by ``sanet train``.

    Raises FileNotFoundError for a missing folder or file, ValueError naming the file and
    the field for anything else (a detector checkpoint, an unknown format version, a
    model saved without its run config).
    """
    path = Path(model_dir)
    meta = _read_config(path)
    cfile = path / CONFIG_NAME
    if meta.get("kind") == DETECTOR_KIND:
        raise ValueError(
            f"{path}: is a detector checkpoint, not a SA-Net model (pass it as the detector)"
        )
    if meta.get("format_version") != FORMAT_VERSION:
        raise ValueError(
            f"{cfile}: format_version {meta.get('format_version')!r}, expected {FORMAT_VERSION} "
            "(is this a SA-Net checkpoint folder?)"
        )
    try:
        task = TaskSpec.from_dict(meta["task"])
        model = meta["model"]
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{cfile}: invalid task/model section ({e})") from None
    try:
        sample = SampleConfig.from_dict(meta["extra"]["run"]["sample"])
    except KeyError:
        raise ValueError(
            f"{cfile}: no run config (extra.run.sample); was it saved by sanet train?"
        ) from None
    except (TypeError, ValueError) as e:
        raise ValueError(f"{cfile}: invalid extra.run.sample ({e})") from None
    if tuple(model.get("frame_size", sample.frame_size)) != tuple(sample.frame_size):
        raise ValueError(
            f"{cfile}: model frame_size {model.get('frame_size')} differs from the samples' "
            f"{list(sample.frame_size)}"
        )
    use_relative = bool(model.get("use_relative", True))
    heads = tuple(h for h in task.heads if use_relative or h not in task.relative_heads)
    arch = "sanet+" if model.get("plus") else "paper"
    return ModelInfo(path, task, sample, heads, checkpoint_digest(path), arch)


def detector_digest(det_dir: str | os.PathLike) -> str:
    """Digest of a trained detector's checkpoint; ValueError if the folder is not one."""
    path = Path(det_dir)
    meta = _read_config(path)
    if meta.get("kind") != DETECTOR_KIND:
        raise ValueError(
            f"{path}: not a detector checkpoint (config.json kind is {meta.get('kind')!r}, "
            f"expected {DETECTOR_KIND!r}); a SA-Net model goes first, the detector after "
            "--detector"
        )
    return checkpoint_digest(path)
