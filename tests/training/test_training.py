import json

import numpy as np
import pytest
import torch
from lightning.pytorch.callbacks import Callback

from sanet.data.dataset import SampleCache, build_cache
from sanet.model.io import load_checkpoint
from sanet.training.checkpoint_io import load_tree, save_tree
from sanet.training.config import RunConfig, TrainConfig, preset_frame_pool
from sanet.training.cv import cross_validate, stratified_episode_folds
from sanet.training.fit import (
    _mallopt,
    fit,
    fit_decoder,
    inverse_frequency_weights,
    log_prior_offsets,
    predict,
)


def tiny_run(**train):
    defaults = {"epochs": 2, "batch_size": 16, "patience": 0, "seed": 0}
    defaults.update(train)
    run = RunConfig.make(frame_size=(48, 64), crop_size=(30, 45), **defaults)
    run.model.fc_dim = 32
    run.model.filters = 8
    return run


def test_checkpoint_tree_round_trip_keeps_types(tmp_path):
    tree = {
        "a": torch.arange(3),
        "opt": [{"state": {0: {"m": torch.ones(2)}}, "groups": ({"lr": 0.1},)}],
        "n": None,
        "s": "x",
        "f": 1.5,
    }
    save_tree(tree, tmp_path / "c.ckpt")
    back = load_tree(tmp_path / "c.ckpt")
    assert torch.equal(back["a"], tree["a"]) and torch.equal(
        back["opt"][0]["state"][0]["m"], torch.ones(2)
    )
    assert back["opt"][0]["groups"] == ({"lr": 0.1},) and back["n"] is None and back["f"] == 1.5


def test_size_presets_pool_the_coordinate_frame_of_sanet_plus_to_30_by_40():
    for size in ("quick", "paper"):
        model = RunConfig.make(size=size).model
        assert model.coordinate_frame_size == (30, 40), size
        assert model.plus.frame_pool == {"quick": 4, "paper": 8}[size]
    assert RunConfig.make(size="quick", plus={"frame_pool": 1}).model.plus.frame_pool == 1
    assert RunConfig.make(size="quick", plus={"motion": False}).model.plus.frame_pool == 4
    # explicit sizes keep PlusConfig's default; the paper's network has no such switch
    assert RunConfig.make(frame_size=(48, 64), crop_size=(30, 45)).model.plus.frame_pool == 1
    assert RunConfig.make(size="quick", arch="paper").model.coordinate_frame_size == (120, 160)
    # a preset too small to pool (as the CLI tests patch "quick") keeps the whole frame
    assert preset_frame_pool((48, 64)) == 1 and preset_frame_pool((60, 80)) == 2


def test_run_config_validation_and_round_trip():
    run = tiny_run()
    assert RunConfig.from_dict(json.loads(json.dumps(run.to_dict()))).to_dict() == run.to_dict()
    with pytest.raises(ValueError, match="unknown ablation"):
        RunConfig.make(ablation="no_wheels")
    with pytest.raises(ValueError, match="class_weights"):
        TrainConfig(class_weights="sqrt")
    assert RunConfig.make(ablation="no_detection", arch="paper").sample.use_detection is False
    with pytest.raises(ValueError, match="no_detection ablations are of the paper"):
        RunConfig.make(ablation="no_detection")


def test_folds_split_by_episode_and_stratified():
    eps = [f"e{i}" for i in range(10)]
    strata = {e: f"v{i % 2}" for i, e in enumerate(eps)}
    folds = stratified_episode_folds(eps, strata, dict.fromkeys(eps, 10), 5, seed=0)
    assert sorted(sum(folds, [])) == sorted(eps)
    assert all({strata[e] for e in f} == {"v0", "v1"} for f in folds)
    with pytest.raises(ValueError, match="cannot fill"):
        stratified_episode_folds(eps[:3], strata, {}, 5)


def test_fit_learns_saves_and_reloads(synthetic_dataset, tmp_path):
    run = tiny_run(epochs=4, lr=3e-3, class_weights="inverse")
    cache = SampleCache(build_cache(synthetic_dataset, run.sample, progress=False))
    idx = np.arange(len(cache))
    tr, va = idx[cache.meta[:, 0] < 5], idx[cache.meta[:, 0] == 5]
    res = fit(cache, tr, va, run, tmp_path / "run", progress=False)
    model, task, cfg, extra = load_checkpoint(res.model_dir)
    assert extra["seed"] == 0 and extra["train_samples"] == len(tr)
    assert extra["kept_heap"] == (_mallopt() is not None)
    p1 = predict(res.model, cache, va)
    p2 = predict(model, cache, va)
    assert all(np.allclose(p1[h], p2[h], atol=1e-6) for h in p1)
    # the first training loss is above the last: the network learns on this data
    losses = [h["train/loss"] for h in res.history if "train/loss" in h]
    assert len(losses) == 4 and losses[-1] < losses[0]
    assert (tmp_path / "run" / "checkpoints" / "last.ckpt" / "tensors.safetensors").exists()


_FAULTS = """
import resource, sys, torch
from sanet.training.fit import kept_heap

def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt

with kept_heap(enabled=sys.argv[1] == "1") as kept:
    counts = []
    for _ in range(16):  # allocate, fill and free an 80 MB tensor, as a training step does
        before = faults()
        torch.empty(80 << 20, dtype=torch.uint8).fill_(1)
        counts.append(faults() - before)
print(int(kept), sum(counts[8:]))  # the steady state: the last eight cycles
"""


def _steady_page_faults(enabled: bool) -> tuple[bool, int]:
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-c", _FAULTS, str(int(enabled))],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    return bool(int(out[0])), int(out[1])


@pytest.mark.skipif(_mallopt() is None, reason="kept_heap acts on glibc's allocator only")
def test_kept_heap_reuses_freed_pages():
    pages = 8 * (80 << 20) // 4096  # what eight fresh 80 MB tensors fault in
    # the heap settles after a few cycles (glibc may place a block anew once or twice:
    # seen at cycles 1-4 in a test process); at most one such cycle out of eight
    kept, faults = _steady_page_faults(True)
    assert kept and faults < 0.25 * pages, faults
    kept, faults = _steady_page_faults(False)  # glibc's default: a fresh mmap per block
    assert not kept and faults > 0.5 * pages, faults


def test_inverse_weights_balance_counts(synthetic_dataset):
    run = tiny_run()
    cache = SampleCache(build_cache(synthetic_dataset, run.sample, progress=False))
    idx = np.arange(len(cache))
    w = inverse_frequency_weights(cache, idx, ("action",))["action"].numpy()
    counts = np.bincount(cache.targets("action"), minlength=4)
    present = counts > 0
    assert np.allclose((w * counts)[present], (w * counts)[present][0])
    assert np.all(w[~present] == 0)


def test_log_prior_offsets_and_the_decoder_they_imply(synthetic_dataset):
    run = tiny_run()
    cache = SampleCache(build_cache(synthetic_dataset, run.sample, progress=False))
    idx = np.arange(len(cache))
    off = log_prior_offsets(cache, idx, ("action", "theta"))
    counts = np.bincount(cache.targets("action"), minlength=4)
    expected = np.log((counts + 0.5) / (counts.sum() + 2.0))
    assert np.allclose(off["action"].numpy(), expected, atol=1e-6)
    assert np.all(np.isfinite(off["action"].numpy()))  # an absent class: finite, low
    assert np.exp(off["theta"].numpy()).sum() == pytest.approx(1.0, abs=1e-5)
    decoder = fit_decoder(cache, idx, logit_adjust=("theta", "dX"))  # dX: not decoded
    assert decoder.config.unprior_heads == ("theta",)
    assert decoder.config.prior_weight == 0.5
    assert decoder.config.head_prior_weight == {"Y": 1.0}  # the rows across the hallway
    weighted = fit_decoder(cache, idx, class_weights="inverse")
    assert weighted.config.prior_weight == 0.0 and weighted.config.head_prior_weight == {}


def test_logit_adjust_trains_and_refuses_an_unknown_head(synthetic_dataset, tmp_path):
    run = tiny_run(epochs=1, logit_adjust=("theta", "action"))
    cache = SampleCache(build_cache(synthetic_dataset, run.sample, progress=False))
    idx = np.arange(len(cache))
    res = fit(cache, idx, None, run, tmp_path / "ok", progress=False)
    assert res.decoder.config.unprior_heads == ("theta", "action")
    assert np.isfinite(res.history[-1]["train/loss"])
    with pytest.raises(ValueError, match=r"logit_adjust names unknown heads \['Q'\]"):
        fit(
            cache,
            idx,
            None,
            tiny_run(epochs=1, logit_adjust=("Q",)),
            tmp_path / "q",
            progress=False,
        )


def test_logit_adjust_config_errors():
    with pytest.raises(ValueError, match="pick one"):
        TrainConfig(logit_adjust=("theta",), class_weights="inverse")
    with pytest.raises(ValueError, match="name heads"):
        TrainConfig(logit_adjust=("",))
    assert TrainConfig(logit_adjust=["X"]).logit_adjust == ("X",)


class _Interrupt(Callback):
    """Stands in for a process killed at the end of epoch ``after``."""

    def __init__(self, after: int = 0):
        self.after = after

    def on_train_epoch_end(self, trainer, pl_module):
        if trainer.current_epoch == self.after:
            trainer.should_stop = True


def test_resume_continues_from_last_checkpoint(synthetic_dataset, tmp_path):
    run = tiny_run(epochs=2)
    cache = SampleCache(build_cache(synthetic_dataset, run.sample, progress=False))
    idx = np.arange(len(cache))
    first = fit(cache, idx, None, run, tmp_path / "r", progress=False, callbacks=[_Interrupt()])
    assert first.epochs_run == 1
    res = fit(cache, idx, None, run, tmp_path / "r", resume=True, progress=False)
    assert res.epochs_run == 2
    # only the missing epoch ran, and the log keeps the epoch logged before the interruption
    assert [int(h["epoch"]) for h in res.history if "train/loss" in h] == [0, 1]
    assert [h for h in res.history if h.get("epoch") == 0] == first.history
    assert not (tmp_path / "r" / "logs" / "metrics.csv.before-resume").exists()


def test_a_resumed_training_is_the_one_run_in_one_go(synthetic_dataset, tmp_path):
    # the shuffle and the dropout draw from streams Lightning does not checkpoint: before they
    # were kept, the resumed epoch saw another order and the weights drifted (up to 0.016)
    run = tiny_run(epochs=3, ema_decay=0.5)
    cache = SampleCache(build_cache(synthetic_dataset, run.sample, progress=False))
    idx = np.arange(len(cache))
    whole = fit(cache, idx, None, run, tmp_path / "whole", progress=False)
    fit(cache, idx, None, run, tmp_path / "r", progress=False, callbacks=[_Interrupt(after=1)])
    resumed = fit(cache, idx, None, run, tmp_path / "r", resume=True, progress=False)
    assert resumed.epochs_run == whole.epochs_run == 3
    one, two = whole.model.state_dict(), resumed.model.state_dict()
    assert one.keys() == two.keys() and all(torch.equal(one[k], two[k]) for k in one)


class _Weights(Callback):
    """Records one weight tensor of the trained network after every optimiser step."""

    def __init__(self):
        self.steps = []

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        self.steps.append(next(pl_module.model.parameters()).detach().clone())


def test_ema_keeps_the_moving_average_of_the_weights_and_resumes(synthetic_dataset, tmp_path):
    run = tiny_run(epochs=2, ema_decay=0.5)
    cache = SampleCache(build_cache(synthetic_dataset, run.sample, progress=False))
    idx = np.arange(len(cache))
    seen = _Weights()
    res = fit(cache, idx, None, run, tmp_path / "ema", progress=False, callbacks=[seen])

    def average(steps):  # the first update copies the weights, then w <- .5 w + .5 p
        w = steps[0]
        for p in steps[1:]:
            w = 0.5 * w + 0.5 * p
        return w

    kept = next(res.model.parameters()).detach()
    assert torch.allclose(kept, average(seen.steps), atol=1e-6)
    assert not torch.allclose(kept, seen.steps[-1], atol=1e-4)  # not the last step's weights
    saved, *_ = load_checkpoint(res.model_dir)
    assert torch.allclose(next(saved.parameters()), average(seen.steps), atol=1e-6)
    # interrupted after the first epoch and resumed: the average goes on from the checkpoint
    # (its weights, not the average, train on) over the steps of both parts
    first, second = _Weights(), _Weights()
    fit(cache, idx, None, run, tmp_path / "r", progress=False, callbacks=[_Interrupt(), first])
    again = fit(
        cache, idx, None, run, tmp_path / "r", resume=True, progress=False, callbacks=[second]
    )
    assert len(first.steps) + len(second.steps) == len(seen.steps)
    kept = next(again.model.parameters()).detach()
    assert torch.allclose(kept, average(first.steps + second.steps), atol=1e-6)
    with pytest.raises(ValueError, match="ema_decay"):
        TrainConfig(ema_decay=1.0)


def test_sanet_plus_averages_its_weights_and_the_paper_trains_as_before():
    from sanet.training.config import SANET_PLUS_EMA_DECAY

    assert RunConfig.make(arch="sanet+").train.ema_decay == SANET_PLUS_EMA_DECAY > 0
    assert RunConfig.make(arch="paper").train.ema_decay == 0
    assert RunConfig.make(arch="sanet+", ema_decay=0.0).train.ema_decay == 0  # asked: off
    old = RunConfig.make(arch="sanet+").to_dict()
    del old["train"]["ema_decay"]  # a run config written before the switch: trained without
    assert RunConfig.from_dict(old).train.ema_decay == 0


class _Worsening(Callback):
    """Makes the monitored validation score fall every epoch, so the best epoch is the first."""

    def on_train_epoch_end(self, trainer, pl_module):  # before the checkpoints read it
        trainer.callback_metrics["val/acc_mean"] = torch.tensor(1.0 - 0.1 * trainer.current_epoch)


def test_resume_with_validation_continues_from_the_last_epoch_not_the_best(
    synthetic_dataset, tmp_path
):
    class Count(Callback):
        def __init__(self):
            self.epochs = []

        def on_train_epoch_start(self, trainer, pl_module):
            self.epochs.append(trainer.current_epoch)

    run = tiny_run(epochs=3)
    cache = SampleCache(build_cache(synthetic_dataset, run.sample, progress=False))
    idx = np.arange(len(cache))
    train, val = idx[: len(idx) // 2], idx[len(idx) // 2 :]
    out = tmp_path / "r"
    first = fit(
        cache, train, val, run, out, progress=False, callbacks=[_Worsening(), _Interrupt(after=1)]
    )
    assert first.epochs_run == 2
    assert load_tree(out / "checkpoints" / "best.ckpt")["epoch"] == 0
    assert load_tree(out / "checkpoints" / "last.ckpt")["epoch"] == 1  # not the best epoch's
    count = Count()
    res = fit(
        cache, train, val, run, out, resume=True, progress=False, callbacks=[_Worsening(), count]
    )
    assert count.epochs == [2]  # only the missing epoch ran
    assert res.epochs_run == 3
    assert load_tree(out / "checkpoints" / "best.ckpt")["epoch"] == 0
    assert load_tree(out / "checkpoints" / "last.ckpt")["epoch"] == 2


def test_cross_validation_with_detected_boxes_counts_misses(synthetic_dataset, tmp_path):
    run = tiny_run(epochs=1)
    run = RunConfig.make(
        frame_size=(48, 64), crop_size=(30, 45), boxes="mog2", epochs=1, batch_size=16, patience=0
    )
    run.model.fc_dim, run.model.filters = 32, 8
    cross_validate(synthetic_dataset, run, tmp_path / "cv", folds=2, progress=False)
    cv = json.loads((tmp_path / "cv" / "cv.json").read_text())
    assert cv["config"]["run"]["sample"]["boxes"] == "mog2" and cv["summary_end_to_end"]
    for f in cv["folds"]:
        assert 0 < f["test_samples"] <= f["gt_test_samples"]
        for h, a in f["accuracy"].items():
            assert np.isclose(
                f["accuracy_end_to_end"][h], a * f["test_samples"] / f["gt_test_samples"]
            )
