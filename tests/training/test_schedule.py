"""The one-cycle schedule and the wall-clock budget that plans a run's epochs."""

from __future__ import annotations

import types

import numpy as np

import sanet.training.schedule as schedule
from sanet.training.schedule import FINAL, WARMUP_START, OneCycle, TimeBudget


def test_one_cycle_warms_up_then_decays_to_the_end():
    s = OneCycle(warmup=10, total=100)
    f = np.array([s(i) for i in range(120)])
    assert np.isclose(f[0], WARMUP_START) and np.isclose(f[10], 1.0)
    assert np.all(np.diff(f[:11]) > 0) and np.all(np.diff(f[10:101]) < 0)
    assert np.isclose(f[100], FINAL) and np.all(f[100:] == f[100])
    s.total = 50  # re-planned: the same shape, ending sooner
    assert np.isclose(s(50), FINAL)


def test_budget_plans_from_the_first_two_epochs(monkeypatch):
    clock = iter([0.0, 30.0, 40.0, 50.0, 60.0, 70.0])  # epoch 1: 30 s (start-up), then 10 s
    monkeypatch.setattr(schedule.time, "perf_counter", lambda: next(clock))
    sched = OneCycle(warmup=5, total=5 * 100)
    budget = TimeBudget(budget_min=1.0, schedule=sched, steps_per_epoch=5)
    trainer = types.SimpleNamespace(current_epoch=0, max_epochs=100, should_stop=False)
    budget.on_train_start(trainer, None)
    budget.on_train_epoch_end(trainer, None)
    assert budget.planned == 2 and sched.total == 10  # 60 s at 30 s per epoch
    trainer.current_epoch = 1
    budget.on_train_epoch_end(trainer, None)
    assert budget.planned == 4 and sched.total == 20  # 20 s left at 10 s per epoch
    assert not trainer.should_stop
    trainer.current_epoch = 3
    budget.on_train_epoch_end(trainer, None)
    assert trainer.should_stop and budget.planned == 4  # fixed after epoch 2
    again = TimeBudget(1.0, OneCycle(5, 500), 5)
    again.load_state_dict(budget.state_dict())
    assert again.planned == 4 and again.schedule.total == 20
