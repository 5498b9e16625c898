"""``sanet detector train|student|evaluate``: train an expert detector (on label boxes, or as
the student of a teacher's boxes), or measure detectors on a data set in one table."""

from __future__ import annotations

import argparse
import json

from sanet.cli.common import int_at_least, number_in, out_dir, positive_number


def _training_arguments(t: argparse.ArgumentParser) -> None:
    t.add_argument(
        "data", nargs="+", help="data set directories (as written by sanet generate), used together"
    )
    t.add_argument("--out", type=out_dir, required=True, help="checkpoint folder to write")
    t.add_argument("--model", choices=["centernet", "ssdlite", "fcos"], default="centernet")
    t.add_argument("--in-chans", type=int, choices=[3, 4], default=3, help="3: RGB, 4: RGB-D")
    t.add_argument("--out-stride", type=int, choices=[4, 8], default=4, help="CenterNet's stride")
    t.add_argument(
        "--score-threshold",
        type=number_in(0.0, 1.0),
        default=None,
        help="operating threshold (default 0.3 for centernet, 0.5 for ssdlite and fcos)",
    )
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
    t.add_argument("--seed", type=int_at_least(0), default=0)
    t.add_argument(
        "--threads",
        type=int_at_least(0),
        default=0,
        help="torch threads (0: torch default; 1 is much faster on a busy CPU)",
    )
    t.add_argument("--onnx", action="store_true", help="also export OUT/model.onnx")


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="detector_command", metavar="ACTION", required=True)
    t = sub.add_parser("train", help="train a detector from scratch on data sets' label boxes")
    _training_arguments(t)
    t.add_argument(
        "--val-fraction",
        type=number_in(0.0, 1.0, hi_open=True),
        default=0.25,
        help="episodes held out",
    )
    s = sub.add_parser(
        "student",
        help="label recordings with a teacher (MOG2 + tracking [+ a few true labels]), "
        "train a detector on its boxes",
    )
    _training_arguments(s)
    s.add_argument(
        "--true-labels",
        type=int_at_least(0),
        default=0,
        help="frames labelled by hand (true boxes)",
    )
    s.add_argument(
        "--max-top",
        type=positive_number,
        default=1.0,
        help="metres above the floor a robot's top may reach (people are taller)",
    )
    s.add_argument("--no-height-check", action="store_true", help="keep tall movers too")
    s.add_argument(
        "--teacher",
        choices=["mog2", "verified"],
        default="mog2",
        help="mog2: MOG2 + tracking + height check; verified: MOG2 boxes a detector trained "
        "on the true labels agrees with",
    )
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
        "--episodes",
        choices=["auto", "all", "heldout"],
        default="auto",
        help="auto: the checkpoint's held-out episodes if it was trained on DATA, else all",
    )
    e.add_argument("--min-visible", type=number_in(0.0, 1.0), default=0.25)
    e.add_argument("--threads", type=int_at_least(1), default=2, help="torch and ORT threads")
    e.add_argument("--timing-frames", type=int_at_least(1), default=60)
    e.add_argument("--json", action="store_true", help="print the rows as JSON")


def run(a: argparse.Namespace) -> int:
    import torch

    torch.set_num_threads(a.threads or torch.get_num_threads())
    if a.detector_command == "evaluate":
        return _evaluate(a)
    return _train(a)


def _configs(a: argparse.Namespace):
    from sanet.detection.fit import DetectorTrainConfig
    from sanet.detection.models import TrainedDetectorConfig

    threshold = a.score_threshold
    if threshold is None:
        threshold = 0.3 if a.model == "centernet" else 0.5
    det_cfg = TrainedDetectorConfig(
        arch=a.model, in_chans=a.in_chans, out_stride=a.out_stride, score_threshold=threshold
    )
    cfg = DetectorTrainConfig(
        epochs=a.epochs,
        batch_size=a.batch_size,
        lr=a.lr,
        max_images=a.max_images,
        val_fraction=getattr(a, "val_fraction", 0.0),
        seed=a.seed,
        precision=a.precision,
    )
    return det_cfg, cfg


def _train(a: argparse.Namespace) -> int:
    det_cfg, cfg = _configs(a)
    if a.detector_command == "student":
        from sanet.detection.pseudo import TeacherConfig, train_student

        tc = TeacherConfig(max_top_m=None if a.no_height_check else a.max_top)
        detector, metrics = train_student(a.data, det_cfg, cfg, a.true_labels, a.out, tc, a.teacher)
        print("teacher: " + _format(metrics["teacher"]))
    else:
        from sanet.detection.fit import train_detector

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
