"""Run folders: the claim rules, the resume check, the log kept across a resume."""

import json

import pytest

from sanet.training.checkpoint_io import load_tree, recover_tree, save_tree
from sanet.training.config import RunConfig
from sanet.training.outdir import (
    RUN_FILE,
    claim_run_dir,
    differences,
    finished_folds,
    preserved_log,
    run_dir,
    run_identity,
)

RUN = RunConfig.make(frame_size=(48, 64), crop_size=(30, 45), epochs=2)


@pytest.fixture
def ident(synthetic_dataset):
    return run_identity("train", synthetic_dataset, RUN)


def test_new_and_empty_folders_are_claimed(ident, tmp_path):
    claim_run_dir(tmp_path / "new", ident)
    assert json.loads((tmp_path / "new" / RUN_FILE).read_text())["kind"] == "train"
    (tmp_path / "empty").mkdir()
    claim_run_dir(tmp_path / "empty", ident)  # an empty folder is as good as none
    claim_run_dir(tmp_path / "empty", ident)  # ... and so is one holding only its marker


def test_own_run_needs_resume_and_the_same_settings(ident, synthetic_dataset, tmp_path):
    out = claim_run_dir(tmp_path / "r", ident)
    (out / "checkpoints").mkdir()
    with pytest.raises(FileExistsError, match="--resume to continue it"):
        claim_run_dir(out, ident)
    claim_run_dir(out, ident, resume=True)
    threads = RunConfig.make(frame_size=(48, 64), crop_size=(30, 45), epochs=2, threads=3)
    claim_run_dir(out, run_identity("train", synthetic_dataset, threads), resume=True)
    more = RunConfig.make(frame_size=(48, 64), crop_size=(30, 45), epochs=5)
    with pytest.raises(ValueError, match=r"train\.epochs: 2 in the run, 5 given.*schedule"):
        claim_run_dir(out, run_identity("train", synthetic_dataset, more), resume=True)
    with pytest.raises(FileExistsError, match="not a cv run"):
        claim_run_dir(out, {**ident, "kind": "cv"}, resume=True)


def test_force_removes_only_the_runs_own_files(ident, tmp_path):
    out = claim_run_dir(tmp_path / "r", ident)
    for d in ("checkpoints", "logs", "model"):
        (out / d).mkdir()
        (out / d / "x").write_text("old")
    (out / "mine.txt").write_text("keep")
    claim_run_dir(out, ident, force=True)
    assert sorted(p.name for p in out.iterdir()) == ["mine.txt", RUN_FILE]


def test_foreign_and_file_outputs_are_refused(ident, tmp_path):
    (tmp_path / "f").mkdir()
    (tmp_path / "f" / "data.csv").write_text("x")
    with pytest.raises(FileExistsError, match="holds no sanet train run"):
        claim_run_dir(tmp_path / "f", ident, resume=True)
    (tmp_path / "file").write_text("x")
    with pytest.raises(FileExistsError, match="not a directory"):
        claim_run_dir(tmp_path / "file", ident)


def test_a_run_that_fails_before_writing_gives_its_claim_back(ident, tmp_path):
    with pytest.raises(RuntimeError), run_dir(tmp_path / "r", ident):
        raise RuntimeError("bad data")
    assert not (tmp_path / "r").exists()
    with pytest.raises(RuntimeError), run_dir(tmp_path / "r", ident) as out:
        (out / "logs").mkdir()  # it wrote something: that stays, with the claim
        raise RuntimeError("interrupted")
    assert (tmp_path / "r" / RUN_FILE).exists()


def test_differences_name_data_folds_and_fields(ident):
    other = {**ident, "data_fingerprint": "f" * 16, "folds": 3}
    text = "; ".join(differences({**ident, "folds": 5}, other))
    assert "data set changed" in text and "--folds 3 given, the run has 5 folds" in text
    assert differences(ident, ident) == []


def test_preserved_log_keeps_rows_before_the_resumed_epoch(tmp_path):
    log = tmp_path / "metrics.csv"
    log.write_text("epoch,step,train/loss\n0,2,1.5\n1,4,1.2\n2,6,1.1\n")
    with preserved_log(log):
        assert not log.exists()  # Lightning would delete it here
        log.write_text("epoch,step,train/loss,val/acc\n2,6,1.0,0.5\n3,8,0.9,0.6\n")
    rows = log.read_text().splitlines()
    assert rows[0] == "epoch,step,train/loss,val/acc"
    assert rows[1:] == ["0,2,1.5,", "1,4,1.2,", "2,6,1.0,0.5", "3,8,0.9,0.6"]
    assert not log.with_name("metrics.csv.before-resume").exists()


def test_preserved_log_survives_a_kill_during_the_resume(tmp_path):
    log = tmp_path / "metrics.csv"
    kept = tmp_path / "metrics.csv.before-resume"
    kept.write_text("epoch,loss\n0,1.5\n1,1.2\n")  # left by a resume killed ...
    log.write_text("epoch,loss\n1,1.25\n2,1.1\n")  # ... after it had logged these
    with preserved_log(log):
        log.write_text("epoch,loss\n3,0.9\n")
    assert log.read_text().splitlines() == ["epoch,loss", "0,1.5", "1,1.25", "2,1.1", "3,0.9"]
    with preserved_log(log):
        pass  # a resume that fails before logging keeps everything
    assert log.read_text().splitlines()[-1] == "3,0.9"


def test_checkpoint_replaced_by_rename_and_recovered(tmp_path):
    path = tmp_path / "last.ckpt"
    save_tree({"epoch": 1}, path)
    save_tree({"epoch": 2}, path)
    assert load_tree(path)["epoch"] == 2 and not path.with_name("last.ckpt.old").exists()
    path.rename(path.with_name("last.ckpt.old"))  # killed between the two renames
    assert recover_tree(path) and load_tree(path)["epoch"] == 2
    assert not recover_tree(path)


def test_finished_folds(tmp_path):
    (tmp_path / "fold1").mkdir()
    (tmp_path / "fold1" / "result.json").write_bytes(b"{}")
    (tmp_path / "fold0").mkdir()  # started, not finished
    (tmp_path / "fold0" / "test_predictions.npz").write_bytes(b"")
    assert finished_folds(tmp_path) == [1]


def test_a_run_from_before_a_setting_existed_continues_at_its_legacy_value(
    synthetic_dataset, tmp_path
):
    run = RunConfig.make(frame_size=(48, 64), crop_size=(30, 45), plus={"moving_head": False})
    ident = run_identity("train", synthetic_dataset, run)
    out = claim_run_dir(tmp_path / "r", ident)
    (out / "checkpoints").mkdir()
    recorded = json.loads((out / RUN_FILE).read_text())
    del recorded["run"]["model"]["plus"]["moving_head"]  # written before the switch existed
    (out / RUN_FILE).write_text(json.dumps(recorded))
    claim_run_dir(out, ident, resume=True)  # its legacy value (off) is the one asked for
    del recorded["run"]["model"]["plus"]["keypoint_film"]  # legacy off, today's default on
    (out / RUN_FILE).write_text(json.dumps(recorded))
    with pytest.raises(ValueError, match=r"model\.plus\.keypoint_film: False in the run, True"):
        claim_run_dir(out, ident, resume=True)
