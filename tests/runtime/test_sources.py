"""Recorded sources and camera calibration: folders, episodes, data sets, calibration files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sanet.data.format import DataFormatError, Episode
from sanet.runtime.sources import open_source, read_calibration

POSE = [[0, 0, 1, 2.0], [-1, 0, 0, 0.5], [0, -1, 0, 0.8], [0, 0, 0, 1]]


def test_calibration_from_a_camera_json_or_a_pose_plus_live_intrinsics(episode, tmp_path):
    full = read_calibration(episode / "camera.json")
    assert full == Episode(episode).camera
    pose_only = tmp_path / "cal.json"
    pose_only.write_text(json.dumps({"T_world_camera": POSE, "observer_cell": [1, 2]}))
    k = {"width": 640, "height": 480, "fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5}
    cam = read_calibration(pose_only, k)  # as the ROS node builds it from camera_info
    assert (cam.width, cam.fx, cam.observer_cell) == (640, 525.0, [1, 2])
    np.testing.assert_array_equal(cam.T_world_camera, POSE)
    with pytest.raises(DataFormatError, match="no intrinsics"):
        read_calibration(pose_only)
    (tmp_path / "bad.json").write_text(json.dumps({"T_world_camera": [[1, 0], [0, 1]], **k}))
    with pytest.raises(DataFormatError, match="T_world_camera must be 4x4"):
        read_calibration(tmp_path / "bad.json")
    (tmp_path / "none.json").write_text("[]")
    with pytest.raises(DataFormatError, match="expected a JSON object with T_world_camera"):
        read_calibration(tmp_path / "none.json")


def test_sources_carry_their_camera_background_and_times(synthetic_dataset, episode, frames):
    (rec,) = open_source(frames)
    assert rec.camera is None and rec.background is not None and len(rec) == 14
    assert rec.stamps[3] == pytest.approx(3 / 30)  # index / fps, 30 Hz by default
    (frames / "camera.json").write_text((episode / "camera.json").read_text())
    (rec,) = open_source(frames, fps=10)
    assert rec.camera == Episode(episode).camera and rec.stamps[3] == pytest.approx(0.3)
    (ep,) = open_source(episode)
    assert ep.name == "ep_00000" and ep.camera == Episode(episode).camera
    assert ep.stamps == pytest.approx([0.1 * t for t in range(14)])  # labels.csv times
    assert [r.name for r in open_source(synthetic_dataset)] == [f"ep_0000{i}" for i in range(6)]
    with pytest.raises(ValueError, match=r"no episodes \['ep_9'\]"):
        open_source(synthetic_dataset, episodes=["ep_9"])


def test_a_folder_without_background_gets_the_frames_median_in_millimetres(
    tiny_model, episode, tmp_path
):
    from sanet.runtime.pipeline import predict_folder

    from .helpers import frame_folder

    folder = frame_folder(episode, tmp_path / "raw", background=False)
    (rec,) = open_source(folder)
    rgb, depth = rec.background
    want = Episode(episode).depth_mm(0)
    assert depth.dtype == np.uint16 and rgb.dtype == np.uint8  # the frames' own units
    assert abs(float(np.median(depth[depth > 0])) - float(np.median(want[want > 0]))) < 50
    rows = predict_folder(tiny_model, folder)  # runs, where the median once read as metres
    assert len({r["frame"] for r in rows}) == len(rec)
