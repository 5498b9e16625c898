"""What the yaw head costs, read from the crops' features or from the expert's shape moments.

Run: ``python benchmarks/bench_yaw_shape.py`` (1-3 minutes on 2 cores). Every variant is
built, timed and exported in the same run; the ratios are to sanet+ without a yaw head
(``yaw_head=False``): parameters, eager and ONNX Runtime batch-1 latency, training samples/s
(batch 64, bf16 autocast where the CPU computes bf16 natively). What each variant learns:
``docs/design/sanet_plus.md``.
"""

from __future__ import annotations

import argparse

import torch
from plus_costs import compare

from sanet.tasks import PATROL

VARIANTS = {
    "no yaw head": {"yaw_head": False},
    "yaw from crops": {"yaw_head": True, "yaw_from": "crops"},
    "yaw from shape": {"yaw_head": True, "yaw_from": "shape"},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=12, help="timed runs per figure")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    compare(PATROL, list(VARIANTS.values()), list(VARIANTS), args.repeats)


if __name__ == "__main__":
    main()
