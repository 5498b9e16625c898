"""Offline paths: ``sanet stream`` on folders, episodes and data sets; ``predict`` through the runtime."""

from __future__ import annotations

import json

import cv2

from sanet.cli.main import main
from sanet.runtime.schema import check_record


def read_jsonl(path):
    return [json.loads(x) for x in path.read_text().splitlines()]


def test_stream_a_folder_to_jsonl_and_video(tiny_model, frames, tmp_path, capsys):
    out, video = tmp_path / "r.jsonl", tmp_path / "r.mp4"
    assert (
        main(["stream", str(tiny_model), str(frames), "--out", str(out), "--video", str(video)])
        == 0
    )
    assert "14 frames, 12 with experts (24 expert results)" in capsys.readouterr().out
    lines = read_jsonl(out)
    for r in lines:
        check_record(r)
    assert [r["frame"] for r in lines[:4]] == [0, 1, 2, 2] and lines[0]["reason"] == "history"
    assert lines[2]["stamp"] == round(2 / 30, 6)  # a folder's frames are stamped index / fps
    cap = cv2.VideoCapture(str(video))
    assert (
        int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 14
        and int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)) == 64
    )
    cap.release()
    # predict FRAMES goes through the same runtime: the same labels, frame by frame
    pred = tmp_path / "p.jsonl"
    assert main(["predict", str(tiny_model), str(frames), "--out", str(pred)]) == 0
    rows = [r for r in read_jsonl(pred) if r["found"]]
    found = [r for r in lines if r["found"]]
    assert [(r["frame"], r["track_id"], r["action"], r["X"]) for r in rows] == [
        (r["frame"], r["track_id"], r["heads"]["action"]["label"], r["heads"]["X"]["label"])
        for r in found
    ]


def test_stream_episodes_of_a_data_set_with_their_cameras(tiny_model, synthetic_dataset, tmp_path):
    out = tmp_path / "r.jsonl"
    argv = [
        "stream",
        str(tiny_model),
        str(synthetic_dataset),
        "--out",
        str(out),
        "--every",
        "2",
        "--episode",
        "ep_00001",
        "--episode",
        "ep_00003",
        "--eager",
    ]
    assert main(argv) == 0
    lines = read_jsonl(out)
    assert {r["source"] for r in lines} == {"ep_00001", "ep_00003"}
    assert {r["frame"] for r in lines} == set(range(0, 14, 2))
    assert lines[0]["stamp"] == 0.0 and [r["stamp"] for r in lines if r["frame"] == 2][0] == 0.2


def test_existing_results_are_never_lost(tiny_model, frames, tmp_path, capsys):
    out = tmp_path / "r.jsonl"
    out.write_text("earlier results\n")
    assert main(["stream", str(tiny_model), str(frames), "--out", str(out)]) == 2
    assert "already exists; pass --overwrite" in capsys.readouterr().err
    (frames / "rgb" / "000005.png").write_bytes(b"not a png")
    assert main(["stream", str(tiny_model), str(frames), "--out", str(out), "--overwrite"]) == 2
    err = capsys.readouterr().err
    assert "000005.png: missing or not a readable PNG" in err and "r.jsonl.partial" in err
    assert out.read_text() == "earlier results\n"  # untouched by the failed run
    partial = read_jsonl(tmp_path / "r.jsonl.partial")
    assert max(r["frame"] for r in partial) == 4  # the frames before the bad one are kept


def test_bad_sources_and_models_are_clear_errors(tiny_model, frames, tmp_path, capsys):
    out = str(tmp_path / "r.jsonl")
    cases = {
        str(tmp_path / "x.mcap"): "bags and MCAP files are not readable yet",
        str(tmp_path / "nope"): "no such frame folder, episode or data set",
    }
    for src, message in cases.items():
        assert main(["stream", str(tiny_model), src, "--out", out]) == 2
        assert message in capsys.readouterr().err
    assert main(["stream", str(frames), str(frames), "--out", out]) == 2
    assert "checkpoint file missing" in capsys.readouterr().err
    cal = tmp_path / "cal.json"
    cal.write_text(json.dumps({"T_world_camera": [[1, 0, 0, 0]] * 4}))
    argv = ["stream", str(tiny_model), str(frames), "--out", out, "--calibration", str(cal)]
    assert main(argv) == 2
    assert "has T_world_camera but no intrinsics" in capsys.readouterr().err


def test_realtime_paces_a_folder_at_its_frame_rate(tiny_model, frames, tmp_path, capsys):
    import time

    out = tmp_path / "r.jsonl"
    t0 = time.perf_counter()
    argv = ["stream", str(tiny_model), str(frames), "--out", str(out), "--realtime", "--fps", "20"]
    assert main(argv) == 0
    assert time.perf_counter() - t0 >= 13 / 20  # 14 frames at 20 Hz take 0.65 s at least
    assert "paced at the recorded rate" in capsys.readouterr().out
