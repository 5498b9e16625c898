"""The Lightning wrapper around SANet: multi-task loss, per-head accuracy, optimiser."""

from __future__ import annotations

import lightning as L
import torch
from torch import Tensor

from sanet.model.build import build_model
from sanet.tasks.spec import TaskSpec
from sanet.training.config import RunConfig
from sanet.training.schedule import OneCycle


def to_channels_last(inputs: dict[str, Tensor]) -> dict[str, Tensor]:
    """4D inputs in channels-last memory order (oneDNN's fast path on CPUs); others as-is."""
    return {
        k: v.contiguous(memory_format=torch.channels_last) if v.ndim == 4 else v
        for k, v in inputs.items()
    }


class SANetModule(L.LightningModule):
    """Trains a :class:`SANet` with the sum of per-head cross-entropies (paper Section 3).

    Logs per epoch ``train/loss`` and ``train/acc_<head>`` (from the training batches, in
    training mode: augmented, with dropout) and ``val/loss``, ``val/acc_<head>``;
    ``val/acc_mean`` (mean accuracy over state and action heads) is what early stopping and
    the best checkpoint follow. With ``TrainConfig.channels_last`` the network and its
    4D inputs use channels-last memory order; mixed precision is Lightning's
    (``TrainConfig.precision``).
    """

    def __init__(
        self,
        task: TaskSpec,
        run: RunConfig,
        class_weights: dict[str, Tensor] | None = None,
        steps_per_epoch: int = 1,
        logit_offsets: dict[str, Tensor] | None = None,
    ):
        super().__init__()
        self.task, self.run = task, run
        self.model = build_model(task, run.model)
        self.channels_last = run.train.channels_last
        if self.channels_last:
            self.model.to(memory_format=torch.channels_last)
        self.class_weights, self.logit_offsets = class_weights, logit_offsets
        self.steps_per_epoch = steps_per_epoch
        self.schedule = OneCycle(steps_per_epoch, run.train.epochs * steps_per_epoch)
        self.scored = [h for h in (*task.state_heads, "action") if h in self.model.heads]
        self._val: dict[str, list[Tensor]] = {}

    def forward(self, **inputs: Tensor) -> dict[str, Tensor]:
        return self.model(**inputs)

    def compute_loss(self, batch: dict) -> tuple[Tensor, dict[str, float], dict[str, Tensor]]:
        inputs = to_channels_last(batch["inputs"]) if self.channels_last else batch["inputs"]
        logits = self.model(**inputs)
        loss, parts = self.model.loss(
            logits, batch["targets"], self.class_weights, self.logit_offsets
        )
        return loss, parts, logits

    def training_step(self, batch: dict, batch_idx: int) -> Tensor:
        loss, _, logits = self.compute_loss(batch)
        n = len(batch["index"])
        self.log(
            "train/loss",
            loss,
            prog_bar=True,
            on_step=False,
            on_epoch=True,
            batch_size=n,
            sync_dist=True,
        )
        for h in self.scored:
            acc = (logits[h].argmax(1) == batch["targets"][h]).float().mean()
            self.log(
                f"train/acc_{h}", acc, on_step=False, on_epoch=True, batch_size=n, sync_dist=True
            )
        return loss

    def on_validation_epoch_start(self) -> None:
        self._val = {h: [] for h in self.scored}
        self._val["loss"] = []

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        loss, _, logits = self.compute_loss(batch)
        n = len(batch["index"])
        self._val["loss"].append(loss.detach().float() * n)
        for h in self.scored:
            self._val[h].append((logits[h].argmax(1) == batch["targets"][h]).float().sum())
        self._val.setdefault("n", []).append(torch.tensor(float(n)))

    def on_validation_epoch_end(self) -> None:
        if not self._val.get("n"):
            return
        n = torch.stack(self._val["n"]).sum()
        accs = {h: torch.stack(self._val[h]).sum() / n for h in self.scored}
        val_loss = torch.stack(self._val["loss"]).sum() / n
        self.log("val/loss", val_loss, prog_bar=True, sync_dist=True)
        for h, a in accs.items():
            self.log(f"val/acc_{h}", a, sync_dist=True)
        mean = torch.stack(list(accs.values())).mean()
        self.log("val/acc_mean", mean, prog_bar=True, sync_dist=True)

    def configure_optimizers(self):
        cfg = self.run.train
        opt = torch.optim.AdamW(self.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        sched = torch.optim.lr_scheduler.LambdaLR(opt, self.schedule)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}
