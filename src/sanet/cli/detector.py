"""``sanet detector train|evaluate``: train an expert detector, or measure one on a data set."""

from __future__ import annotations

import argparse
import json

from sanet.cli.common import int_at_least, number_in, out_dir, positive_number


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="detector_command", metavar="ACTION", required=True)
    t = sub.add_parser("train", help="train a detector from scratch on a data set's label boxes")
    t.add_argument(
        "data",
        nargs="+",
        help="data set directories (as written by sanet generate), trained on together",
    )
    t.add_argument("--out", type=out_dir, required=True, help="checkpoint folder to write")
    t.add_argument("--model", choices=["centernet", "ssdlite", "fcos"], default="centernet")
    t.add_argument("--in-chans", type=int, choices=[3, 4], default=3, help="3: RGB, 4: RGB-D")
    t.add_argument("--out-stride", type=int, choices=[4, 8], default=4, help="CenterNet's stride")
    t.add_argument(
        "--precision",
        choices=["auto", "bf16", "fp32"],
        default="auto",
        help="auto: bf16 autocast where the CPU has native bf16",
    )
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
    e = sub.add_parser(
        "evaluate",
        help="AP50 (overall, per robot size), recall, false positives on people, ms/frame",
    )
    e.add_argument("data", help="test data set directory")
    e.add_argument(
        "--detector",
        nargs="+",
        required=True,
        help="checkpoint folders, mog2, mog2+DIR (MOG2 checked by a checkpoint) or gt; a row each",
    )
    e.add_argument(
        "--distractors",
        nargs="*",
        default=[],
        metavar="DATA",
        help="data sets of the human/boxes scenarios: false positives per frame on them",
    )
    e.add_argument(
        "--episodes", choices=["auto", "all", "heldout"], default="auto",
        help="auto: the checkpoint's held-out episodes if it was trained on DATA, else all",
    )  # fmt: skip
    e.add_argument("--min-visible", type=number_in(0.0, 1.0), default=0.25)
    e.add_argument("--threads", type=int_at_least(1), default=2, help="torch and ORT threads")
    e.add_argument("--timing-frames", type=int_at_least(1), default=60)
    e.add_argument("--json", action="store_true", help="print the rows as JSON")


def run(a: argparse.Namespace) -> int:
    import torch

    torch.set_num_threads(a.threads or torch.get_num_threads())
    return _train(a) if a.detector_command == "train" else _evaluate(a)


def _train(a: argparse.Namespace) -> int:
    from sanet.detection.train import DetectorTrainConfig, train_detector
    from sanet.detection.trained import TrainedDetectorConfig

    det_cfg = TrainedDetectorConfig(arch=a.model, in_chans=a.in_chans, out_stride=a.out_stride)
    cfg = DetectorTrainConfig(
        epochs=a.epochs, batch_size=a.batch_size, lr=a.lr, max_images=a.max_images,
        val_fraction=a.val_fraction, seed=a.seed, precision=a.precision,
    )  # fmt: skip
    detector, metrics = train_detector(a.data, det_cfg, cfg, a.out)
    if a.onnx:
        from sanet.detection.export import export_onnx

        print(f"exported {export_onnx(detector, a.out)}")
    print(_format(metrics))
    print(f"detector: {a.out}")
    return 0


def _evaluate(a: argparse.Namespace) -> int:
    from sanet.detection.report import detector_row, format_table

    rows = [
        detector_row(
            spec, a.data, a.distractors, a.threads, a.min_visible, a.episodes, a.timing_frames
        )
        for spec in a.detector
    ]
    print(json.dumps(rows, indent=2) if a.json else format_table(rows))
    return 0


def _format(m: dict) -> str:
    keys = [k for k in ("ap50", "mean_iou", "precision", "recall", "ms_per_frame") if k in m]
    rest = [k for k in ("train_seconds", "frames", "episodes") if k in m]
    return "  ".join(
        f"{k} {m[k]:.3f}" if isinstance(m[k], float) else f"{k} {m[k]}" for k in keys + rest
    )
