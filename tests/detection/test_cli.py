import json

import pytest

from sanet.cli.main import main


def test_detector_evaluate_gt_and_mog2(synthetic_dataset, capsys):
    assert main(["detector", "evaluate", str(synthetic_dataset), "--detector", "gt", "--json"]) == 0
    gt = json.loads(capsys.readouterr().out)
    assert gt["ap50"] == 1.0 and gt["mean_iou"] == 1.0 and gt["episodes"] == 6
    assert (
        main(["detector", "evaluate", str(synthetic_dataset), "--detector", "mog2", "--json"]) == 0
    )
    m = json.loads(capsys.readouterr().out)
    assert 0.0 <= m["ap50"] <= 1.0 and m["ms_per_frame"] > 0


@pytest.mark.slow
def test_detector_train_then_evaluate_on_held_out_episodes(synthetic_dataset, tmp_path, capsys):
    out = tmp_path / "det"
    args = ["detector", "train", str(synthetic_dataset), "--out", str(out)]
    args += ["--epochs", "1", "--max-images", "4", "--batch-size", "2", "--threads", "1"]
    assert main(args) == 0
    assert "ap50" in capsys.readouterr().out and (out / "model.safetensors").is_file()
    assert (
        main(["detector", "evaluate", str(synthetic_dataset), "--detector", str(out), "--json"])
        == 0
    )
    m = json.loads(capsys.readouterr().out)
    held = json.loads((out / "config.json").read_text())["extra"]["heldout_episodes"]
    assert m["episodes"] == len(held) == 2  # auto: the checkpoint's held-out episodes


def test_detector_evaluate_reports_a_bad_detector_path(synthetic_dataset, capsys):
    rc = main(["detector", "evaluate", str(synthetic_dataset), "--detector", "/nonexistent"])
    assert rc == 2 and "not 'gt', 'mog2'" in capsys.readouterr().err
