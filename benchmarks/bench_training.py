"""What makes a SA-Net training step cheaper on a CPU, measured against the plain fp32 path.

Every configuration trains the same network from the same seed on the same training
episodes of a generated data set (``DATA``, e.g. ``runs/main/data``) for the same
number of epochs, through the project's own pieces (``SANetDataset``, ``Augment``,
``SANetModule.compute_loss``, AdamW with the one-cycle schedule), and is then scored
on held-out episodes, so a faster path that learns worse shows up in the same table:

* ``baseline``: the plain fp32 path -- memory-mapped cache, one sample per
  ``__getitem__`` (decode + augment per sample), batch 32, lr 2e-3, fp32, contiguous
  memory;
* ``+batched``: the cache held in RAM, whole batches gathered, converted and augmented
  at once (``SANetDataset.__getitems__``);
* ``+channels-last``, ``+bf16``, ``+bf16+channels-last``: memory order and autocast;
* larger batches with a scaled learning rate;
* ``+max-pool before ReLU``: the streams' "conv -> BN -> ReLU -> max-pool" computed as
  "conv -> BN -> max-pool -> ReLU" (:func:`sanet.model.coordinate.pool_relu`, exactly the
  same function and gradients; every row above it runs the first order);
* ``+freed memory kept in the heap``: glibc keeps the blocks a step frees for the next
  step instead of unmapping them (:func:`sanet.training.fit.kept_heap`,
  ``TrainConfig.keep_heap``): fresh pages cost a fault and a zeroing each;
* ``+1 loader worker``: the next batch gathered and augmented in a DataLoader worker
  process while this one trains.

The last lines time the chosen default end to end through ``sanet.training.fit`` (the
Lightning loop, validation and checkpoints included) and print the speedup of the
default over the baseline, measured in this run::

    python benchmarks/bench_training.py DATA [--quick] [--size quick|paper] [--epochs 3]
"""

from __future__ import annotations

import argparse
import contextlib
import tempfile
import time
from dataclasses import dataclass, replace

import numpy as np
import torch

from sanet.data.dataset import Augment, SampleCache, SANetDataset, batch_loader, build_cache
from sanet.training.config import RunConfig, TrainConfig, cpu_has_bf16
from sanet.training.cv import cache_episodes, episode_indices, stratified_episode_folds
from sanet.training.fit import default_threads, fit, kept_heap, predict
from sanet.training.module import SANetModule
from sanet.training.report import balanced_accuracy


@dataclass(frozen=True)
class Variant:
    name: str
    batched: bool = True
    channels_last: bool = False
    bf16: bool = False
    batch_size: int = 32
    lr: float = 2e-3
    pool_first: bool = False  # max-pool before ReLU (the model's order now)
    keep_heap: bool = False  # glibc keeps freed blocks in the heap (kept_heap)
    workers: int = 0


POOL_FIRST = Variant(
    "+max-pool before ReLU (b64)",
    channels_last=True,
    bf16=True,
    batch_size=64,
    lr=3e-3,
    pool_first=True,
)
# the configuration TrainConfig's defaults correspond to
DEFAULT_VARIANT = replace(POOL_FIRST, name="+freed memory kept in the heap", keep_heap=True)
VARIANTS = (
    Variant("baseline (fp32, per-sample, memmap)", batched=False),
    Variant("+batched in-memory"),
    Variant("+channels-last", channels_last=True),
    Variant("+bf16", bf16=True),
    Variant("+bf16+channels-last", channels_last=True, bf16=True),
    Variant("+bf16+cl, batch 64, lr 3e-3", channels_last=True, bf16=True, batch_size=64, lr=3e-3),
    Variant("+bf16+cl, batch 128, lr 4e-3", channels_last=True, bf16=True, batch_size=128, lr=4e-3),
    POOL_FIRST,
    DEFAULT_VARIANT,
    replace(DEFAULT_VARIANT, name="+1 loader worker", workers=1),
)
DEFAULT = VARIANTS.index(DEFAULT_VARIANT)


@contextlib.contextmanager
def relu_before_pool(enabled: bool):
    """Build models in the paper's literal order (ReLU, then max-pool): the baseline's path."""
    if not enabled:
        yield
        return
    import torch.nn as nn

    from sanet.model import coordinate, orientation

    def literal(kernel, stride=None):
        return nn.Sequential(nn.ReLU(inplace=True), nn.MaxPool2d(kernel, stride))

    saved = coordinate.pool_relu
    coordinate.pool_relu = orientation.pool_relu = literal
    try:
        yield
    finally:
        coordinate.pool_relu = orientation.pool_relu = saved


QUANTILE = 25  # percentile of the per-sample step time reported (see train_variant)


class PerSample(torch.utils.data.Dataset):
    """Hides ``__getitems__``: the DataLoader fetches and collates one sample at a time."""

    def __init__(self, ds: SANetDataset) -> None:
        self.ds = ds

    def __len__(self) -> int:
        return len(self.ds)

    def __getitem__(self, k: int):
        return self.ds[k]


def train_variant(
    v: Variant, cache: SampleCache, train: np.ndarray, run: RunConfig, epochs: int, seed: int
) -> tuple[float, SANetModule]:
    """Train ``epochs`` epochs; returns (samples/s, module).

    The rate is the batch size over the lower-quartile time of a step (data fetch,
    conversion and augmentation included; the first step, which sets up oneDNN, excluded):
    on a machine whose cores other processes take now and then, the quartile is the step
    time when this process has the cores, and it is measured the same way for every
    configuration of the run. ``--statistic median`` for the median instead.
    """
    torch.manual_seed(seed)
    run = replace(
        run,
        train=replace(
            run.train,
            batch_size=v.batch_size,
            lr=v.lr,
            channels_last=v.channels_last,
            epochs=epochs,
        ),
    )
    ds = SANetDataset(cache, train, Augment(), seed=seed)
    if v.batched:
        dl = batch_loader(ds, v.batch_size, True, seed, drop_last=True, workers=v.workers)
    else:
        g = torch.Generator().manual_seed(seed)
        dl = torch.utils.data.DataLoader(
            PerSample(ds), batch_size=v.batch_size, shuffle=True, generator=g, drop_last=True
        )
    with relu_before_pool(not v.pool_first):
        module = SANetModule(cache.task, run, steps_per_epoch=len(dl))
    module.train()
    opt = torch.optim.AdamW(module.model.parameters(), lr=v.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, module.schedule)
    autocast = torch.autocast("cpu", dtype=torch.bfloat16) if v.bf16 else contextlib.nullcontext()
    per_sample = []
    with kept_heap(v.keep_heap):
        for epoch in range(epochs):
            ds.epoch = epoch
            t0 = time.perf_counter()
            for batch in dl:
                with autocast:
                    loss, _, _ = module.compute_loss(batch)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                sched.step()
                t1 = time.perf_counter()
                per_sample.append((t1 - t0) / len(batch["index"]))
                t0 = time.perf_counter()  # the next fetch is part of the next step
    return 1.0 / float(np.percentile(per_sample[1:], QUANTILE)), module


def scores(module: SANetModule, cache: SampleCache, idx: np.ndarray) -> dict[str, tuple]:
    probs = predict(module.model.eval().to(memory_format=torch.contiguous_format), cache, idx)
    out = {}
    for h in ("X", "Y", "theta", "action"):
        y, p = cache.targets(h)[idx], probs[h].argmax(1)
        out[h] = (100 * float(np.mean(p == y)), 100 * balanced_accuracy(y, p))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("data")
    ap.add_argument("--size", choices=("quick", "paper"), default="quick")
    ap.add_argument("--epochs", type=int, default=4, help="epochs per configuration")
    ap.add_argument("--max-train", type=int, default=1600, help="training samples used")
    ap.add_argument("--quick", action="store_true", help="fewer samples and epochs (< 5 min)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--statistic", choices=("quartile", "median"), default="quartile")
    ap.add_argument(
        "--threads", type=int, default=0, help="torch threads (0: one per core it may use)"
    )
    a = ap.parse_args()
    global QUANTILE
    QUANTILE = 25 if a.statistic == "quartile" else 50
    if a.quick:
        a.epochs, a.max_train = 2, 512
    threads = a.threads or default_threads()
    torch.set_num_threads(threads)
    run = RunConfig.make(size=a.size, seed=a.seed, arch="paper")  # the paper's network
    cache = SampleCache(build_cache(a.data, run.sample, progress=False))
    names, strata, sizes = cache_episodes(a.data, cache)
    test_eps = stratified_episode_folds(names, strata, sizes, 5, a.seed)[0]
    test = episode_indices(cache, test_eps)
    rng = np.random.default_rng(a.seed)
    train = episode_indices(cache, [n for n in names if n not in test_eps])
    train = np.sort(rng.permutation(train)[: a.max_train])
    test = np.sort(rng.permutation(test)[:512])
    print(
        f"data {a.data}: {len(cache)} samples, {len(train)} trained on, {len(test)} held-out "
        f"(episodes {', '.join(test_eps)}); size {a.size}; {a.epochs} epochs each; "
        f"{threads} threads; native bf16: {cpu_has_bf16()}"
    )
    print(
        f"{'configuration':38s} {'samples/s':>9s} {'ratio':>6s}   held-out accuracy / balanced (%)"
    )
    memmap = SampleCache(cache.path)  # the baseline reads pages from disk (memory-mapped)
    cache.to_memory()
    rates = []
    for v in VARIANTS:
        if v.bf16 and not cpu_has_bf16():
            print(f"{v.name:38s}   skipped: this CPU has no native bf16")
            rates.append(float("nan"))
            continue
        rate, module = train_variant(
            v, cache if v.batched else memmap, train, run, a.epochs, a.seed
        )
        rates.append(rate)
        s = scores(module, cache, test)
        accs = "  ".join(f"{h} {acc:5.1f}/{bal:5.1f}" for h, (acc, bal) in s.items())
        print(f"{v.name:38s} {rate:9.1f} {rate / rates[0]:5.2f}x   {accs}", flush=True)

    # the default end to end: Lightning, validation on the held-out samples, checkpoints
    default = TrainConfig()
    run = replace(
        run, train=replace(default, epochs=a.epochs, patience=0, seed=a.seed, threads=threads)
    )
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = fit(cache, train, test, run, tmp, progress=False)
        seconds = time.perf_counter() - t0
    e2e = len(train) * a.epochs / seconds
    print(
        f"fit() end to end, defaults (precision {res.info['precision']}, batch "
        f"{default.batch_size}): {e2e:.1f} samples/s incl. validation and checkpoints"
    )
    print(f"training speedup: {rates[DEFAULT] / rates[0]:.2f}x")


if __name__ == "__main__":
    main()
