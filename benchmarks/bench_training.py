"""Training throughput through the whole pipeline vs the bare network, on 2 CPU threads.

Measures, on a generated data set (``DATA``, e.g. ``runs/main/data``):

* sample-cache build time (decode, mask, crop, resize: once per data set);
* end-to-end training samples/s of ``sanet.training.fit`` (Lightning loop, memory-mapped
  cache, augmentation, AdamW) for one epoch;
* the baseline in the same run: bare forward/backward/step on in-memory random tensors
  of the same shape, so the ratio shows what the data pipeline and Lightning cost;
* the projected time per fold of ``sanet cv`` (80% of the samples x epochs).

    python benchmarks/bench_training.py DATA [--size quick|paper] [--epochs-per-fold 6]
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
import torch

from sanet.cli.common import SIZES
from sanet.data.dataset import SampleCache, build_cache
from sanet.model.loss import multitask_loss
from sanet.model.sanet import SANet
from sanet.training.config import RunConfig
from sanet.training.fit import fit


def bare_step_rate(task, run: RunConfig, batch: int, steps: int = 6) -> float:
    model = SANet(task, run.model)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    h, w = run.model.frame_size
    ch, cw = run.model.crop_size
    frame = torch.rand(batch, 4, h, w)
    crops = torch.rand(batch, 3, 4, ch, cw)
    sizes = task.head_sizes()
    targets = {k: torch.randint(0, sizes[k], (batch,)) for k in model.heads}
    for i in range(steps + 1):
        if i == 1:
            t0 = time.perf_counter()
        loss, _ = multitask_loss(model(frame, crops), targets)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return steps * batch / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("data")
    ap.add_argument("--size", choices=sorted(SIZES), default="quick")
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--epochs-per-fold", type=int, default=6)
    ap.add_argument("--max-samples", type=int, default=1500, help="samples in the timed epoch")
    a = ap.parse_args()
    torch.set_num_threads(2)
    frame, crop = SIZES[a.size]
    run = RunConfig.make(
        frame_size=frame, crop_size=crop, epochs=1, batch_size=a.batch_size, patience=0
    )

    t0 = time.perf_counter()
    cache = SampleCache(build_cache(a.data, run.sample, progress=False))
    t_cache = time.perf_counter() - t0
    n = min(len(cache), a.max_samples)
    idx = np.random.default_rng(0).permutation(len(cache))[:n]
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        fit(cache, idx, None, run, tmp, progress=False)
        t_fit = time.perf_counter() - t0
    pipeline = n / t_fit
    bare = bare_step_rate(cache.task, run, a.batch_size)
    fold_s = 0.8 * len(cache) * a.epochs_per_fold / pipeline
    print(
        f"data: {a.data}  samples: {len(cache)}  size: {a.size} (frame {frame}, crop {crop})  threads: 2"
    )
    print(f"sample cache (found or built)   {t_cache:8.1f} s")
    print(
        f"fit, 1 epoch of {n} samples      {t_fit:8.1f} s  -> {pipeline:6.1f} samples/s (incl. Lightning start-up)"
    )
    print(f"bare fwd/bwd/step, batch {a.batch_size:<3}    {bare:8.1f} samples/s")
    print(f"pipeline / bare                  {pipeline / bare:8.2f}x")
    print(
        f"projected time per CV fold        {fold_s / 60:8.1f} min ({a.epochs_per_fold} epochs on 80% of samples)"
    )


if __name__ == "__main__":
    main()
