"""What the keypoint head costs: sanet+ on the manipulation task without it, with its
full-size stem (``keypoint_stem="full"``), with its half-size stem (the default) and with
that stem's heat maps modulated by the orientation stream's features (``keypoint_film``, on
by default).

Run: ``python benchmarks/bench_keypoint.py`` (about a minute on 2 cores). Every variant is
built, timed and exported in the same run, at the ``quick`` preset's sizes (the coordinate
stream's frame pooled as that preset pools it), so the ratios compare like with like:
parameters, eager and ONNX Runtime batch-1 latency, training samples/s (batch 64, bf16
autocast where the CPU computes bf16 natively, as ``precision="auto"`` trains). What each
learns: ``docs/design/keypoint.md``.
"""

from __future__ import annotations

import argparse

import torch
from plus_costs import compare

from sanet.tasks import MANIPULATION


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20, help="timed runs per figure")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    variants = [
        {"keypoint_head": False},
        {"keypoint_head": True, "keypoint_stem": "full", "keypoint_film": False},
        {"keypoint_head": True, "keypoint_stem": "half", "keypoint_film": False},
        {"keypoint_head": True, "keypoint_stem": "half", "keypoint_film": True},
    ]
    labels = ["without", "keypoint full", "keypoint half", "half + FiLM"]
    compare(MANIPULATION, variants, labels, args.repeats)


if __name__ == "__main__":
    main()
