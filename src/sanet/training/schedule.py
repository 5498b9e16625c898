"""The learning-rate schedule and the wall-clock budget of a training run.

One cycle: a linear warm-up over the first epoch (from ``lr / 10`` to ``lr``), then a
cosine decay to ``lr / 50`` at the last planned step. Without a budget the plan is
``epochs`` epochs. With ``TrainConfig.budget_min`` the first two epochs are timed
(validation included) and the plan becomes as many epochs as fit the budget (at most
``epochs``); the plan is fixed from then on and recorded, so the run can be repeated
exactly with ``--epochs`` set to it. Early stopping may still end a run sooner.
"""

from __future__ import annotations

import math
import time

import lightning as L
from lightning.pytorch.callbacks import Callback

WARMUP_START = 0.1  # fraction of the peak learning rate at step 0
FINAL = 0.02  # fraction of the peak learning rate at the last planned step


class OneCycle:
    """``LambdaLR`` factor of step ``s``: warm-up over ``warmup`` steps, cosine to the end.

    ``total`` can be re-planned (see :class:`TimeBudget`) as long as it is not below the
    warm-up; steps past ``total`` keep the final factor.
    """

    def __init__(self, warmup: int, total: int) -> None:
        self.warmup = max(1, warmup)
        self.total = max(total, self.warmup + 1)

    def __call__(self, step: int) -> float:
        if step < self.warmup:
            return WARMUP_START + (1.0 - WARMUP_START) * step / self.warmup
        p = min(1.0, (step - self.warmup) / max(1, self.total - self.warmup))
        return FINAL + (1.0 - FINAL) * 0.5 * (1.0 + math.cos(math.pi * p))


class TimeBudget(Callback):
    """Plans the number of epochs from the epochs' durations and a budget in minutes.

    After epoch 1 the plan is the epochs that fit the budget at that epoch's pace (at least
    1, at most the trainer's ``max_epochs``); the first epoch carries the start-up (the
    cache loaded into memory, oneDNN's kernels chosen, the first validation), so from epoch
    2 on the plan is made again after every epoch from the time left, at the mean pace of
    the epochs since the first: a stretch of slow epochs (another job on the cores) costs
    the epochs it took, not the rest of the run's (``docs/design/training.md``). The
    schedule's end moves with the plan; the trainer stops after the planned epochs, and a
    plan never ends before the epoch just finished.
    """

    def __init__(self, budget_min: float, schedule: OneCycle, steps_per_epoch: int) -> None:
        self.budget_s = 60.0 * budget_min
        self.schedule, self.steps_per_epoch = schedule, steps_per_epoch
        self.planned: int | None = None
        self.epoch_seconds: float | None = None
        self._t0 = self._first_end = 0.0
        self._final = False

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._t0 = time.perf_counter()
        self._start_epoch = trainer.current_epoch

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        done = trainer.current_epoch + 1
        now = time.perf_counter()
        ran = done - self._start_epoch
        if self.planned is None:
            self.epoch_seconds = (now - self._t0) / ran
            fit = int(self.budget_s // max(self.epoch_seconds, 1e-6))
            self._first_end = now
            self._plan(trainer, done, fit)
        elif not self._final:  # the mean pace since the first epoch, for the time left
            self.epoch_seconds = (now - self._first_end) / (ran - 1)
            left = self.budget_s - (now - self._t0)
            self._plan(trainer, done, done + int(max(0.0, left) // max(self.epoch_seconds, 1e-6)))
        if trainer.world_size > 1:  # one plan for every process: rank 0's (else a rank stops alone)
            self.planned, self.epoch_seconds = trainer.strategy.broadcast(
                (self.planned, self.epoch_seconds), src=0
            )
            self._end_schedule()
        if done >= self.planned:
            trainer.should_stop = True

    def _plan(self, trainer: L.Trainer, done: int, fit: int) -> None:
        self.planned = max(done, 1, min(trainer.max_epochs, fit))
        self._end_schedule()

    def _end_schedule(self) -> None:  # the schedule ends with the planned epochs
        self.schedule.total = max(self.planned * self.steps_per_epoch, self.schedule.warmup + 1)

    def state_dict(self) -> dict:
        return {"planned": self.planned, "epoch_seconds": self.epoch_seconds, "final": True}

    def load_state_dict(self, state: dict) -> None:  # a resumed run keeps the plan it had
        self.planned, self.epoch_seconds = state.get("planned"), state.get("epoch_seconds")
        self._final = True
        if self.planned is not None:
            self._end_schedule()
