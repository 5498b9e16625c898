"""The CV engine: splits, per-fold accumulation, pinned configuration, scores and the report."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sanet.data.dataset import SampleCache, build_cache
from sanet.tasks import PATROL
from sanet.training.config import RunConfig
from sanet.training.cv import (
    FoldOutput,
    cross_validate,
    plan_folds,
    run_cv,
    stratified_sample_folds,
)
from sanet.training.live import LiveConfig
from sanet.training.metrics import score
from sanet.training.report import write_cv_outputs


def tiny_run(**train):
    run = RunConfig.make(
        frame_size=(48, 64), crop_size=(30, 45), epochs=1, batch_size=16, patience=0, **train
    )
    run.model.fc_dim, run.model.filters = 32, 8
    return run


class Majority:
    """A method without learning: the most frequent training class of every head."""

    label = "majority"

    def config(self):
        return {"method": "majority"}

    def run_fold(self, cache, fold, out_dir):
        labels = {}
        for h in cache.heads:
            y = cache.targets(h)
            labels[h] = np.full(len(fold.test), np.bincount(y[fold.train]).argmax())
        return FoldOutput(labels=labels, info={"epochs_run": 0})


@pytest.fixture(scope="module")
def cache(synthetic_dataset):
    return SampleCache(build_cache(synthetic_dataset, tiny_run().sample, progress=False))


def test_splits_cover_every_sample_once_and_keep_test_out_of_training(synthetic_dataset, cache):
    for split, k in (("episode", 3), ("frame", 3), ("vantage", 2)):
        folds = plan_folds(synthetic_dataset, cache, split, 3, seed=0, val_fraction=0.2)
        assert len(folds) == k, split
        tested = np.sort(np.concatenate([f.test for f in folds]))
        assert np.array_equal(tested, np.arange(len(cache))), split
        for f in folds:
            assert not set(f.test) & (set(f.train) | set(f.val)), split
            assert len(f.val) > 0 and not set(f.val) & set(f.train), split
            if split != "frame":  # episodes never straddle train and test
                assert not set(f.test_episodes) & set(f.train_episodes + f.val_episodes)
    vantage = plan_folds(synthetic_dataset, cache, "vantage", 3, 0, 0.2)
    assert [f.name for f in vantage] == ["vantage v0", "vantage v1"]
    with pytest.raises(ValueError, match="appearance"):
        plan_folds(synthetic_dataset, cache, "appearance", 3, 0, 0.2)


def test_frame_folds_are_stratified():
    strata = np.repeat([0, 1, 2], [30, 9, 3])
    folds = stratified_sample_folds(strata, 3, seed=1)
    for f in folds:
        assert list(np.bincount(strata[f], minlength=3)) == [10, 3, 1]


def test_folds_accumulate_per_fold_and_a_different_config_is_refused(
    synthetic_dataset, cache, tmp_path
):
    folds = plan_folds(synthetic_dataset, cache, "episode", 3, 0, 0.2)
    out = tmp_path / "cv"
    res = run_cv(synthetic_dataset, cache, Majority(), folds, out, only_folds=[1])
    assert [f["fold"] for f in res.folds] == [1] and res.missing == [0, 2]
    before = (out / "fold1" / "result.json").read_bytes()
    res = run_cv(synthetic_dataset, cache, Majority(), folds, out, only_folds=[0, 2])
    assert [f["fold"] for f in res.folds] == [0, 1, 2] and res.missing == []
    assert (out / "fold1" / "result.json").read_bytes() == before  # not redone
    with pytest.raises(ValueError, match="this split has folds"):
        run_cv(synthetic_dataset, cache, Majority(), folds, out, only_folds=[5])
    other = plan_folds(synthetic_dataset, cache, "episode", 2, 0, 0.2)
    with pytest.raises(ValueError, match="another fold_indices"):
        run_cv(synthetic_dataset, cache, Majority(), other, out)
    cv = json.loads((out / "cv.json").read_text())
    assert cv["summary"]["action"]["folds"] == 3 and cv["missing_folds"] == []


def test_no_answer_is_wrong_and_balanced_accuracy_is_mean_recall():
    y = {"action": np.array([0, 0, 0, 1])}
    s = score(PATROL, y, {"action": np.array([0, 0, -1, 0])}, ["action"])["action"]
    assert s.accuracy == 0.5 and s.recall[:2] == [2 / 3, 0.0] and np.isclose(s.balanced, 1 / 3)
    assert np.array(s.confusion).shape == (4, 4)


def test_sanet_cv_report_has_balanced_decoded_recall_curves_and_live(synthetic_dataset, tmp_path):
    res = cross_validate(
        synthetic_dataset, tiny_run(), tmp_path / "cv", folds=3, progress=False, live=LiveConfig()
    )
    assert set(res.summary) >= {"X", "Y", "theta", "action"}
    assert set(res.summary_decoded) == {"viterbi", "posterior", "online"}
    cv = json.loads((tmp_path / "cv" / "cv.json").read_text())
    assert set(cv["summary_balanced"]) >= {"X", "theta", "action"}
    assert cv["folds"][0]["info"]["curves"]["epoch"] == [0]
    report = write_cv_outputs(cv, PATROL, tmp_path / "cv").read_text()
    assert "SA-Net (paper, physical, frame split)" in report and "98.85" in report
    assert "balanced accuracy" in report and "decoded (viterbi)" in report
    assert "decoded (posterior)" in report
    assert "Per-class recall" in report and "forward" in report
    assert set(cv["summary_segments"]) == {"raw", "viterbi", "posterior", "online"}
    seg = cv["folds"][0]["segments"]["posterior"]
    assert set(seg) == {"edit", "tolerant", "f1@10", "f1@25", "f1@50", "segments"}
    assert 0 <= cv["summary_segments"]["raw"]["edit"]["mean"] <= 100
    assert "Action segments" in report and "| posterior |" in report
    assert (tmp_path / "cv" / "curves.png").stat().st_size > 1000
    assert (tmp_path / "cv" / "fold0" / "model" / "decoder.json").exists()
    live = cv["summary_live"]  # every fold's held-out episodes streamed and scored
    assert live["folds"] == 3 and live["robot_frames"] == sum(
        f["test_samples"] for f in cv["folds"]
    )
    assert 0 < live["recall"] <= 1 and set(live["decoded"]["accuracy"]) == set(HEADS4)
    assert "live (mog2, tracker, online decoder; misses wrong): accuracy" in report
    assert "Live, end to end" in report and "| action | live |" in report


HEADS4 = ("X", "Y", "theta", "action")


def test_recall_table_gives_each_class_its_held_out_samples():
    from sanet.training.report import recall_table

    def fold(confusion):  # rows: true class; the action head only
        c = np.asarray(confusion)
        with np.errstate(invalid="ignore"):
            recall = (np.diag(c) / c.sum(1)).tolist()
        return {"scores": {"action": {"confusion": c.tolist(), "recall": recall}}}

    folds = [
        fold([[8, 0, 0, 0], [1, 1, 0, 0], [0, 0, 2, 0], [0, 0, 0, 0]]),
        fold([[9, 1, 0, 0], [0, 0, 0, 0], [0, 0, 1, 1], [0, 0, 0, 1]]),
    ]
    table = recall_table(folds, PATROL)
    # turn_right was held out once (in fold 1): its recall rests on that one sample
    assert "| action | samples | forward 18, stop 2, turn_left 4, turn_right 1 |" in table
    assert "| action | raw | forward 95, stop 50, turn_left 75, turn_right 100 |" in table


def _cv_fold(args):
    """One fold of a CV in its own process, as a job scheduler would run it."""
    root, out, fold = args
    cross_validate(root, tiny_run(), out, folds=3, progress=False, only_folds=[fold])


def _scores(cv: dict) -> dict:
    """What a CV measured, without its timings and paths."""
    keys = ("summary", "summary_balanced", "summary_decoded", "summary_decoded_balanced")
    folds = [
        {k: f[k] for k in ("fold", "test_episodes", "scores", "decoded", "segments")}
        for f in cv["folds"]
    ]
    return {"folds": folds, **{k: cv[k] for k in keys}}


@pytest.mark.slow
def test_folds_run_as_separate_processes_gather_into_one_runs_cv(synthetic_dataset, tmp_path):
    import multiprocessing

    one = cross_validate(synthetic_dataset, tiny_run(), tmp_path / "one", folds=3, progress=False)
    split = tmp_path / "split"
    ctx = multiprocessing.get_context("spawn")  # fresh interpreters, like separate jobs
    with ctx.Pool(2) as pool:
        pool.map(_cv_fold, [(synthetic_dataset, split, k) for k in range(3)])
    gathered = cross_validate(synthetic_dataset, tiny_run(), split, folds=3, progress=False)
    assert gathered.missing == [] and one.missing == []
    a = json.loads(one.path.read_text())
    b = json.loads(gathered.path.read_text())
    assert _scores(a) == _scores(b)
