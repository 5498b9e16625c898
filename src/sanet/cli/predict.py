"""``sanet predict MODEL INPUT --out FILE``: per-frame predictions with class probabilities.

INPUT is a data set (its samples, cut with the boxes the model was trained on) or a
folder of raw frames (``rgb/*.png`` + ``depth/*.png``), which goes through the whole
pipeline: detection (``--detector``), tracking, masking, SA-Net.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model directory (RUN/model from sanet train)")
    p.add_argument("data", help="data set directory, or a folder with rgb/ and depth/ frames")
    p.add_argument("--out", required=True, help="output file (.csv or .jsonl)")
    p.add_argument("--format", choices=["csv", "jsonl"], help="default: from the file extension")
    p.add_argument(
        "--detector", default="mog2", help="for frame folders: mog2 or a trained detector folder"
    )
    p.add_argument("--every", type=int, default=1,
                   help="for frame folders: use every N-th frame, to match the rate the model was "
                        "trained at (simulated sets: 3 Hz, so 10 for a 30 Hz recording)")  # fmt: skip
    p.add_argument(
        "--eager", action="store_true", help="for frame folders: eager PyTorch, not ONNX Runtime"
    )


def run(a: argparse.Namespace) -> int:
    from sanet.data.format import atomic_write_text

    fmt = a.format or ("jsonl" if a.out.endswith((".jsonl", ".json")) else "csv")
    if (Path(a.data) / "meta.json").exists():
        from sanet.training.api import predict_dataset, write_predictions

        cache, idx, probs = predict_dataset(a.model, a.data)
        write_predictions(cache, idx, probs, a.out, fmt)
        print(f"wrote {len(idx)} predictions to {a.out}")
        return 0
    from sanet.runtime.pipeline import predict_folder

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
    print(f"wrote {len(rows)} rows to {a.out}: {found} expert predictions, "
          f"{len(rows) - found} frames with no expert found")  # fmt: skip
    return 0
