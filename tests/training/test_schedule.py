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


def _budget(monkeypatch, minutes: float, clock: list[float]):
    """A budget of ``minutes`` over a 5-step-epoch schedule, started, whose clock reads
    ``clock`` (the start, then each epoch's end)."""
    times = iter(clock)
    monkeypatch.setattr(schedule.time, "perf_counter", lambda: next(times))
    sched = OneCycle(warmup=5, total=5 * 100)
    budget = TimeBudget(budget_min=minutes, schedule=sched, steps_per_epoch=5)
    trainer = types.SimpleNamespace(
        current_epoch=0, max_epochs=100, should_stop=False, world_size=1
    )
    budget.on_train_start(trainer, None)
    return budget, sched, trainer


def test_budget_plans_after_every_epoch_at_the_pace_since_the_first(monkeypatch):
    # epoch 1: 30 s (start-up); epochs 2-3: 10 s; epoch 4: 2 s
    budget, sched, trainer = _budget(monkeypatch, 1.0, [0.0, 30.0, 40.0, 50.0, 52.0])
    budget.on_train_epoch_end(trainer, None)
    assert budget.planned == 2 and sched.total == 10  # 60 s at 30 s per epoch
    trainer.current_epoch = 1
    budget.on_train_epoch_end(trainer, None)
    assert budget.planned == 4 and sched.total == 20  # 20 s left at 10 s per epoch
    trainer.current_epoch = 2
    budget.on_train_epoch_end(trainer, None)
    assert budget.planned == 4 and not trainer.should_stop  # 10 s left at 10 s per epoch
    trainer.current_epoch = 3
    budget.on_train_epoch_end(trainer, None)
    # the epochs since the first got faster (22 s for 3): 8 s left at 7.3 s is one more
    assert budget.planned == 5 and sched.total == 25 and not trainer.should_stop


def test_budget_shrinks_the_plan_when_epochs_slow_down_and_keeps_it_on_resume(monkeypatch):
    # epoch 1: 10 s; epoch 2: 10 s; then another job shares the cores: 40 s an epoch
    budget, sched, trainer = _budget(monkeypatch, 2.0, [0.0, 10.0, 20.0, 60.0])
    budget.on_train_epoch_end(trainer, None)
    assert budget.planned == 12  # 120 s at 10 s
    trainer.current_epoch = 1
    budget.on_train_epoch_end(trainer, None)
    assert budget.planned == 12  # 100 s left at 10 s
    trainer.current_epoch = 2
    budget.on_train_epoch_end(trainer, None)
    # 60 s left at 25 s per epoch since the first: two more, not nine
    assert budget.planned == 5 and sched.total == 25 and not trainer.should_stop
    again = TimeBudget(2.0, OneCycle(5, 500), 5)  # a resumed run keeps the plan it had
    again.load_state_dict(budget.state_dict())
    assert again.planned == 5 and again.schedule.total == 25
    clock2 = iter([100.0, 101.0])
    monkeypatch.setattr(schedule.time, "perf_counter", lambda: next(clock2))
    trainer.current_epoch, trainer.should_stop = 3, False
    again.on_train_start(trainer, None)
    again.on_train_epoch_end(trainer, None)
    assert again.planned == 5 and not trainer.should_stop
