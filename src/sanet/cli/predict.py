"""``sanet predict MODEL INPUT --out FILE``: per-frame predictions with class probabilities.

INPUT is a data set (its samples, cut with the boxes the model was trained on) or a
folder of raw frames (``rgb/*.png`` + ``depth/*.png``), which goes through the whole
pipeline: detection (``--detector``), tracking, masking, SA-Net. A sanet+ model's rows
also carry each expert's continuous pose and velocity (``pose_*``, ``velocity_*``): for a
data set smoothed over the expert's whole track, for frames the live track filter's.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
from pathlib import Path

from sanet.cli.common import int_at_least, out_file
from sanet.decoding import DECODE_MODES


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model directory (RUN/model from sanet train)")
    p.add_argument("data", help="data set directory, or a folder with rgb/ and depth/ frames")
    p.add_argument("--out", type=out_file, required=True, help="output file (.csv or .jsonl)")
    p.add_argument("--format", choices=["csv", "jsonl"], help="default: from the file extension")
    p.add_argument(
        "--detector", default="mog2", help="for frame folders: mog2 or a trained detector folder"
    )
    p.add_argument(
        "--decode",
        choices=DECODE_MODES,
        default="viterbi",
        help="for data sets: add sequence-decoded labels per track (default viterbi)",
    )
    p.add_argument(
        "--every",
        type=int_at_least(1),
        default=1,
        help="for frame folders: use every N-th frame, to match the rate the model was "
        "trained at (simulated sets: 3 Hz, so 10 for a 30 Hz recording)",
    )
    p.add_argument(
        "--eager", action="store_true", help="for frame folders: eager PyTorch, not ONNX Runtime"
    )


def run(a: argparse.Namespace) -> int:
    from sanet.data.format import atomic_write_text

    fmt = a.format or ("jsonl" if a.out.endswith((".jsonl", ".json")) else "csv")
    if (Path(a.data) / "meta.json").exists():
        from sanet.runtime.engines import POSE_OUTPUTS
        from sanet.training.api import (
            decode_dataset,
            predict_dataset,
            track_poses,
            write_predictions,
        )

        cache, idx, probs = predict_dataset(a.model, a.data, regressions=POSE_OUTPUTS)
        regs = {r: probs.pop(r) for r in POSE_OUTPUTS if r in probs}
        decoded = decode_dataset(a.model, cache, idx, probs, a.decode)
        poses = track_poses(cache, idx, regs, probs)
        write_predictions(cache, idx, probs, a.out, fmt, decoded, poses)
        print(f"wrote {len(idx)} predictions to {a.out}")
        return 0
    from sanet.data.format import check_frame_sizes
    from sanet.runtime.pipeline import predict_folder
    from sanet.runtime.sources import frame_pairs

    pairs = frame_pairs(a.data)  # one resolution for all frames, or an error naming the file
    check_frame_sizes([p for pair in pairs for p in pair], "frames")
    backend = "eager" if a.eager else "onnx"
    rows = predict_folder(a.model, a.data, a.detector, every=a.every, backend=backend)
    if fmt == "jsonl":
        atomic_write_text(a.out, "".join(json.dumps(r) + "\n" for r in rows))
    else:
        cols = list(dict.fromkeys(k for r in rows for k in r))
        buf = io.StringIO()
        w = csv.DictWriter(buf, cols, lineterminator="\n")
        w.writeheader()
        w.writerows({**r, "box": " ".join(map(str, r["box"]))} if "box" in r else r for r in rows)
        atomic_write_text(a.out, buf.getvalue())
    found = sum(r["found"] for r in rows)
    print(
        f"wrote {len(rows)} rows to {a.out}: {found} expert predictions, "
        f"{len(rows) - found} frames with no expert found"
    )
    return 0
