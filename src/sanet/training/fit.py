"""Train SA-Net on samples of a cache, and predict with it.

Training runs on PyTorch Lightning, so the same call trains on a laptop CPU or, with
``TrainConfig.accelerator/devices/strategy/num_nodes``, data-parallel on several GPUs
or nodes without process management of our own. Resumable checkpoints go to
``OUT/checkpoints/`` (safetensors + JSON, see :mod:`sanet.training.checkpoint_io`);
the best model by validation accuracy is saved as a plain SA-Net checkpoint
``OUT/model/`` (``model.safetensors`` + ``config.json`` holding the task, the run
config, the seed and the metrics).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools
import logging
import math
import os
import platform
import random
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from lightning.pytorch.callbacks import (
    Callback,
    EarlyStopping,
    EMAWeightAveraging,
    ModelCheckpoint,
)
from lightning.pytorch.loggers import CSVLogger

from sanet.data.dataset import Augment, SampleCache, SANetDataset, batch_loader
from sanet.data.format import atomic_write_json
from sanet.decoding import DECODER_NAME, DecoderConfig, TransitionModel, label_sequences
from sanet.model.build import build_model
from sanet.model.io import save_checkpoint
from sanet.model.sanet import SANet
from sanet.training.checkpoint_io import SafetensorsCheckpointIO, recover_tree
from sanet.training.config import RunConfig, resolve_precision
from sanet.training.module import SANetModule
from sanet.training.outdir import preserved_log
from sanet.training.schedule import TimeBudget


@dataclass
class FitResult:
    model: SANet
    model_dir: Path
    epochs_run: int
    best_score: float | None
    history: list[dict[str, float]]
    info: dict[str, Any] | None = None  # what config.json's "extra" holds (timing, stop reason)
    decoder: TransitionModel | None = None  # fitted on the training labels, saved beside
    primary: bool = True  # False in the other processes of a data-parallel training


#: heads whose whole training prior the decoder divides out of a plain network's posteriors
#: (the others: half). The rows across the patrol's hallway are the most uneven classes of any
#: head (rows 1-3 hold 97 % of the frames, the side corridors' rows 0, 4 and 5 the rest); with
#: half their prior kept, the rare rows' frames near a row boundary go to the common row beside
#: them (measurements: docs/design/decoder.md).
PLAIN_HEAD_PRIOR_WEIGHT = {"Y": 1.0}


def fit_decoder(
    cache: SampleCache,
    indices: np.ndarray,
    class_weights: str = "none",
    logit_adjust: tuple[str, ...] = (),
) -> TransitionModel:
    """The sequence decoder's transition model, counted on the labels of ``indices``.

    A network trained with inverse-frequency class weights already gives posteriors as if
    the classes were equally likely (scaled likelihoods), so the decoder divides out no
    prior then, nor from the heads trained with the logit-adjusted loss; a plain one has the
    training prior in its posteriors, half of which the decoder divides out (all of it for
    the heads of :data:`PLAIN_HEAD_PRIOR_WEIGHT`; see :class:`~sanet.decoding.DecoderConfig`).
    """
    heads = [*(a.upper() for a in cache.task.axes), "theta", "action"]
    meta = cache.meta[indices]
    labels = {h: cache.targets(h)[indices] for h in heads}
    seqs = label_sequences(labels, meta[:, [0, 2]], meta[:, 1])
    eps = {cache.episode_names[i] for i in np.unique(meta[:, 0])}
    rates = sorted({cache.fps.get(e, 0.0) for e in eps} - {0.0})
    if len(rates) > 1:
        raise ValueError(
            f"training episodes recorded at different rates {rates}: one model, one rate"
        )
    plain = class_weights != "inverse"
    config = DecoderConfig(
        prior_weight=0.5 if plain else 0.0,
        unprior_heads=tuple(h for h in logit_adjust if h in heads),
        head_prior_weight={h: w for h, w in PLAIN_HEAD_PRIOR_WEIGHT.items() if h in heads}
        if plain
        else {},
    )
    return TransitionModel.fit(cache.task, seqs, rates[0] if rates else 0.0, config)


def default_threads() -> int:
    """Cores this process may run on (torch's default can count hyper-threads)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


# glibc's mallopt parameters and their defaults (malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_MAX = -1, -4
_DEFAULT_TRIM_THRESHOLD, _DEFAULT_MMAP_MAX = 128 * 1024, 65536


@functools.cache
def _mallopt():
    """glibc's ``mallopt``, or None where the C library is not glibc."""
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return None
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").mallopt
    except (OSError, AttributeError):
        return None


@contextlib.contextmanager
def kept_heap(enabled: bool = True):
    """Keep freed memory in the process heap for the duration (glibc only).

    glibc serves every block over its mmap threshold (32 MiB at most) from a fresh
    ``mmap`` and unmaps it on ``free``, so each training step's full-resolution
    activations (a (64, 32, 120, 160) bf16 map is 79 MB) come back as new pages that the
    kernel faults in and zeroes: on the 2-core machine allocating and zeroing one took
    17 ms against 2.4 ms for zeroing it in place, and a step of the paper's network at
    the ``quick`` size took 334 ms with glibc's defaults, 256 ms with this
    (``benchmarks/bench_training.py``: 2.84-2.90x -> 3.42-3.56x the fp32 baseline). With
    mmap off and a high trim threshold, freed blocks stay in the heap for the next step's
    tensors. glibc's defaults are restored on exit; the heap already grown is handed back
    to the OS only as glibc trims its top, so a long-lived process keeps its training
    peak. A no-op on other C libraries and when not ``enabled``.
    """
    mallopt = _mallopt() if enabled else None
    if mallopt is None:
        yield False
        return
    mallopt(_M_MMAP_MAX, 0)
    mallopt(_M_TRIM_THRESHOLD, 1 << 30)
    try:
        yield True
    finally:
        mallopt(_M_TRIM_THRESHOLD, _DEFAULT_TRIM_THRESHOLD)
        mallopt(_M_MMAP_MAX, _DEFAULT_MMAP_MAX)


def class_counts(
    cache: SampleCache, indices: np.ndarray, heads: tuple[str, ...]
) -> dict[str, np.ndarray]:
    """Per head, how many of the samples ``indices`` have each class (float, every class)."""
    sizes = cache.task.head_sizes()
    return {
        h: np.bincount(cache.targets(h)[indices], minlength=sizes[h]).astype(np.float64)
        for h in heads
    }


def inverse_frequency_weights(
    cache: SampleCache, indices: np.ndarray, heads: tuple[str, ...]
) -> dict[str, torch.Tensor]:
    """Per-head class weights ``N / (K * count)`` on the training samples (absent classes: 0)."""
    out = {}
    for h, counts in class_counts(cache, indices, heads).items():
        w = np.where(
            counts > 0, counts.sum() / (np.count_nonzero(counts) * np.maximum(counts, 1)), 0.0
        )
        out[h] = torch.tensor(w, dtype=torch.float32)
    return out


def log_prior_offsets(
    cache: SampleCache, indices: np.ndarray, heads: tuple[str, ...], tau: float = 1.0
) -> dict[str, torch.Tensor]:
    """Per-head ``tau * log prior`` of the training samples' classes, for the
    logit-adjusted loss (:func:`sanet.model.loss.multitask_loss`). Each class gets half a
    pseudo-count, so a class absent from training is offset by about ``log(1 / 2N)``
    instead of minus infinity: the loss then leaves its logit alone instead of driving it
    down, and at prediction the calibrated evidence (the cell likelihood) can still name it."""
    out = {}
    for h, counts in class_counts(cache, indices, heads).items():
        prior = (counts + 0.5) / (counts.sum() + 0.5 * len(counts))
        out[h] = torch.tensor(tau * np.log(prior), dtype=torch.float32)
    return out


class _EpochSetter(Callback):
    """Tells the training data set the epoch, so augmentation is fresh yet reproducible, and
    keeps the random streams a training draws from in its checkpoints: the shuffling
    generator of the training loader and the global torch, NumPy and Python generators
    (dropout), so that a resumed training is the one run in one go (Lightning restores the
    weights, optimiser and loops, not these; lerobot saves them the same way)."""

    def __init__(self, ds: SANetDataset, loader: torch.utils.data.DataLoader):
        self.ds, self.loader = ds, loader

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self.ds.epoch = trainer.current_epoch

    def state_dict(self) -> dict[str, Any]:
        kind, keys, pos, has_gauss, gauss = np.random.get_state()
        return {
            "loader": self.loader.generator.get_state(),
            "torch": torch.get_rng_state(),
            "numpy": {
                "kind": kind,
                "keys": torch.from_numpy(keys.astype(np.int64)),
                "pos": int(pos),
                "has_gauss": int(has_gauss),
                "gauss": float(gauss),
            },
            "python": [list(x) if isinstance(x, tuple) else x for x in random.getstate()],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if not state:  # a checkpoint written without the random streams
            return
        self.loader.generator.set_state(state["loader"])
        torch.set_rng_state(state["torch"])
        n = state["numpy"]
        keys = n["keys"].numpy().astype(np.uint32)
        np.random.set_state((n["kind"], keys, n["pos"], n["has_gauss"], n["gauss"]))
        version, internal, gauss = state["python"]
        random.setstate((version, tuple(internal), gauss))


def _quiet_lightning() -> None:
    """Silence Lightning's start-up banners and tips; real warnings still show."""
    for name in ("lightning.pytorch", "lightning.fabric", "lightning"):
        logging.getLogger(name).setLevel(logging.WARNING)
    for pattern in (
        ".*LeafSpec.*",
        ".*log_every_n_steps.*",
        ".*val_dataloader.*",
        ".*litlogger.*",
        ".*exists and is not empty.*",
        ".*does not have many workers.*",
    ):
        warnings.filterwarnings("ignore", message=pattern)


def fit(
    cache: SampleCache,
    train_idx: np.ndarray,
    val_idx: np.ndarray | None,
    run: RunConfig,
    out_dir: str | os.PathLike,
    resume: bool = False,
    progress: bool = True,
    extra: dict[str, Any] | None = None,
    callbacks: list[Callback] | None = None,
) -> FitResult:
    """Train on ``train_idx`` samples, validate (early stopping, best checkpoint) on ``val_idx``.

    With ``resume``, training continues from ``OUT/checkpoints/last.ckpt`` (weights,
    optimiser, schedule and loop state) when it exists; the run config must be the one
    the interrupted run used.
    """
    cfg = run.train
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _quiet_lightning()
    torch.set_num_threads(cfg.threads or default_threads())
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    task = cache.task
    if cfg.in_memory:
        cache.to_memory()
    train_ds = SANetDataset(cache, train_idx, Augment() if cfg.augment else None, seed=cfg.seed)
    # data parallel: each of ``world`` processes takes its share of every epoch (Lightning's
    # DistributedSampler, padded to ceil(N / world)), with its own batches of batch_size
    world = planned_world_size(cfg)
    per_rank = math.ceil(len(train_idx) / world)
    # drop a last batch of 1: batch norm cannot train on it
    drop_last = per_rank % cfg.batch_size == 1
    train_dl = batch_loader(train_ds, cfg.batch_size, True, cfg.seed, drop_last=drop_last)
    steps_per_epoch = (
        per_rank // cfg.batch_size if drop_last else math.ceil(per_rank / cfg.batch_size)
    )
    has_val = val_idx is not None and len(val_idx) > 0
    val_dl = batch_loader(SANetDataset(cache, val_idx), 128, False, cfg.seed) if has_val else None

    probe = build_model(task, run.model)  # only to know which heads exist under this config
    weights = (
        inverse_frequency_weights(cache, train_idx, probe.heads)
        if cfg.class_weights == "inverse"
        else None
    )
    unknown = set(cfg.logit_adjust) - set(probe.heads)
    if unknown:
        raise ValueError(
            f"logit_adjust names unknown heads {sorted(unknown)}; heads: {probe.heads}"
        )
    offsets = log_prior_offsets(cache, train_idx, cfg.logit_adjust) if cfg.logit_adjust else None
    module = SANetModule(task, run, weights, steps_per_epoch, offsets)

    ckpt_dir = out / "checkpoints"
    callbacks = [_EpochSetter(train_ds, train_dl), *(callbacks or [])]
    budget = None
    if cfg.budget_min is not None:
        budget = TimeBudget(cfg.budget_min, module.schedule, steps_per_epoch)
        callbacks.append(budget)
    if cfg.ema_decay > 0:  # the checkpoints then hold the average as their weights
        callbacks.append(EMAWeightAveraging(decay=cfg.ema_decay, use_buffers=True))
    early = None
    if has_val:
        best = ModelCheckpoint(
            dirpath=ckpt_dir, filename="best", monitor="val/acc_mean", mode="max"
        )
        # what a resume continues from, written every epoch: ``save_last=True`` on ``best``
        # writes it only when the validation score improves, and a resumed run would redo
        # every epoch after the best one
        latest = ModelCheckpoint(dirpath=ckpt_dir, filename="last", enable_version_counter=False)
        callbacks += [best, latest]
        if cfg.patience > 0:
            early = EarlyStopping(monitor="val/acc_mean", mode="max", patience=cfg.patience)
            callbacks.append(early)
    else:  # nothing monitored: every epoch is saved, and last.ckpt with it
        best = ModelCheckpoint(dirpath=ckpt_dir, filename="best", save_last=True)
        callbacks.append(best)
    precision = resolve_precision(cfg.precision, cfg.accelerator)
    trainer = L.Trainer(
        max_epochs=cfg.epochs,
        accelerator=cfg.accelerator,
        devices=cfg.devices,
        strategy=cfg.strategy,
        num_nodes=cfg.num_nodes,
        precision=precision,
        callbacks=callbacks,
        # every row written at once: a killed run keeps what it logged
        logger=CSVLogger(out, name="logs", version="", flush_logs_every_n_steps=1),
        plugins=[SafetensorsCheckpointIO()],
        enable_progress_bar=progress,
        enable_model_summary=False,
        deterministic=True,
        num_sanity_val_steps=0,
        log_every_n_steps=max(1, min(10, steps_per_epoch)),
    )
    if trainer.world_size != world:
        raise ValueError(
            f"the trainer runs {trainer.world_size} processes, the run planned {world} "
            f"(devices={cfg.devices!r}, num_nodes={cfg.num_nodes}): give --devices as a number"
        )
    last = ckpt_dir / "last.ckpt"
    resuming = resume and (recover_tree(last) or last.exists())
    t0 = time.perf_counter()
    with (
        # Lightning deletes the log on resume; rank 0 keeps it (the one process that logs)
        preserved_log(out / "logs" / "metrics.csv", enabled=resuming and trainer.is_global_zero),
        kept_heap(cfg.keep_heap) as heap_kept,
    ):
        trainer.fit(module, train_dl, val_dl, ckpt_path=str(last) if resuming else None)
    seconds = time.perf_counter() - t0
    if not trainer.is_global_zero:  # rank 0 writes the model and its decoder, once
        model = module.model.cpu().eval()
        return FitResult(model, out / "model", trainer.current_epoch, None, [], primary=False)

    score = best.best_model_score
    if has_val and best.best_model_path:
        state = SafetensorsCheckpointIO().load_checkpoint(best.best_model_path)["state_dict"]
        module.load_state_dict(state)
    history = _history(out / "logs" / "metrics.csv")
    model = module.model.cpu().eval().to(memory_format=torch.contiguous_format)
    if early is not None and early.stopped_epoch > 0:
        stop = f"early stopping (no validation gain in {cfg.patience} epochs)"
    elif budget is not None and budget.planned is not None and budget.planned < cfg.epochs:
        stop = f"budget ({cfg.budget_min:g} min: {budget.planned} epochs planned)"
    else:
        stop = f"max epochs ({cfg.epochs})"
    info = {
        "seed": cfg.seed,
        "run": run.to_dict(),
        "epochs_run": trainer.current_epoch,
        "best_val_acc_mean": float(score) if score is not None else None,
        "best_epoch": _best_epoch(history),
        "stopped_by": stop,
        "planned_epochs": budget.planned if budget is not None else cfg.epochs,
        "seconds_per_epoch": budget.epoch_seconds if budget is not None else None,
        "train_seconds": seconds,
        "precision": precision,
        "threads": torch.get_num_threads(),
        "kept_heap": heap_kept,
        "train_samples": int(len(train_idx)),
        "val_samples": int(len(val_idx)) if has_val else 0,
        "sample_cache": str(cache.path),
        **(extra or {}),
    }
    model_dir = save_checkpoint(out / "model", model, extra=info)
    decoder = fit_decoder(cache, train_idx, cfg.class_weights, cfg.logit_adjust)
    atomic_write_json(model_dir / DECODER_NAME, decoder.to_dict())
    return FitResult(
        model, model_dir, trainer.current_epoch, info["best_val_acc_mean"], history, info, decoder
    )


def planned_world_size(cfg) -> int:
    """The processes a training runs in: ``devices`` (a number, or on a GPU machine every GPU
    for ``"auto"``; one CPU process otherwise) times ``num_nodes``."""
    if str(cfg.devices).isdigit():
        n = int(cfg.devices)
    elif cfg.accelerator in ("gpu", "cuda") or (
        cfg.accelerator == "auto" and torch.cuda.is_available()
    ):
        n = torch.cuda.device_count()
    else:
        n = 1
    return max(1, n) * cfg.num_nodes


def _best_epoch(history: list[dict[str, float]]) -> int | None:
    vals = [(h["val/acc_mean"], int(h["epoch"])) for h in history if "val/acc_mean" in h]
    return max(vals, key=lambda v: (v[0], -v[1]))[1] if vals else None


def _history(path: Path) -> list[dict[str, float]]:
    if not path.exists():
        return []
    import csv

    rows = []
    with open(path) as f:
        for r in csv.DictReader(f):
            rows.append({k: float(v) for k, v in r.items() if v not in ("", None)})
    return rows


@torch.no_grad()
def predict(
    model: SANet,
    cache: SampleCache,
    indices: np.ndarray,
    batch_size: int = 64,
    regressions: tuple[str, ...] = (),
) -> dict[str, np.ndarray]:
    """Class probabilities per head (and auxiliary head, e.g. ``moving``) for cached samples:
    head -> (N, classes); and the raw values of the named ``regressions`` the model has
    (e.g. ``position``, ``yaw``, ``pose_logstd``)."""
    model.eval()
    dl = batch_loader(SANetDataset(cache, indices), batch_size, False, 0)
    out: dict[str, list[np.ndarray]] = {}
    for batch in dl:
        logits = model(**batch["inputs"])
        for h in (*model.heads, *model.aux_heads):
            out.setdefault(h, []).append(torch.softmax(logits[h].float(), 1).numpy())
        for r in regressions:
            if r in logits:
                out.setdefault(r, []).append(logits[r].float().numpy())
    return {h: np.concatenate(v) for h, v in out.items()}
