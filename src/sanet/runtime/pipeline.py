"""The recognition pipeline on raw RGB-D frames: detect -> track -> crop/mask -> SA-Net -> labels.

One :class:`Pipeline` serves recordings on disk (:func:`predict_folder`) and live
streams alike: feed it frames with :meth:`Pipeline.step`, get one :class:`Prediction`
per tracked expert. A frame where no expert is found (or the first ``T - 1`` frames,
before a sequence exists) yields an empty list: "not found", never a made-up state.

A folder of frames is ``rgb/*.png`` (8-bit colour) and ``depth/*.png`` (16-bit mm,
0 = invalid), paired by sorted file name, with an optional ``background/rgb.png`` and
``background/depth.png`` of the empty scene (else the temporal median of the first
frames stands in for it).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from sanet.data.format import DataFormatError, read_png
from sanet.data.samples import to_tensors
from sanet.detection.crop import median_background
from sanet.detection.source import ExpertStream, make_detector
from sanet.model.io import load_checkpoint
from sanet.model.sanet import SANet
from sanet.training.api import run_config_of


@dataclass
class Prediction:
    """SA-Net's recognition of one tracked expert in one frame."""

    track_id: int | None
    box: tuple[int, int, int, int]
    detection_score: float
    labels: dict[str, int]  # head -> class index
    probs: dict[str, np.ndarray]  # head -> class probabilities


class Pipeline:
    """Frames in, per-expert state-action predictions out (see module docstring)."""

    def __init__(self, model_dir: str | os.PathLike, detector: str = "mog2", background=None):
        self.model, self.task, _, _ = load_checkpoint(model_dir)
        self.model: SANet = self.model.eval()
        self.sample_cfg = run_config_of(model_dir).sample
        det, self.detector_name = make_detector(detector)
        self.stream = ExpertStream(det, self.sample_cfg, background)

    def reset(self, background=None) -> None:
        self.stream.reset(background)

    @torch.no_grad()
    def step(self, rgb: np.ndarray, depth_mm: np.ndarray) -> list[Prediction]:
        result = self.stream.step(rgb, depth_mm)
        if not result.found:
            return []
        samples = [inp.sample for inp in result.inputs]
        batch = {k: np.stack([s[k] for s in samples]) for k in samples[0]}
        logits = self.model(**to_tensors(batch, self.sample_cfg.max_depth))
        probs = {h: torch.softmax(v, 1).numpy() for h, v in logits.items()}
        return [
            Prediction(
                inp.track_id,
                tuple(int(v) for v in inp.box),
                float(inp.score),
                {h: int(p[i].argmax()) for h, p in probs.items()},
                {h: p[i] for h, p in probs.items()},
            )  # fmt: skip
            for i, inp in enumerate(result.inputs)
        ]


def frame_pairs(folder: str | os.PathLike) -> list[tuple[Path, Path]]:
    """(rgb, depth) PNG paths of a frame folder, paired by sorted name."""
    folder = Path(folder)
    rgb = sorted((folder / "rgb").glob("*.png"))
    depth = sorted((folder / "depth").glob("*.png"))
    if not rgb:
        raise DataFormatError(f"{folder}/rgb: no PNG frames (expected rgb/*.png and depth/*.png)")
    if [p.stem for p in rgb] != [p.stem for p in depth]:
        raise DataFormatError(
            f"{folder}: rgb/ and depth/ must hold the same file names ({len(rgb)} vs {len(depth)})"
        )
    return list(zip(rgb, depth, strict=True))


def folder_background(folder: str | os.PathLike, pairs: list[tuple[Path, Path]], n: int = 30):
    """The folder's stored background, else the temporal median of its first ``n`` frames."""
    bg = Path(folder) / "background"
    if (bg / "rgb.png").exists():
        return read_png(bg / "rgb.png", "rgb"), read_png(bg / "depth.png", "depth")
    step = max(1, len(pairs) // n)
    return median_background(
        [(read_png(r, "rgb"), read_png(d, "depth")) for r, d in pairs[::step][:n]]
    )


def predict_folder(
    model_dir: str | os.PathLike,
    folder: str | os.PathLike,
    detector: str = "mog2",
    every: int = 1,
) -> list[dict]:
    """Predictions for every frame of a folder: one row per (frame, tracked expert), and one
    ``found: False`` row for a frame where no expert was recognised.

    ``every``: use every n-th frame only (``frame`` keeps its index in the folder). SA-Net's
    t-2, t-1, t are consecutive frames *at the rate it was trained on* (3 Hz for the
    simulated sets), so a 30 Hz recording is read with ``every=10``.
    """
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    pairs = frame_pairs(folder)
    pipe = Pipeline(model_dir, detector, folder_background(folder, pairs))
    names = {"theta": pipe.task.orientations, "action": pipe.task.actions}
    rows = []
    for i, (r, d) in list(enumerate(pairs))[::every]:
        preds = pipe.step(read_png(r, "rgb"), read_png(d, "depth"))
        if not preds:
            rows.append({"frame": i, "file": r.name, "found": False})
        for p in preds:
            row = {
                "frame": i,
                "file": r.name,
                "found": True,
                "track_id": p.track_id,
                "box": list(p.box),
            }
            for h, c in p.labels.items():
                row[h] = names[h][c] if h in names else c
                row[f"p_{h}"] = round(float(p.probs[h][c]), 6)
            rows.append(row)
    return rows
