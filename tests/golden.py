"""The recipe of the golden artifacts in ``tests/artifacts/``, shared by the script that writes
them (``scripts/make_test_artifacts.py``) and the test that reads them (``tests/test_golden.py``).

The artifacts are files an earlier version of sanet wrote: a tiny SA-Net checkpoint (the
paper's architecture), a tiny detector checkpoint, a one-episode data set (its
``labels.csv``, ``meta.json`` and frames) and ``expected.json`` with what the code computed
from them when they were written (logits, detector head outputs, the data fingerprint, sample
cache keys, the parsed labels). The test reads the committed files with today's code and
compares, so a change of a file format, of a checkpoint's architecture or of the cache key is
a failing test until the artifacts are regenerated, a visible step in the diff.

Everything here is fixed: weights come from seeded initialisation, inputs from a sine
(no random generator, so the same on every machine and library version), poses from
formulas.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sanet.data.dataset import cache_key
from sanet.data.fingerprint import data_fingerprint
from sanet.data.format import (
    DATASET_FORMAT_VERSION,
    LABEL_COLUMNS,
    CameraInfo,
    EpisodeWriter,
    atomic_write_json,
    depth_to_mm,
    open_for_writing,
    read_labels,
)
from sanet.data.samples import SampleConfig
from sanet.detection import models
from sanet.detection.crop import CropConfig
from sanet.detection.models import TrainedDetectorConfig, build_model, load_detector, save_detector
from sanet.labeling import label_track
from sanet.model import io
from sanet.model.config import ModelConfig
from sanet.model.io import load_checkpoint, save_checkpoint
from sanet.model.sanet import SANet
from sanet.tasks import PATROL

ARTIFACTS = Path(__file__).resolve().parent / "artifacts"
SANET_DIR = ARTIFACTS / "sanet_tiny"
DETECTOR_DIR = ARTIFACTS / "detector_tiny"
DATASET_DIR = ARTIFACTS / "dataset"
EXPECTED = ARTIFACTS / "expected.json"
GENERATED = ("sanet_tiny", "detector_tiny", "dataset", "expected.json")  # what the script writes
EPISODE = "episodes/ep_00000"

SEED = 0
# SA-Net, the paper's architecture at the smallest sizes its pooling pyramid allows (37 KB).
SANET_CONFIG = ModelConfig(
    frame_size=(40, 56), crop_size=(30, 45), filters=4, fc_dim=16, dropout=0.1
)
# The smallest detector the trainer builds: FCOS over a 0.1-wide MobileNetV3 (390 KB; the
# smallest SSDlite is 1.8 MB, its extra layers have a fixed width).
DETECTOR_CONFIG = TrainedDetectorConfig(
    arch="fcos", width_mult=0.1, fpn_channels=32, image_size=(64, 96)
)
# The sample settings whose cache keys are pinned, with a fixed fingerprint and the data set's.
SAMPLE_CONFIG = SampleConfig(frame_size=(12, 16), crop=CropConfig(out_size=(8, 12)))
FINGERPRINT = "0123456789abcdef"
BOX_SOURCE = "gt"

H, W, FRAMES, FPS = 12, 16, 4, 3.0


def fixed_tensor(shape: tuple[int, ...], phase: float = 0.0) -> torch.Tensor:
    """Values in [0, 1] from a sine of the element index: no random generator involved."""
    n = math.prod(shape)
    x = 0.5 + 0.5 * np.sin(np.arange(n, dtype=np.float64) * 0.731 + phase)
    return torch.from_numpy(x.astype(np.float32).reshape(shape))


def sanet_inputs(cfg: ModelConfig, batch: int = 2) -> dict[str, torch.Tensor]:
    """The fixed input of the SA-Net golden, by input name, with a band of no depth reading."""
    frame = fixed_tensor((batch, cfg.in_chans, *cfg.frame_size))
    crops = fixed_tensor((batch, cfg.seq_len, cfg.in_chans, *cfg.crop_size), phase=1.0)
    frame[:, 3, :4] = 0.0
    crops[:, :, 3, :, :3] = 0.0
    return {"frame": frame, "crops": crops}


@torch.no_grad()
def sanet_logits(model: torch.nn.Module) -> dict[str, list]:
    """The model's logits on :func:`sanet_inputs`, per head (eval mode)."""
    model.eval()
    inputs = sanet_inputs(model.config)
    return {h: v.tolist() for h, v in model(**{k: inputs[k] for k in model.input_names}).items()}


@torch.no_grad()
def detector_head_outputs(model: torch.nn.Module, cfg: TrainedDetectorConfig) -> dict[str, list]:
    """The detection network's raw head outputs on a fixed image (eval mode).

    Raw outputs, not detections: an untrained network's scores are near-ties, and the order
    that non-maximum suppression picks among ties is not a format property.
    """
    model.eval()
    x = fixed_tensor((1, cfg.in_chans, *cfg.image_size)) * 2.0 - 1.0
    features = model.backbone(x)
    out = model.head(list(features.values()))
    return {k: v.tolist() for k, v in sorted(out.items())}


def dataset_rows() -> tuple[list[dict[str, Any]], CameraInfo]:
    """Label rows and camera of the golden episode: expert 0 drives east along the main
    corridor, expert 1 turns on the spot; both are drawn as boxes in a 16 x 12 image."""
    times = np.arange(FRAMES) / FPS
    poses = [
        np.column_stack([1.1 + 0.3 * times, 1.2 + 0 * times, 0 * times, 0 * times]),
        np.column_stack([3.3 + 0 * times, 1.8 + 0 * times, 0 * times, 0.6 * times]),
    ]
    rows = []
    for k, p in enumerate(poses):
        lab = label_track(PATROL, times, p, (0, 2))
        for t in range(FRAMES):
            x1, y1 = 2 + 2 * t if k == 0 else 10, 3 + 4 * k
            row = dict.fromkeys(LABEL_COLUMNS, -1)  # Z and dZ stay undefined on a 2D task
            row.update(frame=t, time=times[t], expert=k, x=p[t, 0], y=p[t, 1], z=0.0)
            row.update(yaw=p[t, 3], x1=x1, y1=y1, x2=x1 + 4, y2=y1 + 3, visible=1.0)
            row.update({h: int(v[t]) for h, v in lab.items()})
            rows.append(row)
    rows.sort(key=lambda r: (r["frame"], r["expert"]))
    T = [[0.0, 0.0, 1.0, 0.2], [-1.0, 0.0, 0.0, 1.5], [0.0, -1.0, 0.0, 0.8], [0.0, 0.0, 0.0, 1.0]]
    cam = CameraInfo(W, H, 14.0, 14.0, (W - 1) / 2, (H - 1) / 2, T, [0, 2], vantage="west_end")
    return rows, cam


def write_dataset(root: Path) -> Path:
    """The one-episode golden data set, written with the library's own writers."""
    open_for_writing(root, {"task": PATROL.to_dict(), "generator": {"golden": True}}, False)
    rows, cam = dataset_rows()
    w = EpisodeWriter(root, 0)
    bg_rgb = np.full((H, W, 3), 90, np.uint8)
    bg_depth = np.full((H, W), 4000, np.uint16)
    w.write_background(bg_rgb, bg_depth)
    for t in range(FRAMES):
        rgb, depth, mask = bg_rgb.copy(), bg_depth.copy(), np.zeros((H, W), np.uint8)
        for r in (r for r in rows if r["frame"] == t):
            sl = np.s_[r["y1"] : r["y2"], r["x1"] : r["x2"]]
            rgb[sl] = (200, 60 + 100 * r["expert"], 20)
            depth[sl] = depth_to_mm(np.array(1.0 + r["x"] / 4))[()]
            mask[sl] = r["expert"] + 1
        w.write_frame(t, rgb, depth, mask)
    w.finish(cam, rows, {"frames": FRAMES, "scenario": "typical", "seed": SEED})
    return root


def expected_values(root: Path) -> dict[str, Any]:
    """What today's code computes from the artifacts in ``root`` (``expected.json``'s content)."""
    model, *_ = load_checkpoint(root / "sanet_tiny")
    detector = load_detector(root / "detector_tiny")
    fingerprint = data_fingerprint(root / "dataset")
    labels = read_labels(root / "dataset" / EPISODE / "labels.csv")
    return {
        "dataset_format_version": DATASET_FORMAT_VERSION,
        "checkpoint_format_version": io.FORMAT_VERSION,
        "detector_format_version": models.FORMAT_VERSION,
        "sanet_logits": sanet_logits(model),
        "detector_head": detector_head_outputs(detector.model, detector.config),
        "data_fingerprint": fingerprint,
        "cache_key": cache_key(SAMPLE_CONFIG, BOX_SOURCE, FINGERPRINT),
        "dataset_cache_key": cache_key(SAMPLE_CONFIG, BOX_SOURCE, fingerprint),
        "labels": {c: v.tolist() for c, v in labels.items()},
    }


def write_artifacts(root: Path) -> Path:
    """Write every generated artifact into the empty or new folder ``root``."""
    torch.manual_seed(SEED)
    extra = {"seed": SEED, "made_by": "scripts/make_test_artifacts.py"}
    save_checkpoint(root / "sanet_tiny", SANet(PATROL, SANET_CONFIG), extra=extra)
    torch.manual_seed(SEED)
    save_detector(root / "detector_tiny", build_model(DETECTOR_CONFIG), DETECTOR_CONFIG, extra)
    write_dataset(root / "dataset")
    atomic_write_json(root / "expected.json", expected_values(root))
    return root
