"""``sanet evaluate MODEL DATA``: per-head accuracy, balanced accuracy and confusion matrices."""

from __future__ import annotations

import argparse

from sanet.cli.common import out_dir
from sanet.decoding import DECODE_MODES, REPORT_DECODE


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model directory (RUN/model from sanet train)")
    p.add_argument("data", help="data set directory")
    p.add_argument("--out", type=out_dir, help="write evaluation.json and confusion.png here")
    p.add_argument(
        "--decode",
        choices=DECODE_MODES,
        default=REPORT_DECODE,
        help=f"also score sequence-decoded tracks (default {REPORT_DECODE}: each frame's most "
        "probable class over its whole track; none: raw only)",
    )


def run(a: argparse.Namespace) -> int:
    from sanet.training.api import evaluate_model

    res = evaluate_model(a.model, a.data, a.out, decode=a.decode)
    print(f"{res['samples']} samples; accuracy / balanced accuracy (%)")
    for h, acc in res["accuracy"].items():
        line = f"  {h:>7}: {100 * acc:6.2f} / {100 * res['balanced'][h]:6.2f}"
        if h in res.get("decoded", {}):
            d = res["decoded"][h]
            line += f"   {a.decode}: {100 * d['accuracy']:6.2f} / {100 * d['balanced']:6.2f}"
        print(line)
    return 0
