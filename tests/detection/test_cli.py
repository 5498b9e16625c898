import json

import pytest

from sanet.cli.main import main


def test_detector_evaluate_gt_and_mog2(synthetic_dataset, capsys):
    ds = str(synthetic_dataset)
    args = ["detector", "evaluate", ds, "--detector", "gt", "mog2", "--threads", "1"]
    assert main([*args, "--distractors", ds, "--json"]) == 0
    gt, mog2 = json.loads(capsys.readouterr().out)
    assert gt["ap50"] == 1.0 and gt["mean_iou"] == 1.0 and gt["episodes"] == 6
    assert gt["ap50_under30"] == 1.0 and gt["fp_per_frame_typical"] == 0.0
    assert 0.0 <= mog2["ap50"] <= 1.0 and mog2["ms_eager"] > 0
    assert main(args) == 0
    table = capsys.readouterr().out.splitlines()
    assert table[0].startswith("| detector | AP50 | AP50 under30 | AP50 30to60 | AP50 over60 |")
    assert [line.split(" | ")[0] for line in table[2:]] == ["| gt", "| mog2"]


@pytest.mark.slow
def test_detector_train_then_evaluate_on_held_out_episodes(synthetic_dataset, tmp_path, capsys):
    out = tmp_path / "det"
    args = [
        "detector",
        "train",
        str(synthetic_dataset),
        "--out",
        str(out),
        "--epochs",
        "1",
        "--max-images",
        "4",
        "--batch-size",
        "2",
        "--threads",
        "1",
        "--onnx",
    ]
    assert main(args) == 0
    assert "ap50" in capsys.readouterr().out and (out / "model.onnx").is_file()
    args = ["detector", "evaluate", str(synthetic_dataset), "--detector", str(out), "--json"]
    assert main([*args, "--threads", "1", "--timing-frames", "4"]) == 0
    (m,) = json.loads(capsys.readouterr().out)
    held = json.loads((out / "config.json").read_text())["extra"]["heldout_episodes"]
    assert m["episodes"] == len(held) == 2  # auto: the checkpoint's held-out episodes
    assert m["ms_eager"] > 0 and m["ms_onnx"] > 0


def test_detector_evaluate_reports_a_bad_detector_path(synthetic_dataset, capsys):
    rc = main(["detector", "evaluate", str(synthetic_dataset), "--detector", "/nonexistent"])
    assert rc == 2 and "not 'gt', 'mog2'" in capsys.readouterr().err
