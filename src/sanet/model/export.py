"""ONNX export of SANet and a small ONNX Runtime runner with the same interface.

The exported graph takes the model's inputs by name (``model.input_names``: ``frame``
and ``crops`` for the paper's network, plus the calibrated inputs for ``sanet+``) with
a dynamic batch axis and has one output per head, named like the head (and
``position`` for ``sanet+``), so ``OnnxSANet(path)(**inputs)`` returns the same dict
as the model's ``forward``. The ConvLSTM loop over the fixed T = 3 is
unrolled at export. The dynamo exporter needs onnxscript; without it the legacy
TorchScript-based exporter is used, which handles this network just as well.
"""

from __future__ import annotations

import importlib.util
import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from sanet.model.sanet import SANet


def export_onnx(
    model: SANet,
    path: str | os.PathLike,
    example_inputs: tuple[Tensor, ...] | dict[str, Tensor],
    opset: int = 17,
    dynamo: bool | None = None,
) -> Path:
    """Export ``model`` (in eval mode) to a single ``.onnx`` file at ``path``.

    Args:
        example_inputs: the inputs by name (or in ``model.input_names`` order), any batch
            size; the batch axis is dynamic.
        dynamo: force the exporter; ``None`` picks dynamo when onnxscript is installed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if dynamo is None:
        dynamo = importlib.util.find_spec("onnxscript") is not None
    names = list(model.input_names)
    if isinstance(example_inputs, dict):
        example_inputs = tuple(example_inputs[n] for n in names)
    kwargs = {"external_data": False} if dynamo else {}
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            outputs = list(model(*example_inputs))  # the output names, in forward's order
        heads = outputs  # the task's heads, the auxiliary heads, the cues' regressions
        dynamic_axes = {name: {0: "batch"} for name in (*names, *heads)}
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore", category=DeprecationWarning)  # legacy exporter notice
            torch.onnx.export(
                model,
                tuple(example_inputs),
                str(path),
                input_names=names,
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
        self.input_names = tuple(i.name for i in self.session.get_inputs())

    def __call__(
        self, *args: Tensor | np.ndarray, **inputs: Tensor | np.ndarray
    ) -> dict[str, Tensor]:
        """Inputs by name (``frame=..., crops=...``) or in ``input_names`` order."""
        inputs = {**dict(zip(self.input_names, args, strict=False)), **inputs}
        missing = set(self.input_names) - set(inputs)
        if missing:
            raise ValueError(f"ONNX model needs inputs {sorted(missing)}")
        feeds = {n: _numpy(inputs[n]) for n in self.input_names}
        outs = self.session.run(list(self.heads), feeds)
        return {h: torch.from_numpy(o) for h, o in zip(self.heads, outs, strict=True)}


def _numpy(x: Tensor | np.ndarray) -> np.ndarray:
    if isinstance(x, Tensor):
        x = x.detach().cpu().numpy()
    return np.ascontiguousarray(x, dtype=np.float32)
