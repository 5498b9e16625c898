"""ONNX exports of SA-Net and of trained detectors, made on first use and cached beside the checkpoint.

The cached file is named after the checkpoint's digest (weights + config.json, see
:func:`~sanet.runtime.checkpoint.checkpoint_digest`) and the exporter's identity
(:data:`EXPORT_VERSION`, the torch version), so retraining into the same folder, or a
torch upgrade, misses the cache and exports anew; stale exports of the folder are then
removed. Every export is checked against eager PyTorch on an input batch it was not
traced with and refused if the heads' class probabilities differ by more than :data:`MAX_ABS_DIFF`.
A sidecar ``.json`` records the digest, versions and the measured difference.

Exporting needs torch. A process that has not loaded it (the ONNX Runtime path keeps
torch out, for memory) exports in a child process instead, so the live process stays
small. Files are written to a unique temporary name and renamed, so two processes
exporting the same checkpoint at once both end with a whole file. A checkpoint folder
that is not writable caches under ``$SANET_CACHE`` (default ``~/.cache/sanet``) instead.

Run as ``python -m sanet.runtime.onnx_cache MODEL_DIR [--detector]`` to export ahead
of time (e.g. at the end of training).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from importlib.metadata import version
from pathlib import Path

import numpy as np

from sanet.data.format import atomic_file
from sanet.runtime.checkpoint import checkpoint_digest, detector_digest, read_model_info

# bump when the export itself changes (opset, exporter options, the graph code traces)
EXPORT_VERSION = 2  # 2: sanet+ back-projects without the einsum (1.9 -> 0.1 ms in ORT)
OPSET = 17
MAX_ABS_DIFF = 1e-3  # largest class-probability difference ONNX Runtime vs eager at export


def _exporter_tag() -> str:
    return f"e{EXPORT_VERSION}-torch{version('torch')}"


def cache_path(checkpoint: str | os.PathLike, prefix: str, digest: str) -> Path:
    """Where the export of a checkpoint lives: in the folder, else in the user cache."""
    folder = Path(checkpoint)
    name = f"{prefix}-{digest}-{_exporter_tag()}.onnx"
    if os.access(folder, os.W_OK):
        return folder / name
    root = Path(os.environ.get("SANET_CACHE", Path.home() / ".cache" / "sanet"))
    return root / "onnx" / name


def _remove_stale(path: Path, prefix: str, checkpoint: str | os.PathLike) -> None:
    """Delete the folder's exports of earlier weights (not in the shared user cache)."""
    if path.parent != Path(checkpoint):
        return
    for old in path.parent.glob(f"{prefix}-*.onnx*"):
        if old.name not in (path.name, path.name + ".json"):
            old.unlink(missing_ok=True)


# -- SA-Net ------------------------------------------------------------------------------
def example_inputs(
    model_dir: str | os.PathLike, batch: int, seed: int = 0
) -> dict[str, np.ndarray]:
    """Random model inputs of a checkpoint, cut by the data layer like real frames are
    (a calibrated model's from a level camera 1 m up looking along the grid's x axis)."""
    from sanet.data.format import CameraInfo
    from sanet.data.samples import build_sample, to_arrays

    info = read_model_info(model_dir)
    cfg = info.sample
    rng = np.random.default_rng(seed)
    h, w = cfg.frame_size[0] * 2, cfg.frame_size[1] * 2
    pose = [[0, 0, 1, 0], [-1, 0, 0, 1.5], [0, -1, 0, 1.0], [0, 0, 0, 1]]
    camera = CameraInfo(
        width=w,
        height=h,
        fx=0.9 * w,
        fy=0.9 * w,
        cx=(w - 1) / 2,
        cy=(h - 1) / 2,
        T_world_camera=pose,
        observer_cell=[0, 0],
    )
    background = (
        rng.integers(0, 256, (h, w, 3), dtype=np.uint8),
        rng.integers(0, 8000, (h, w), dtype=np.uint16),
    )
    samples = []
    for _ in range(batch):
        frames = [
            (
                rng.integers(0, 256, (h, w, 3), dtype=np.uint8),
                rng.integers(0, 8000, (h, w), dtype=np.uint16),
            )
            for _ in range(cfg.num_frames)
        ]
        x1, y1 = int(rng.integers(0, w // 2)), int(rng.integers(0, h // 2))
        box = (x1, y1, x1 + w // 4, y1 + h // 3)
        samples.append(
            build_sample(frames, box, [[] for _ in frames], background, cfg, camera, info.task)
        )
    batch_sample = {k: np.stack([s[k] for s in samples]) for k in samples[0]}
    return to_arrays(batch_sample, cfg.max_depth)


def export_sanet(model_dir: str | os.PathLike, path: str | os.PathLike) -> dict:
    """Export a SA-Net checkpoint to ``path`` (in this process; loads torch) and check it.

    Returns the sidecar record (digest, versions, max abs difference vs eager).
    """
    import onnxruntime as ort
    import torch

    from sanet.model.export import export_onnx
    from sanet.model.io import load_checkpoint

    path = Path(path)
    model = load_checkpoint(model_dir)[0]
    with atomic_file(path, ".onnx") as tmp:
        traced = {k: torch.from_numpy(v) for k, v in example_inputs(model_dir, 2).items()}
        export_onnx(model, tmp, traced, opset=OPSET)
        check = example_inputs(model_dir, 3, seed=1)
        sess = ort.InferenceSession(str(tmp), providers=["CPUExecutionProvider"])
        got = dict(zip(model.heads, sess.run(list(model.heads), check), strict=True))
        with torch.inference_mode():
            want = model(**{k: torch.from_numpy(v) for k, v in check.items()})
        # on the heads' probabilities, what every result carries: a logit of a class with a
        # probability of 1e-30 (the cell likelihood's far tail) may differ in its log and
        # in nothing else
        diff = max(
            float(np.abs(_softmax(got[h]) - torch.softmax(want[h].float(), 1).numpy()).max())
            for h in model.heads
        )
        if not diff <= MAX_ABS_DIFF:
            raise ValueError(
                f"{model_dir}: ONNX export differs from eager PyTorch by {diff:.3g} "
                f"(more than {MAX_ABS_DIFF}); use the eager backend"
            )
    record = {
        "checkpoint": str(model_dir),
        "digest": checkpoint_digest(model_dir),
        "exporter": _exporter_tag(),
        "opset": OPSET,
        "onnxruntime": ort.__version__,
        "max_abs_diff_vs_eager": diff,
        "exported_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    from sanet.data.format import atomic_write_json

    atomic_write_json(path.with_name(path.name + ".json"), record)
    return record


def sanet_onnx(model_dir: str | os.PathLike, log=print) -> Path:
    """The cached ONNX export of a SA-Net checkpoint; exports it first if missing or stale."""
    info = read_model_info(model_dir)
    path = cache_path(model_dir, "sanet", info.digest)
    if path.is_file():
        return path
    log(f"exporting {model_dir} to ONNX (first use; cached as {path})")
    if "torch" in sys.modules:  # already paid for: export here
        export_sanet(model_dir, path)
    else:
        _export_in_child(["sanet", str(model_dir), str(path)])
    _remove_stale(path, "sanet", model_dir)
    return path


# -- trained detectors ---------------------------------------------------------------------
def export_detector(det_dir: str | os.PathLike, path: str | os.PathLike) -> None:
    """Export a trained detector checkpoint to ``path`` (checked against eager by the exporter)."""
    from sanet.detection.export import export_onnx
    from sanet.detection.models import load_detector

    path = Path(path)
    with atomic_file(path, ".onnx") as tmp:
        export_onnx(load_detector(det_dir), tmp, check=True)


def detector_onnx(det_dir: str | os.PathLike, log=print) -> Path:
    """The cached ONNX export of a trained detector checkpoint; exports it first if needed."""
    path = cache_path(det_dir, "detector", detector_digest(det_dir))
    if path.is_file():
        return path
    log(f"exporting detector {det_dir} to ONNX (first use; cached as {path})")
    if "torch" in sys.modules:
        export_detector(det_dir, path)
    else:
        _export_in_child(["detector", str(det_dir), str(path)])
    _remove_stale(path, "detector", det_dir)
    return path


def _export_in_child(args: list[str]) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "sanet.runtime.onnx_cache", "--to", *args],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
        raise ValueError(
            f"ONNX export of {args[1]} failed: {lines[-1] if lines else proc.returncode}"
        )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="export a checkpoint to the runtime's ONNX cache")
    p.add_argument("checkpoint", nargs="?")
    p.add_argument("--detector", action="store_true", help="the folder is a trained detector")
    p.add_argument("--to", nargs=3, metavar=("KIND", "CHECKPOINT", "PATH"), help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.to:  # the child of _export_in_child
        kind, ckpt, path = a.to
        (export_sanet if kind == "sanet" else export_detector)(ckpt, path)
        return 0
    if not a.checkpoint:
        p.error("give a checkpoint folder")
    fn = detector_onnx if a.detector else sanet_onnx
    print(fn(a.checkpoint))
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except (ValueError, FileNotFoundError, RuntimeError) as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None


def _softmax(logits: np.ndarray) -> np.ndarray:
    z = np.exp(logits - logits.max(1, keepdims=True))
    return z / z.sum(1, keepdims=True)
