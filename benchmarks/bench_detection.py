"""Detector accuracy and speed on a generated patrol set: GT (reference), MOG2, trained (eager, ORT).

Usage::

    python benchmarks/bench_detection.py DATA [--detector DIR] [--episodes auto|all|heldout]

All detectors are measured on the same episodes: with ``--detector`` trained on DATA,
its held-out episodes (``auto``), else all of them. Per detector it prints AP50, the
operating point's precision/recall/mean IoU, ms per frame (``detect`` only, not PNG
decoding), and what the box source made of it for the sample cache: the fraction of
labelled boxes that got a detected box (``found``) and how often the tracker's identity
agreed with the per-frame match (``track agreement``).

Measured (2 shared cores, 1 torch/ORT thread; 8-episode set ``--seed 1`` at 320 x 240,
SSDlite trained 12 epochs on 160 frames of 6 episodes in 393 s; "held out" = its 2
held-out episodes, "fresh" = 4 new episodes ``--seed 2``):

    detector                 held out: AP50   IoU   ms     fresh: AP50   IoU   ms
    ground truth                       1.000  1.000  0.05         1.000  1.000  0.05
    mog2 (stored bg)                   0.988  0.932  4.1          0.953  0.949  4.1
    mog2 (no depth)                    0.628  0.747  3.1          0.790  0.863  3.2
    mog2 (median warm-up)              0.273  0.764  5.8          0.297  0.910  4.4
    ssdlite eager                      0.639  0.792  41           0.431  0.795  39
    ssdlite onnxruntime                0.639  0.792  12           0.431  0.795  13
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from sanet.data.dataset import gt_boxes
from sanet.data.format import RecordingSet
from sanet.detection.base import GroundTruthDetector, as_boxes
from sanet.detection.metrics import (
    average_precision,
    episode_truth,
    operating_point,
    run_detector,
)
from sanet.detection.mog2 import BackgroundSubtractionDetector, MOG2Config
from sanet.detection.source import expert_boxes
from sanet.detection.tracking import track_episode


def measure(
    make, episodes, score_threshold: float, use_background: bool = True
) -> tuple[dict, dict]:
    """Run a detector once over ``episodes``: detection metrics and box-source statistics.

    ``make(episode)`` gives the detector for an episode (the GT replay is per episode).
    """
    preds, truths, spent, frames = [], [], 0.0, 0
    found = agree = 0.0
    n_lab = n_found = 0
    for ep in episodes:
        dets, s = run_detector(make(ep), ep, use_background)
        spent += s
        frames += len(dets)
        preds += [(as_boxes(d), np.array([x.score for x in d], float)) for d in dets]
        truths += episode_truth(ep)
        truth = gt_boxes(ep)
        kept = [[x for x in d if x.score >= score_threshold] for d in dets]  # operating point
        _, st = expert_boxes(track_episode(kept), truth, ep.num_frames)
        lab = sum(int((b[:, 0] >= 0).sum()) for b in truth.values())
        got = round(st["found"] * lab) if lab else 0
        found, n_lab = found + got, n_lab + lab
        if got:
            agree, n_found = agree + st["track_agreement"] * got, n_found + got
    m = {"ap50": average_precision(preds, truths)}
    m.update(operating_point(preds, truths, score_threshold))
    m["ms_per_frame"] = 1000 * spent / max(frames, 1)
    return m, {"found": found / max(n_lab, 1), "track_agreement": agree / max(n_found, 1)}


def row(name: str, m: dict, s: dict) -> str:
    return (
        f"{name:<22} {m['ap50']:6.3f} {m['precision']:6.3f} {m['recall']:6.3f} "
        f"{m['mean_iou']:6.3f} {m['ms_per_frame']:8.2f} {s['found']:6.3f} {s['track_agreement']:6.3f}"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("data")
    p.add_argument("--detector", help="trained detector checkpoint folder")
    p.add_argument("--episodes", choices=["auto", "all", "heldout"], default="auto")
    p.add_argument("--threads", type=int, default=2)
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    episodes = RecordingSet(a.data).episodes()
    trained = None
    if a.detector:
        from sanet.detection.models import load_detector

        trained = load_detector(a.detector)
        extra = trained.extra
        same = Path(extra.get("data", "")).resolve() == Path(a.data).resolve()
        if a.episodes == "heldout" or (a.episodes == "auto" and same):
            held = set(extra.get("heldout_episodes", []))
            episodes = [ep for ep in episodes if ep.name in held]
    frames = sum(ep.num_frames for ep in episodes)
    print(
        f"{a.data}: {len(episodes)} episodes, {frames} frames ({', '.join(ep.name for ep in episodes)})"
    )
    print(
        f"{'detector':<22} {'AP50':>6} {'prec':>6} {'recall':>6} {'IoU':>6} {'ms/frame':>8} "
        f"{'found':>6} {'agree':>6}"
    )
    print(row("ground truth", *measure(GroundTruthDetector.for_episode, episodes, 0.0)))
    for name, cfg, bg in (
        ("mog2 (stored bg)", MOG2Config(), True),
        ("mog2 (no depth)", MOG2Config(use_depth=False), True),
        ("mog2 (median warm-up)", MOG2Config(), False),
    ):
        det = BackgroundSubtractionDetector(cfg)
        print(row(name, *measure(lambda ep, d=det: d, episodes, 0.0, bg)))
    if trained is not None:
        op = trained.config.score_threshold
        runners = [("trained eager", trained)]
        onnx_file = Path(a.detector) / "model.onnx"
        if onnx_file.is_file():
            from sanet.detection.export import OnnxDetector

            runners.append(("trained ORT", OnnxDetector(onnx_file, trained.config, a.threads)))
        for name, det in runners:
            det.min_score = 0.05  # rank everything for AP; the operating point is `op`
            print(row(f"{name} {trained.config.arch}", *measure(lambda ep, d=det: d, episodes, op)))
        tm = trained.extra.get("metrics", {})
        if "train_seconds" in tm:
            print(
                f"training: {tm['train_seconds']:.0f} s on {tm.get('train_images')} images "
                f"({trained.extra.get('train', {}).get('epochs')} epochs)"
            )
    return 0


if __name__ == "__main__":
    t0 = time.perf_counter()
    rc = main()
    print(f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    raise SystemExit(rc)
