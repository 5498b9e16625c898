"""ONNX export of a trained detector and an ONNX Runtime detector with the same interface.

The whole torchvision detector (normalise, resize, network, box decoding, NMS) is
exported with the TorchScript-based exporter (``dynamo=False``); it writes a single
``.onnx`` file. The export is traced at the detector's ``image_size`` (the box
rescaling to the input size is baked in), so :class:`OnnxDetector` checks that
frames have that size. Export verifies ONNX Runtime against eager PyTorch on a
second input and refuses a model whose outputs differ.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from sanet.data.format import atomic_file
from sanet.detection.base import Detection, Frame
from sanet.detection.models import (
    TrainedDetector,
    TrainedDetectorConfig,
    frame_array,
    read_detector_config,
    to_detections,
)

ONNX_NAME = "model.onnx"


def _flat(model):
    """``(1, C, H, W)`` tensor in, ``(boxes, scores)`` out: an exportable signature.

    Built on demand: :class:`OnnxDetector` runs without torch.
    """
    import torch

    class _Flat(torch.nn.Module):
        def __init__(self, model: torch.nn.Module):
            super().__init__()
            self.model = model

        def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            out = self.model([image[0]])[0]
            return out["boxes"], out["scores"]

    return _Flat(model)


def export_onnx(
    detector: TrainedDetector, path: str | os.PathLike, check: bool = True, seed: int = 0
) -> Path:
    """Write ``detector`` as ONNX to ``path`` (a file, or a checkpoint folder -> ``model.onnx``).

    With ``check``, runs ONNX Runtime and eager PyTorch on a fresh random frame and
    raises ``ValueError`` unless their detections agree (:func:`compare_outputs`: scores
    within 1e-4, boxes within 0.01 px). Raises ``RuntimeError`` if the exporter fails.
    """
    import torch

    path = Path(path)
    if path.is_dir() or path.suffix != ".onnx":
        path = path / ONNX_NAME
    cfg = detector.config
    h, w = cfg.image_size
    flat = _flat(detector.model).eval()
    g = torch.Generator().manual_seed(seed)
    example = torch.rand(1, cfg.in_chans, h, w, generator=g)
    try:
        with atomic_file(path, ".onnx") as tmp, warnings.catch_warnings():
            # the tracer warns about values that are constant here (the fixed input size)
            warnings.simplefilter("ignore")
            torch.onnx.export(
                flat,
                (example,),
                str(tmp),
                dynamo=False,
                opset_version=17,
                input_names=["image"],
                output_names=["boxes", "scores"],
            )
    except Exception as e:  # the exporter raises many types; report them as one
        raise RuntimeError(f"ONNX export of the {cfg.arch} detector failed: {e}") from e
    if check:
        x = torch.rand(1, cfg.in_chans, h, w, generator=g)
        with torch.no_grad():
            eb, es = flat(x)
        ob, os_ = _session(path).run(None, {"image": x.numpy()})
        if compare_outputs((eb.numpy(), es.numpy()), (ob, os_), cfg.max_detections)[1]:
            raise ValueError(f"{path}: ONNX Runtime outputs differ from PyTorch's")
    return path


def compare_outputs(
    eager: tuple[np.ndarray, np.ndarray],
    ort: tuple[np.ndarray, np.ndarray],
    max_detections: int,
    min_score: float = 0.05,
    score_tol: float = 1e-4,
    box_tol: float = 1e-2,
) -> tuple[int, int]:
    """(compared, unmatched): how many detections scoring ``min_score`` or more in either of
    the ``(boxes, scores)`` outputs were compared, and how many of them had no twin in the
    other output (score within ``score_tol``, box corners within ``box_tol`` px).

    Compared as sets, not rank by rank: an untrained network scores many boxes almost
    alike and the runtimes may order such near-ties differently; for the same reason, when
    an output holds ``max_detections`` boxes (cut off), only those scoring clearly above
    the cut are compared.
    """
    eb, ob = eager[0].reshape(-1, 4), ort[0].reshape(-1, 4)
    es, os_ = eager[1].reshape(-1), ort[1].reshape(-1)
    floor = min_score
    for sc in (es, os_):
        if len(sc) >= max_detections:
            floor = max(floor, float(sc.min()) + 10 * score_tol)
    compared = unmatched = 0
    for b1, s1, b2, s2 in ((eb, es, ob, os_), (ob, os_, eb, es)):
        for box, score in zip(b1[s1 >= floor], s1[s1 >= floor], strict=True):
            near = (np.abs(s2 - score) <= score_tol) & (np.abs(b2 - box).max(axis=1) <= box_tol)
            compared += 1
            unmatched += int(not near.any())
    return compared, unmatched


def _session(path: Path, threads: int | None = None):
    import onnxruntime as ort

    so = ort.SessionOptions()
    if threads:
        so.intra_op_num_threads = threads
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


class OnnxDetector:
    """A detector exported by :func:`export_onnx`, run by ONNX Runtime on the CPU."""

    def __init__(
        self, path: str | os.PathLike, config: TrainedDetectorConfig, threads: int | None = None
    ):
        self.path = Path(path)
        self.config = config
        self.session = _session(self.path, threads)
        self.min_score = config.score_threshold

    @classmethod
    def from_checkpoint(
        cls, path_dir: str | os.PathLike, threads: int | None = None
    ) -> OnnxDetector:
        """The ``model.onnx`` of a checkpoint folder, with the folder's config."""
        path_dir = Path(path_dir)
        onnx_file = path_dir / ONNX_NAME
        if not onnx_file.is_file():
            raise FileNotFoundError(f"no exported detector at {onnx_file} (run export first)")
        return cls(onnx_file, read_detector_config(path_dir)[0], threads)

    def reset(self, background: Frame | None = None) -> None:
        """Stateless: nothing to reset."""

    def detect(self, rgb: np.ndarray, depth: np.ndarray) -> list[Detection]:
        if tuple(rgb.shape[:2]) != tuple(self.config.image_size):
            raise ValueError(
                f"the ONNX detector was exported for {self.config.image_size} frames, "
                f"got {rgb.shape[:2]}"
            )
        x = frame_array(rgb, depth, self.config)[None]
        boxes, scores = self.session.run(None, {"image": x})
        return to_detections(boxes, scores, self.min_score, rgb.shape[:2])
