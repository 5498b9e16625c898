"""What the keypoint head costs: sanet+ on the manipulation task with and without it.

Run: ``python benchmarks/bench_keypoint.py`` (about a minute on 2 cores). Both variants are
built, timed and exported in the same run, so the ratios compare like with like: parameters,
eager and ONNX Runtime batch-1 latency, training samples/s (batch 64, bf16 autocast where
the CPU computes bf16 natively, as ``precision="auto"`` trains).
"""

from __future__ import annotations

import argparse
import dataclasses

import torch
from plus_costs import QUICK, costs, print_table

from sanet.tasks import MANIPULATION
from sanet.training.config import cpu_has_bf16


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20, help="timed runs per figure")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    results = [
        costs(
            MANIPULATION,
            dataclasses.replace(QUICK, plus=dataclasses.replace(QUICK.plus, keypoint_head=k)),
            args.repeats,
        )
        for k in (False, True)
    ]
    print(f"sanet+ on manipulation, quick sizes, {args.threads} threads, bf16={cpu_has_bf16()}")
    print_table(["without", "with keypoint"], results)


if __name__ == "__main__":
    main()
