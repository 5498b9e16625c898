"""``sanet detector train|evaluate``: train an expert detector, or measure one on a data set."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sanet.cli.common import int_at_least, number_in, out_dir, positive_number


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="detector_command", metavar="ACTION", required=True)
    t = sub.add_parser("train", help="train a detector from scratch on a data set's label boxes")
    t.add_argument("data", help="data set directory (as written by sanet generate)")
    t.add_argument("--out", type=out_dir, required=True, help="checkpoint folder to write")
    t.add_argument("--model", choices=["ssdlite", "fcos"], default="ssdlite")
    t.add_argument("--in-chans", type=int, choices=[3, 4], default=3, help="3: RGB, 4: RGB-D")
    t.add_argument("--epochs", type=int_at_least(1), default=12)
    t.add_argument("--max-images", type=int_at_least(1), default=160, help="training frames in all")
    t.add_argument("--batch-size", type=int_at_least(1), default=8)
    t.add_argument("--lr", type=positive_number, default=2e-3)
    t.add_argument(
        "--val-fraction",
        type=number_in(0.0, 1.0, hi_open=True),
        default=0.25,
        help="episodes held out",
    )
    t.add_argument("--seed", type=int_at_least(0), default=0)
    t.add_argument(
        "--threads",
        type=int_at_least(0),
        default=0,
        help="torch threads (0: torch default; 1 is much faster on a busy CPU)",
    )
    t.add_argument("--onnx", action="store_true", help="also export OUT/model.onnx")
    e = sub.add_parser("evaluate", help="AP50, mean IoU and ms/frame of a detector")
    e.add_argument("data", help="data set directory")
    e.add_argument("--detector", required=True, help="a checkpoint folder, 'mog2' or 'gt'")
    e.add_argument(
        "--episodes",
        choices=["auto", "all", "heldout"],
        default="auto",
        help="auto: the checkpoint's held-out episodes if it was trained on DATA, else all",
    )
    e.add_argument("--onnx", action="store_true", help="run the checkpoint's model.onnx")
    e.add_argument("--min-visible", type=number_in(0.0, 1.0), default=0.25)
    e.add_argument("--threads", type=int_at_least(0), default=0)
    e.add_argument("--json", action="store_true", help="print the metrics as JSON")


def run(a: argparse.Namespace) -> int:
    import torch

    if a.threads:
        torch.set_num_threads(a.threads)
    return _train(a) if a.detector_command == "train" else _evaluate(a)


def _train(a: argparse.Namespace) -> int:
    from sanet.detection.fit import DetectorTrainConfig, train_detector
    from sanet.detection.models import TrainedDetectorConfig

    det_cfg = TrainedDetectorConfig(arch=a.model, in_chans=a.in_chans)
    cfg = DetectorTrainConfig(
        epochs=a.epochs,
        batch_size=a.batch_size,
        lr=a.lr,
        max_images=a.max_images,
        val_fraction=a.val_fraction,
        seed=a.seed,
    )
    detector, metrics = train_detector(a.data, det_cfg, cfg, a.out)
    if a.onnx:
        from sanet.detection.export import export_onnx

        print(f"exported {export_onnx(detector, a.out)}")
    print(_format(metrics))
    print(f"detector: {a.out}")
    return 0


def _evaluate(a: argparse.Namespace) -> int:
    from sanet.data.format import RecordingSet
    from sanet.detection.base import GroundTruthDetector
    from sanet.detection.metrics import evaluate_detector
    from sanet.detection.source import make_detector

    episodes = RecordingSet(a.data).episodes()
    score_threshold = 0.0
    if a.detector == "gt":
        detector = lambda ep: GroundTruthDetector.for_episode(ep)  # noqa: E731
    else:
        detector, _ = make_detector(a.detector, onnx=a.onnx, threads=a.threads or None)
        if a.detector != "mog2":  # rank all detections for AP; report the operating point
            score_threshold = detector.config.score_threshold
            detector.min_score = 0.05
            episodes = _pick(episodes, a)
    metrics = evaluate_detector(detector, episodes, score_threshold, a.min_visible)
    metrics["episodes"] = len(episodes)
    print(json.dumps(metrics, indent=2) if a.json else _format(metrics))
    return 0


def _pick(episodes: list, a: argparse.Namespace) -> list:
    """The episodes to evaluate a trained detector on (see ``--episodes``)."""
    from sanet.detection.models import read_detector_config

    extra = read_detector_config(a.detector)[1]
    heldout = set(extra.get("heldout_episodes", []))
    same = Path(extra.get("data", "")).resolve() == Path(a.data).resolve()
    if a.episodes == "heldout" or (a.episodes == "auto" and same):
        if not same:
            print(f"note: {a.detector} was trained on {extra.get('data')}, not {a.data}")
        picked = [ep for ep in episodes if ep.name in heldout]
        if not picked:
            raise ValueError(f"none of the detector's held-out episodes are in {a.data}")
        return picked
    return episodes


def _format(m: dict) -> str:
    keys = [k for k in ("ap50", "mean_iou", "precision", "recall", "ms_per_frame") if k in m]
    rest = [k for k in ("train_seconds", "frames", "episodes") if k in m]
    return "  ".join(
        f"{k} {m[k]:.3f}" if isinstance(m[k], float) else f"{k} {m[k]}" for k in keys + rest
    )
