"""Detector accuracy, false positives on people and speed: one table (``sanet detector evaluate``'s).

Usage::

    python benchmarks/bench_detection.py TEST_DATA --detector DIR [DIR ...] \\
        [--distractors HUMAN_DATA BOXES_DATA] [--threads 2] [--box-source]

Rows: the ground-truth replay (the upper bound), MOG2 with the stored background, each
checkpoint (eager PyTorch and ONNX Runtime timed on the same frames with the same
threads), and MOG2 checked by each checkpoint (``mog2+DIR``). Columns: AP50 overall and
for robots under 30 px / 30-60 / over 60 px tall, recall and precision at the operating
threshold, false positives per frame on each distractor data set (all, and on the
person), median ms per frame. ``--box-source`` adds what the box source for the sample
cache made of each detector (fraction of labelled boxes given a detected box, and how
often the tracker's identity agreed with the per-frame match). The load average is
printed before and after: the machine is shared, and timings are only comparable within
one run.

``sanet detector evaluate`` prints the same table (the README's Results table quotes its
detector figures); the target is <= 15 ms per 320 x 240 frame in ONNX Runtime with 2 threads.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from sanet.data.dataset import gt_boxes
from sanet.data.format import RecordingSet
from sanet.detection.metrics import run_detector
from sanet.detection.report import detector_row, format_table, operating_threshold
from sanet.detection.source import expert_boxes, make_detector
from sanet.detection.tracking import track_episode


def box_source_stats(spec: str, episodes: list) -> dict[str, float]:
    """Share of labelled boxes that the detect-and-track box source finds, and track agreement."""
    det, _ = make_detector(spec)
    threshold = operating_threshold(det)
    labelled = found = agree = 0.0
    for ep in episodes:
        dets, _ = run_detector(det, ep)
        kept = [[x for x in d if x.score >= threshold] for d in dets]
        truth = gt_boxes(ep)
        _, st = expert_boxes(track_episode(kept), truth, ep.num_frames)
        n = sum(int((b[:, 0] >= 0).sum()) for b in truth.values())
        got = st["found"] * n if n else 0.0
        labelled, found = labelled + n, found + got
        if got:
            agree += st["track_agreement"] * got
    return {"found": found / max(labelled, 1), "track_agreement": agree / max(found, 1)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("data")
    p.add_argument("--detector", nargs="*", default=[], help="trained detector checkpoint folders")
    p.add_argument("--distractors", nargs="*", default=[], help="human/boxes scenario data sets")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--timing-frames", type=int, default=60)
    p.add_argument("--no-verified", action="store_true", help="skip the mog2+DIR rows")
    p.add_argument("--box-source", action="store_true", help="also the box-source statistics")
    a = p.parse_args(argv)
    load0 = os.getloadavg()
    specs = ["gt", "mog2", *a.detector]
    if not a.no_verified:
        specs += [f"mog2+{d}" for d in a.detector]
    rows = []
    for spec in specs:
        t0 = time.perf_counter()
        rows.append(
            detector_row(spec, a.data, a.distractors, a.threads, timing_frames=a.timing_frames)
        )
        print(f"  {spec}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    eps = RecordingSet(a.data).episodes()
    frames = sum(e.num_frames for e in eps)
    others = ", ".join(a.distractors) or "none"
    print(
        f"{a.data}: {len(eps)} episodes, {frames} frames; distractors: {others}; {a.threads} threads"
    )
    print(format_table(rows))
    if a.box_source:
        print("\n| detector | found | track agreement |\n|---|---|---|")
        for spec in specs[1:]:
            s = box_source_stats(spec, eps)
            print(f"| {spec} | {s['found']:.3f} | {s['track_agreement']:.3f} |")
    onnx = [r for r in rows if "ms_onnx" in r and np.isfinite(r["ms_onnx"])]
    for r in onnx:
        ratio = r["ms_eager"] / r["ms_onnx"]
        print(
            f"{r['detector']}: ONNX Runtime {r['ms_onnx']:.1f} ms vs eager {r['ms_eager']:.1f} ms"
            f" ({ratio:.1f}x) per frame, {a.threads} threads"
        )
    load1 = os.getloadavg()
    print(
        f"load average (1 min) {load0[0]:.1f} before, {load1[0]:.1f} after, on {os.cpu_count()} cores"
    )
    return 0


if __name__ == "__main__":
    t0 = time.perf_counter()
    rc = main()
    print(f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    raise SystemExit(rc)
