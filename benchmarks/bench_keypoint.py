"""What the keypoint head costs: sanet+ on the manipulation task with and without it.

Run: ``python benchmarks/bench_keypoint.py`` (about a minute on 2 cores). Both variants are
built, timed and exported in the same run, so the ratios compare like with like: parameters,
eager and ONNX Runtime batch-1 latency, training samples/s (batch 64, bf16 autocast where
the CPU computes bf16 natively, as ``precision="auto"`` trains).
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
    compare(
        MANIPULATION, "keypoint_head", [False, True], ["without", "with keypoint"], args.repeats
    )


if __name__ == "__main__":
    main()
