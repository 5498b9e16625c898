import csv
import json

import numpy as np
import pytest

from sanet.cli.main import main
from sanet.tasks import PATROL


def test_inspect_summary_and_sheet(synthetic_dataset, tmp_path, capsys):
    sheet = tmp_path / "sheet.png"
    assert main(["inspect", str(synthetic_dataset), "--sheet", str(sheet), "--frames", "4"]) == 0
    out = capsys.readouterr().out
    assert "6 episodes" in out and "action:" in out and "v0 x3" in out
    from PIL import Image

    assert Image.open(sheet).size[0] == 4 * 320


def test_inspect_missing_dir_is_a_clear_error(tmp_path, capsys):
    assert main(["inspect", str(tmp_path / "nope")]) == 2
    assert "no such data set directory" in capsys.readouterr().err


@pytest.mark.slow
def test_train_evaluate_predict(synthetic_dataset, tmp_path, capsys, monkeypatch):
    import sanet.cli.common as common

    monkeypatch.setitem(common.SIZES, "quick", ((48, 64), (30, 45)))
    run = tmp_path / "run"
    train = ["train", str(synthetic_dataset), "--out", str(run)]
    assert main([*train, "--size", "quick", "--epochs", "1", "--no-progress"]) == 0
    assert "trained 1 epochs" in capsys.readouterr().out
    assert (
        main(
            ["evaluate", str(run / "model"), str(synthetic_dataset), "--out", str(tmp_path / "ev")]
        )
        == 0
    )
    ev = json.loads((tmp_path / "ev" / "evaluation.json").read_text())
    assert ev["samples"] == 144 and set(ev["accuracy"]) >= {"X", "Y", "theta", "action"}
    assert set(ev["balanced"]) >= {"X", "theta", "action"} and ev["decode"] == "posterior"
    assert set(ev["decoded"]) == {"X", "Y", "theta", "action"}
    out = capsys.readouterr().out
    assert "posterior:" in out and "action segments (posterior): edit" in out
    assert set(ev["segments"]) == {"raw", "posterior"} and ev["decoder_settings"] == {}
    ev2 = ["evaluate", str(run / "model"), str(synthetic_dataset), "--decoder-set"]
    assert main([*ev2, "evidence_power=1", "--out", str(tmp_path / "ev2")]) == 0
    ev = json.loads((tmp_path / "ev2" / "evaluation.json").read_text())
    assert ev["decoder_settings"] == {"evidence_power": 1}
    assert main([*ev2, "max_dwell=2"]) != 0
    assert "max_dwell" in capsys.readouterr().err
    pred = tmp_path / "p.jsonl"
    assert main(["predict", str(run / "model"), str(synthetic_dataset), "--out", str(pred)]) == 0
    lines = [json.loads(x) for x in pred.read_text().splitlines()]
    assert len(lines) == 144 and lines[0]["action"] in (
        "forward",
        "stop",
        "turn_left",
        "turn_right",
    )
    assert np.isclose(sum(lines[0]["probs_action"]), 1.0, atol=1e-4)
    assert lines[0]["action_decoded"] in PATROL.actions and "X_decoded" in lines[0]


def test_sanet_plus_trains_and_predicts(synthetic_dataset, tmp_path, monkeypatch):
    import sanet.cli.common as common

    monkeypatch.setitem(common.SIZES, "quick", ((48, 64), (30, 45)))
    run = tmp_path / "plus"
    argv = [
        "train",
        str(synthetic_dataset),
        "--out",
        str(run),
        "--size",
        "quick",
        "--epochs",
        "1",
        "--arch",
        "sanet+",
        "--plus",
        "geo_dim=8",
        "--no-progress",
    ]
    assert main(argv) == 0
    cfg = json.loads((run / "model" / "config.json").read_text())
    assert cfg["model"]["plus"]["geo_dim"] == 8 and cfg["extra"]["run"]["sample"]["calibrated"]
    pred = tmp_path / "p.csv"
    assert main(["predict", str(run / "model"), str(synthetic_dataset), "--out", str(pred)]) == 0
    header = pred.read_text().splitlines()[0].split(",")
    assert "theta_decoded" in header
    # each expert's pose and velocity, smoothed over its track, beside the classes; an
    # export of the predictions carries them as its continuous columns
    assert {"pose_x", "pose_y", "pose_yaw", "pose_sigma_xy", "velocity_v"} <= set(header)
    with pred.open() as f:
        rows = list(csv.DictReader(f))
    assert all(abs(float(r["pose_yaw"])) <= np.pi for r in rows)
    out = tmp_path / "t.jsonl"
    argv = ["export", str(pred), "--data", str(synthetic_dataset), "--format", "jsonl"]
    assert main([*argv, "--out", str(out)]) == 0
    step = json.loads(out.read_text().splitlines()[0])["steps"][0]
    assert len(step["pose"]) == 3 and len(step["velocity"]) == 2
    assert main([*argv[:3], str(tmp_path / "bad"), *argv[4:], "--plus", "wings=2"]) == 2
    assert not (tmp_path / "bad").exists()


@pytest.mark.parametrize("argv", [["train", "x"], ["cv", "x", "--out", "o", "--ablation", "bogus"]])
def test_bad_arguments_exit_nonzero(argv):
    assert main(argv) == 2  # argparse's usage error, returned rather than raised


@pytest.mark.slow
def test_predict_on_a_folder_of_raw_frames(
    synthetic_dataset, trained_tiny_model, lab_frames, capsys
):
    import shutil

    model, folder = str(trained_tiny_model), lab_frames
    out = folder.parent / "p.jsonl"
    # the default (sanet+) model is calibrated: without the camera it refuses, naming the fix
    assert main(["predict", model, str(folder), "--out", str(out)]) == 2
    assert "camera.json or --calibration" in capsys.readouterr().err and not out.exists()
    shutil.copy(synthetic_dataset / "episodes" / "ep_00000" / "camera.json", folder)
    assert main(["predict", model, str(folder), "--out", str(out)]) == 0
    rows = [json.loads(x) for x in out.read_text().splitlines()]
    assert {r["frame"] for r in rows} == set(range(14))  # every frame has a row
    assert all(not r["found"] for r in rows if r["frame"] < 2)  # no 3-frame sequence yet
    found = [r for r in rows if r["found"]]
    assert found and all(
        r["action"] in ("forward", "stop", "turn_left", "turn_right") for r in found
    )
    # every 2nd frame: rows keep the folder's frame numbers, the first two have no sequence
    assert main(["predict", model, str(folder), "--out", str(out), "--every", "2"]) == 0
    rows = [json.loads(x) for x in out.read_text().splitlines()]
    assert {r["frame"] for r in rows} == set(range(0, 14, 2))
    assert all(not r["found"] for r in rows if r["frame"] < 4)
    (folder / "depth" / "000003.png").unlink()
    assert main(["predict", model, str(folder), "--out", str(out)]) == 2
    assert "same file names" in capsys.readouterr().err


def test_generate_overrides_parse_and_reject_unknown_keys(tmp_path, capsys):
    from sanet.cli.generate import parse_overrides

    assert parse_overrides(
        ["vantages=west_end,east_end", "camera_jitter=0.1", "marker_rgb=[1, 0, 0]"]
    ) == {"vantages": ["west_end", "east_end"], "camera_jitter": 0.1, "marker_rgb": [1, 0, 0]}
    assert main(["generate", "patrol", "--out", str(tmp_path / "g"), "--set", "bogus=1"]) == 2
    assert "unknown option(s) ['bogus']" in capsys.readouterr().err
    assert not (tmp_path / "g").exists()
