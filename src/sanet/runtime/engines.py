"""Inference backends of the runtime: SA-Net and the detector on ONNX Runtime or eager PyTorch.

Both SA-Net engines take the model's named inputs as float32 numpy arrays (from
:func:`sanet.data.samples.to_arrays`, batch first: several experts of one frame are one
call) and return per-head class probabilities. ONNX Runtime is the default; eager
PyTorch is the reference (tests compare the two) and a fallback (``backend="eager"``).
The ONNX engine feeds the session by input name and never imports torch.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Protocol

import numpy as np

from sanet import heads as aux_heads
from sanet.detection.base import Detector, DetectorSpec
from sanet.runtime.checkpoint import ModelInfo, is_detector_checkpoint

BACKENDS = ("onnx", "eager")
#: regression outputs the runtime reads: ``position`` (B, ndim) grid units, ``yaw`` (B, T, 2)
#: the world heading's (cos, sin) per crop, ``pose_logstd`` (B, ndim [+ 1]) their log
#: standard deviations (grid units per axis, then radians)
POSE_OUTPUTS = ("position", "yaw", "pose_logstd")


def softmax(logits: np.ndarray) -> np.ndarray:
    z = logits - logits.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


class SANetEngine(Protocol):
    """Named inputs ``{name: (B, ...) float32}`` in, ``{head: (B, classes)}`` probabilities out
    (the task's heads, then the model's auxiliary heads such as ``moving``), and the raw
    values of the regressions in ``regressions`` (:data:`POSE_OUTPUTS` a sanet+ has)."""

    heads: tuple[str, ...]
    regressions: tuple[str, ...]
    input_names: tuple[str, ...]

    def __call__(self, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]: ...


def _check_names(inputs: dict[str, np.ndarray], wanted: tuple[str, ...], what: str) -> None:
    missing = [n for n in wanted if n not in inputs]
    if missing:
        raise ValueError(f"{what} needs inputs {list(wanted)}; missing {missing}")


def ort_session(path: str | os.PathLike, threads: int):
    """A CPU ONNX Runtime session with ``threads`` intra-op threads (0: its default)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    if threads > 0:
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
    # no busy-waiting between runs: the cores are shared with the camera driver, the ROS
    # executor and (on the project's machines) other jobs
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    return ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])


class OnnxEngine:
    """SA-Net exported to ONNX (see :mod:`sanet.runtime.onnx_cache`), on ONNX Runtime."""

    def __init__(self, path: str | os.PathLike, info: ModelInfo, threads: int = 1):
        self.path = Path(path)
        self.session = ort_session(self.path, threads)
        self.input_names = tuple(i.name for i in self.session.get_inputs())
        outs = tuple(o.name for o in self.session.get_outputs())
        aux = tuple(a for a in aux_heads.names() if a in outs)
        if not set(info.heads) <= set(outs):  # (sanet+ also regresses: its cues' outputs)
            raise ValueError(
                f"{self.path}: outputs {outs} lack some of the model's heads {info.heads}"
            )
        self.heads = (*info.heads, *aux)
        self.regressions = tuple(r for r in POSE_OUTPUTS if r in outs)

    def __call__(self, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        _check_names(inputs, self.input_names, str(self.path))
        feeds = {n: np.ascontiguousarray(inputs[n], dtype=np.float32) for n in self.input_names}
        outs = self.session.run([*self.heads, *self.regressions], feeds)
        got = dict(zip([*self.heads, *self.regressions], outs, strict=True))
        return {k: softmax(v) if k in self.heads else v for k, v in got.items()}


class EagerEngine:
    """The checkpoint's ``SANet`` in eager PyTorch (loads torch)."""

    def __init__(self, info: ModelInfo, threads: int = 1):
        import torch

        from sanet.model.io import load_checkpoint

        if threads > 0:
            torch.set_num_threads(threads)
        self.model = load_checkpoint(info.path)[0].eval()
        self.heads = (*self.model.heads, *self.model.aux_heads)
        self.regressions: tuple[str, ...] = ()  # set by the first call (sanet+ only)
        self.input_names = tuple(self.model.input_names)

    def __call__(self, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        import torch

        _check_names(inputs, self.input_names, "SANet")
        with torch.inference_mode():
            out = self.model(**{n: torch.from_numpy(inputs[n]) for n in self.input_names})
        self.regressions = tuple(r for r in POSE_OUTPUTS if r in out)
        probs = {h: torch.softmax(out[h], 1).numpy() for h in self.heads}
        return {**probs, **{r: out[r].float().numpy() for r in self.regressions}}


def make_engine(info: ModelInfo, backend: str = "onnx", threads: int = 1, log=print) -> SANetEngine:
    """The SA-Net engine for ``backend`` (``"onnx"`` exports on first use)."""
    if backend == "eager":
        return EagerEngine(info, threads)
    if backend != "onnx":
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    from sanet.runtime.onnx_cache import sanet_onnx

    return OnnxEngine(sanet_onnx(info.path, log=log), info, threads)


def make_detector(spec: str, backend: str = "onnx", threads: int = 1, log=print) -> Detector:
    """A detector for the runtime: ``"mog2"`` or a trained detector folder.

    A trained detector runs its cached ONNX export under ``backend="onnx"`` and the
    torchvision network otherwise. A SA-Net folder given as the detector is refused.
    """
    parsed = DetectorSpec.parse(spec)
    if parsed.kind == "mog2":
        from sanet.detection.mog2 import BackgroundSubtractionDetector

        return BackgroundSubtractionDetector()
    if parsed.kind != "checkpoint":
        raise ValueError(
            f"detector {spec!r}: the runtime runs 'mog2' or a trained detector's folder "
            "('gt' and 'mog2+FOLDER' make boxes for training and evaluation)"
        )
    path = parsed.path
    if not is_detector_checkpoint(path):
        raise ValueError(
            f"{path}: not a detector checkpoint (a SA-Net model?); expected a folder written by "
            "sanet detector train, or 'mog2'"
        )
    if backend == "eager":
        from sanet.detection.models import load_detector

        return load_detector(path)
    from sanet.detection.export import OnnxDetector
    from sanet.detection.models import read_detector_config
    from sanet.runtime.onnx_cache import detector_onnx

    return OnnxDetector(detector_onnx(path, log=log), read_detector_config(path)[0], threads)


def detector_frame_size(detector: Detector) -> tuple[int, int] | None:
    """(H, W) a trained detector expects (its training size), ``None`` for any size."""
    cfg = getattr(detector, "config", None)
    size = getattr(cfg, "image_size", None)
    return tuple(size) if size is not None and hasattr(cfg, "arch") else None
