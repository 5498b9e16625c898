"""What the coordinate stream's frame pooling saves: sanet+ on patrol, ``frame_pool`` 1, 2, 4.

Run: ``python benchmarks/bench_frame_pool.py`` (1-3 minutes on 2 cores). Every variant is
built, timed and exported in the same run; the ratios are to ``frame_pool=1`` (the
coordinate stream at the frame's own 120 x 160): parameters, eager and ONNX Runtime batch-1
latency, training samples/s (batch 64, bf16 autocast where the CPU computes bf16 natively).
What each variant learns: ``docs/design/sanet_plus.md``.
"""

from __future__ import annotations

import argparse

import torch
from plus_costs import compare

from sanet.tasks import PATROL


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=12, help="timed runs per figure")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--pools", type=int, nargs="+", default=[1, 2, 4])
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    labels = [f"frame_pool {p}" for p in args.pools]
    compare(PATROL, [{"frame_pool": p} for p in args.pools], labels, args.repeats)


if __name__ == "__main__":
    main()
