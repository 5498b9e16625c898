"""The Lightning wrapper around SANet: multi-task loss, per-head accuracy, optimiser."""

from __future__ import annotations

import lightning as L
import torch
from torch import Tensor

from sanet.model.loss import multitask_loss
from sanet.model.sanet import SANet
from sanet.tasks.spec import TaskSpec
from sanet.training.config import RunConfig


class SANetModule(L.LightningModule):
    """Trains a :class:`SANet` with the sum of per-head cross-entropies (paper Section 3).

    Logs ``train/loss``, ``val/loss`` and ``val/acc_<head>`` per epoch; ``val/acc_mean``
    (mean accuracy over state and action heads) is what early stopping and the best
    checkpoint follow.
    """

    def __init__(
        self,
        task: TaskSpec,
        run: RunConfig,
        class_weights: dict[str, Tensor] | None = None,
        steps_per_epoch: int = 1,
    ):
        super().__init__()
        self.task, self.run = task, run
        self.model = SANet(task, run.model)
        self.class_weights = class_weights
        self.steps_per_epoch = steps_per_epoch
        self.scored = [h for h in (*task.state_heads, "action") if h in self.model.heads]
        self._val: dict[str, list[Tensor]] = {}

    def forward(self, frame: Tensor, crops: Tensor) -> dict[str, Tensor]:
        return self.model(frame, crops)

    def _step(self, batch: dict) -> tuple[Tensor, dict[str, float], dict[str, Tensor]]:
        logits = self.model(batch["frame"], batch["crops"])
        loss, parts = multitask_loss(logits, batch["targets"], self.class_weights)
        return loss, parts, logits

    def training_step(self, batch: dict, batch_idx: int) -> Tensor:
        loss, parts, _ = self._step(batch)
        self.log(
            "train/loss",
            loss,
            prog_bar=True,
            on_step=False,
            on_epoch=True,
            batch_size=len(batch["frame"]),
        )
        return loss

    def on_validation_epoch_start(self) -> None:
        self._val = {h: [] for h in self.scored}
        self._val["loss"] = []

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        loss, _, logits = self._step(batch)
        self._val["loss"].append(loss.detach() * len(batch["frame"]))
        for h in self.scored:
            self._val[h].append((logits[h].argmax(1) == batch["targets"][h]).float().sum())
        self._val.setdefault("n", []).append(torch.tensor(float(len(batch["frame"]))))

    def on_validation_epoch_end(self) -> None:
        if not self._val.get("n"):
            return
        n = torch.stack(self._val["n"]).sum()
        accs = {h: torch.stack(self._val[h]).sum() / n for h in self.scored}
        self.log(
            "val/loss", torch.stack(self._val["loss"]).sum() / n, prog_bar=True, sync_dist=True
        )
        for h, a in accs.items():
            self.log(f"val/acc_{h}", a, sync_dist=True)
        self.log(
            "val/acc_mean", torch.stack(list(accs.values())).mean(), prog_bar=True, sync_dist=True
        )

    def configure_optimizers(self):
        cfg = self.run.train
        opt = torch.optim.AdamW(self.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        total = max(1, cfg.epochs * self.steps_per_epoch)
        sched = torch.optim.lr_scheduler.OneCycleLR(
            opt, max_lr=cfg.lr, total_steps=total, pct_start=0.15
        )
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}
