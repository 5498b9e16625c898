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

import logging
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from lightning.pytorch.callbacks import Callback, EarlyStopping, ModelCheckpoint
from lightning.pytorch.loggers import CSVLogger
from torch.utils.data import DataLoader

from sanet.data.dataset import Augment, SampleCache, SANetDataset
from sanet.model.io import save_checkpoint
from sanet.model.sanet import SANet
from sanet.training.checkpoint_io import SafetensorsCheckpointIO, recover_tree
from sanet.training.config import RunConfig
from sanet.training.module import SANetModule
from sanet.training.outdir import preserved_log


@dataclass
class FitResult:
    model: SANet
    model_dir: Path
    epochs_run: int
    best_score: float | None
    history: list[dict[str, float]]


def inverse_frequency_weights(
    cache: SampleCache, indices: np.ndarray, heads: tuple[str, ...]
) -> dict[str, torch.Tensor]:
    """Per-head class weights ``N / (K * count)`` on the training samples (absent classes: 0)."""
    sizes = cache.task.head_sizes()
    out = {}
    for h in heads:
        counts = np.bincount(cache.targets(h)[indices], minlength=sizes[h]).astype(np.float64)
        w = np.where(
            counts > 0, counts.sum() / (np.count_nonzero(counts) * np.maximum(counts, 1)), 0.0
        )
        out[h] = torch.tensor(w, dtype=torch.float32)
    return out


class _EpochSetter(Callback):
    """Tells the training data set the epoch, so augmentation is fresh yet reproducible."""

    def __init__(self, ds: SANetDataset):
        self.ds = ds

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self.ds.epoch = trainer.current_epoch


def _quiet_lightning() -> None:
    """Silence Lightning's start-up banners and tips; real warnings still show."""
    for name in ("lightning.pytorch", "lightning.fabric", "lightning"):
        logging.getLogger(name).setLevel(logging.WARNING)
    for pattern in (".*LeafSpec.*", ".*log_every_n_steps.*", ".*val_dataloader.*", ".*litlogger.*",
                    ".*exists and is not empty.*", ".*does not have many workers.*"):  # fmt: skip
        warnings.filterwarnings("ignore", message=pattern)


def _loader(ds: SANetDataset, batch_size: int, shuffle: bool, seed: int) -> DataLoader:
    g = torch.Generator().manual_seed(seed)
    return DataLoader(
        ds, batch_size=batch_size, shuffle=shuffle, generator=g, num_workers=0, drop_last=False
    )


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
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    task = cache.task
    train_ds = SANetDataset(cache, train_idx, Augment() if cfg.augment else None, seed=cfg.seed)
    train_dl = _loader(train_ds, cfg.batch_size, True, cfg.seed)
    has_val = val_idx is not None and len(val_idx) > 0
    val_dl = _loader(SANetDataset(cache, val_idx), 64, False, cfg.seed) if has_val else None

    probe = SANet(task, run.model)  # only to know which heads exist under this config
    weights = (
        inverse_frequency_weights(cache, train_idx, probe.heads)
        if cfg.class_weights == "inverse"
        else None
    )
    module = SANetModule(task, run, weights, steps_per_epoch=len(train_dl))

    ckpt_dir = out / "checkpoints"
    callbacks = [_EpochSetter(train_ds), *(callbacks or [])]
    if has_val:
        best = ModelCheckpoint(
            dirpath=ckpt_dir, filename="best", monitor="val/acc_mean", mode="max", save_last=True
        )
        callbacks.append(best)
        if cfg.patience > 0:
            callbacks.append(
                EarlyStopping(monitor="val/acc_mean", mode="max", patience=cfg.patience)
            )
    else:
        best = ModelCheckpoint(dirpath=ckpt_dir, filename="best", save_last=True)
        callbacks.append(best)
    trainer = L.Trainer(
        max_epochs=cfg.epochs, accelerator=cfg.accelerator, devices=cfg.devices, strategy=cfg.strategy,
        num_nodes=cfg.num_nodes, precision=cfg.precision, callbacks=callbacks,
        logger=CSVLogger(out, name="logs", version="", flush_logs_every_n_steps=1),  # rows survive a kill
        plugins=[SafetensorsCheckpointIO()],
        enable_progress_bar=progress, enable_model_summary=False, deterministic=True,
        num_sanity_val_steps=0, log_every_n_steps=max(1, min(10, len(train_dl))),
    )  # fmt: skip
    last = ckpt_dir / "last.ckpt"
    resuming = resume and (recover_tree(last) or last.exists())
    with preserved_log(out / "logs" / "metrics.csv", enabled=resuming):  # Lightning deletes it
        trainer.fit(module, train_dl, val_dl, ckpt_path=str(last) if resuming else None)

    score = best.best_model_score
    if has_val and best.best_model_path:
        state = SafetensorsCheckpointIO().load_checkpoint(best.best_model_path)["state_dict"]
        module.load_state_dict(state)
    history = _history(out / "logs" / "metrics.csv")
    model = module.model.cpu().eval()
    info = {
        "seed": cfg.seed, "run": run.to_dict(), "epochs_run": trainer.current_epoch,
        "best_val_acc_mean": float(score) if score is not None else None,
        "train_samples": int(len(train_idx)), "val_samples": int(len(val_idx)) if has_val else 0,
        "sample_cache": str(cache.path), **(extra or {}),
    }  # fmt: skip
    model_dir = save_checkpoint(out / "model", model, extra=info)
    return FitResult(model, model_dir, trainer.current_epoch, info["best_val_acc_mean"], history)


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
    model: SANet, cache: SampleCache, indices: np.ndarray, batch_size: int = 64
) -> dict[str, np.ndarray]:
    """Class probabilities per head for cached samples: head -> (N, classes)."""
    model.eval()
    dl = _loader(SANetDataset(cache, indices), batch_size, False, 0)
    out: dict[str, list[np.ndarray]] = {}
    for batch in dl:
        logits = model(batch["frame"], batch["crops"])
        for h, v in logits.items():
            out.setdefault(h, []).append(torch.softmax(v, 1).numpy())
    return {h: np.concatenate(v) for h, v in out.items()}
