"""ONNX export of SANet and a small ONNX Runtime runner with the same interface.

The exported graph takes ``frame`` and ``crops`` with a dynamic batch axis and has one
output per head, named like the head, so ``OnnxSANet(path)(frame, crops)`` returns the
same dict of logits as ``SANet.forward``. The ConvLSTM loop over the fixed T = 3 is
unrolled at export. The dynamo exporter needs onnxscript; without it the legacy
TorchScript-based exporter is used, which handles this network just as well.
"""

from __future__ import annotations

import importlib.util
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from sanet.model.sanet import SANet

INPUT_NAMES = ("frame", "crops")


def export_onnx(
    model: SANet,
    path: str | os.PathLike,
    example_inputs: tuple[Tensor, ...] | Mapping[str, Tensor],
    opset: int = 17,
    dynamo: bool | None = None,
) -> Path:
    """Export ``model`` (in eval mode) to a single ``.onnx`` file at ``path``.

    The graph's inputs are named like ``model.input_names`` (so ONNX Runtime is fed by
    name, whatever inputs a model variant takes).

    Args:
        example_inputs: the inputs in ``model.input_names`` order, or a dict keyed by them,
            of any batch size; the batch axis is dynamic.
        dynamo: force the exporter; ``None`` picks dynamo when onnxscript is installed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if dynamo is None:
        dynamo = importlib.util.find_spec("onnxscript") is not None
    names = tuple(getattr(model, "input_names", INPUT_NAMES))
    if isinstance(example_inputs, Mapping):
        example_inputs = tuple(example_inputs[n] for n in names)
    heads = list(model.heads)
    dynamic_axes = {name: {0: "batch"} for name in (*names, *heads)}
    kwargs = {"external_data": False} if dynamo else {}
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore", category=DeprecationWarning)  # legacy exporter notice
            torch.onnx.export(
                model,
                tuple(example_inputs),
                str(path),
                input_names=list(names),
                output_names=heads,
                dynamic_axes=dynamic_axes,
                opset_version=opset,
                dynamo=dynamo,
                **kwargs,
            )
    finally:
        model.train(was_training)
    return path


class OnnxSANet:
    """Run an exported SANet with ONNX Runtime; returns ``{head: logits}`` like the model.

    Args:
        path: the ``.onnx`` file written by ``export_onnx``.
        num_threads: intra-op threads (``None``: ONNX Runtime's default).
        providers: execution providers, CPU by default.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        num_threads: int | None = None,
        providers: Sequence[str] = ("CPUExecutionProvider",),
    ) -> None:
        import onnxruntime as ort

        if not Path(path).is_file():
            raise FileNotFoundError(f"ONNX model missing: {path}")
        opts = ort.SessionOptions()
        if num_threads is not None:
            opts.intra_op_num_threads = num_threads
            opts.inter_op_num_threads = 1
        self.session = ort.InferenceSession(str(path), sess_options=opts, providers=list(providers))
        self.heads = tuple(o.name for o in self.session.get_outputs())

    def __call__(self, frame: Tensor | np.ndarray, crops: Tensor | np.ndarray) -> dict[str, Tensor]:
        feeds = {"frame": _numpy(frame), "crops": _numpy(crops)}
        outs = self.session.run(list(self.heads), feeds)
        return {h: torch.from_numpy(o) for h, o in zip(self.heads, outs, strict=True)}


def _numpy(x: Tensor | np.ndarray) -> np.ndarray:
    if isinstance(x, Tensor):
        x = x.detach().cpu().numpy()
    return np.ascontiguousarray(x, dtype=np.float32)
