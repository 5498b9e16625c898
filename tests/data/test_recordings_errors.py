"""Bad recordings: each gives a clear error (or warning) naming the topic or file, and never a
half-written data set (no output folder, no scratch folder, an appended-to set untouched)."""

from __future__ import annotations

import hashlib
import json
import os

import cv2
import numpy as np
import pytest

from sanet.data.format import DataFormatError, Episode
from sanet.data.recordings.bagwriter import BagLayout, RecordingWriter, write_episode_bag
from sanet.data.recordings.importer import ImportConfig, import_recording

from .recording_helpers import BASE_NS, bag_target, corridor_camera, layout_storage

RGB, DEPTH = "/camera/rgb/image_raw", "/camera/depth_registered/image_raw"


def _cfg(poses=("/robot0/pose",), **kw) -> ImportConfig:
    return ImportConfig(rgb=kw.pop("rgb", RGB), depth=DEPTH, poses=poses, **kw)


def _nothing_written(tmp_path, out) -> None:
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if ".import-" in p.name], "scratch folder left"


def _write(
    path,
    layout=None,
    frames=6,
    size=(32, 24),
    stamps=None,
    recv=None,
    depth_size=None,
    pose_stamps=None,
    corrupt_rgb=None,
    nan_pose=None,
):
    """A small recording with one robot (PoseStamped) and knobs for what can go wrong."""
    lay = layout or BagLayout(pose_kinds=("pose",))
    cam = corridor_camera(*size)
    stamps = np.arange(frames) / 3.0 if stamps is None else np.asarray(stamps)
    pose_stamps = stamps if pose_stamps is None else np.asarray(pose_stamps)
    w, h = size
    dw, dh = depth_size or size
    with RecordingWriter(path, lay, cam) as wr:
        for i, t in enumerate(stamps):
            rgb = np.full((h, w, 3), 20 * i, np.uint8)
            r = None if recv is None else BASE_NS + round(recv[i] * 1e9)
            wr.frame(BASE_NS + round(t * 1e9), rgb, np.full((dh, dw), 2000, np.uint16), recv_ns=r)
            if corrupt_rgb is not None:  # a copy whose frame `corrupt_rgb` is not an image
                t_ns = BASE_NS + round(t * 1e9) + 1000
                png = cv2.imencode(".png", rgb)[1].reshape(-1)
                data = np.arange(50, dtype=np.uint8) if i == corrupt_rgb else png
                msg = wr.T["sensor_msgs/msg/CompressedImage"](
                    header=wr.header(t_ns, "cam"), format="png", data=data
                )
                wr.write(RGB + "/broken", "sensor_msgs/msg/CompressedImage", msg, t_ns)
        for i, t in enumerate(pose_stamps):
            r = None if recv is None else BASE_NS + round(recv[i] * 1e9)
            x = np.nan if i == nan_pose else 1.0 + 0.1 * i  # an estimator's glitch
            wr.pose(0, BASE_NS + round(t * 1e9), [x, 1.0, 0.0], [0, 0, 0, 1], recv_ns=r)
    cal = path.parent / "cal.json"
    cal.write_text(json.dumps(cam.to_dict()))
    return cal


def test_a_missing_topic_is_named_with_the_candidates(tmp_path):
    cal = _write(tmp_path / "r.bag")
    with pytest.raises(
        DataFormatError, match=r"pose topic '/robot9/odom' is not in the bag.*/robot0/pose"
    ):
        import_recording(
            tmp_path / "r.bag", tmp_path / "out", _cfg(("/robot9/odom",), calibration=str(cal))
        )
    with pytest.raises(
        DataFormatError, match=r"colour topic '/camera/rgb/image' is not in the bag"
    ):
        import_recording(
            tmp_path / "r.bag",
            tmp_path / "out",
            _cfg(rgb="/camera/rgb/image", calibration=str(cal)),
        )
    with pytest.raises(
        DataFormatError, match=r"pose topic '/camera/rgb/camera_info' has type .*CameraInfo"
    ):
        import_recording(
            tmp_path / "r.bag",
            tmp_path / "out",
            _cfg(("/camera/rgb/camera_info",), calibration=str(cal)),
        )
    _nothing_written(tmp_path, tmp_path / "out")


def test_depth_at_another_resolution_is_refused(tmp_path):
    cal = _write(tmp_path / "r.bag", depth_size=(16, 12))
    with pytest.raises(
        DataFormatError, match=rf"depth topic {DEPTH} is 16x12 but colour topic {RGB} is 32x24"
    ):
        import_recording(
            tmp_path / "r.bag", tmp_path / "out", _cfg(calibration=str(cal)), progress=False
        )
    _nothing_written(tmp_path, tmp_path / "out")


def test_stamps_going_back_are_an_error_naming_the_topic(tmp_path):
    stamps = [0.0, 0.33, 0.67, 0.5, 1.33, 1.67]  # header stamps; the bag (receive) times increase
    recv = [0.0, 0.4, 0.8, 1.2, 1.6, 2.0]
    cal = _write(tmp_path / "r.bag", stamps=stamps, recv=recv, pose_stamps=np.arange(6) / 3.0)
    with pytest.raises(
        DataFormatError, match=rf"topic {RGB}: header stamps are not monotonic: message 3"
    ):
        import_recording(
            tmp_path / "r.bag", tmp_path / "out", _cfg(calibration=str(cal)), progress=False
        )
    cal = _write(tmp_path / "p.bag", pose_stamps=stamps, recv=recv)
    with pytest.raises(
        DataFormatError, match=r"topic /robot0/pose: header stamps are not monotonic"
    ):
        import_recording(
            tmp_path / "p.bag", tmp_path / "out", _cfg(calibration=str(cal)), progress=False
        )
    _nothing_written(tmp_path, tmp_path / "out")


def test_no_camera_info_is_an_error_or_a_warning_with_calibration_intrinsics(tmp_path):
    cal = _write(tmp_path / "r.bag", layout=BagLayout(pose_kinds=("pose",), camera_info=False))
    extrinsics_only = tmp_path / "extrinsics.json"
    extrinsics_only.write_text(
        json.dumps({"T_world_camera": json.loads(cal.read_text())["T_world_camera"]})
    )
    with pytest.raises(DataFormatError, match=rf"no camera_info topic for colour topic {RGB}"):
        import_recording(
            tmp_path / "r.bag", tmp_path / "out", _cfg(calibration=str(extrinsics_only))
        )
    _nothing_written(tmp_path, tmp_path / "out")
    s = import_recording(
        tmp_path / "r.bag", tmp_path / "out", _cfg(calibration=str(cal)), progress=False
    )
    assert any(f"no camera_info topic for {RGB}: intrinsics taken from" in n for n in s["notes"])
    with pytest.raises(DataFormatError, match=r"camera_info topic '/cam/info' is not in the bag"):
        import_recording(
            tmp_path / "r.bag", tmp_path / "o2", _cfg(calibration=str(cal), camera_info="/cam/info")
        )


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_a_nan_pose_is_left_out_and_its_frame_interpolated_or_unlabelled(tmp_path):
    # 10 Hz poses under 3 Hz frames: the NaN sample at 1.3 s is bridged (1.2 -> 1.4 s)
    cal = _write(tmp_path / "r.bag", frames=8, pose_stamps=np.arange(25) / 10, nan_pose=13)
    s = import_recording(
        tmp_path / "r.bag", tmp_path / "out", _cfg(calibration=str(cal)), progress=False
    )
    assert any("/robot0/pose: 1 message(s) with a non-finite pose" in n for n in s["notes"])
    text = (tmp_path / "out" / "episodes" / "ep_00000" / "labels.csv").read_text()
    assert "nan" not in text.lower()
    r = Episode(tmp_path / "out" / "episodes" / "ep_00000").rows(0)
    np.testing.assert_allclose(r["x"][4], 1.0 + 0.1 * (13 + 1 / 3), atol=1e-6)  # (6 decimals)
    assert r["X"][4] >= 0 and r["theta"][4] >= 0
    # 3 Hz poses: nothing bridges the gap, so that frame has no pose and no label at all
    cal = _write(tmp_path / "q.bag", frames=8, nan_pose=4)
    import_recording(
        tmp_path / "q.bag", tmp_path / "o2", _cfg(calibration=str(cal)), progress=False
    )
    r = Episode(tmp_path / "o2" / "episodes" / "ep_00000").rows(0)
    assert all(r[h][4] == -1 for h in ("X", "Y", "theta", "action", "dX", "dY"))
    assert all(r[h][3] >= 0 for h in ("X", "Y", "theta"))


@pytest.mark.parametrize("storage", ["rosbag1", "sqlite3", "mcap-file"])
def test_truncated_bags_are_refused_naming_the_file(tmp_path, storage):
    ep_dir = tmp_path / "src"
    ep_dir.mkdir()
    cal = _write(ep_dir / "r.bag")
    lay = BagLayout(storage=layout_storage(storage), pose_kinds=("pose",))
    write_to, read_from = bag_target(tmp_path, storage)
    write_episode_bag(_as_episode(tmp_path, ep_dir / "r.bag", cal), write_to, lay)
    data_file = read_from if read_from.is_file() else next(read_from.glob("*.db3"))
    os.truncate(data_file, data_file.stat().st_size // 2)
    with pytest.raises(
        DataFormatError, match=rf"{read_from}: not a readable .*corrupt or truncated"
    ):
        import_recording(read_from, tmp_path / "out", _cfg(calibration=str(cal)), progress=False)
    _nothing_written(tmp_path, tmp_path / "out")


def _as_episode(tmp_path, bag, cal) -> Episode:
    """The recording imported once, as an episode to write again in another storage."""
    import_recording(bag, tmp_path / "ds", _cfg(calibration=str(cal)), progress=False)
    return Episode(tmp_path / "ds" / "episodes" / "ep_00000")


def test_a_message_that_does_not_deserialise_names_its_topic(tmp_path):
    lay = BagLayout(pose_kinds=("pose",))
    cam = corridor_camera(32, 24)
    with RecordingWriter(tmp_path / "r.bag", lay, cam) as wr:
        for i in range(4):
            wr.frame(
                BASE_NS + i * 10**8, np.zeros((24, 32, 3), np.uint8), np.ones((24, 32), np.uint16)
            )
            wr.pose(0, BASE_NS + i * 10**8, [1.0, 1.0, 0.0], [0, 0, 0, 1])
        wr.raw(
            "/robot0/pose", "geometry_msgs/msg/PoseStamped", BASE_NS + 5 * 10**8, b"\x01\x02\x03"
        )
    (tmp_path / "cal.json").write_text(json.dumps(cam.to_dict()))
    with pytest.raises(
        DataFormatError, match=r"topic /robot0/pose: message 4 does not deserialise"
    ):
        import_recording(
            tmp_path / "r.bag", tmp_path / "out", _cfg(calibration=str(tmp_path / "cal.json"))
        )
    _nothing_written(tmp_path, tmp_path / "out")


def test_a_frame_failing_in_the_second_pass_leaves_nothing_and_the_appended_set_intact(tmp_path):
    lay = BagLayout(pose_kinds=("pose",), rgb_encoding="png")
    cal = _write(tmp_path / "good.bag", layout=lay)
    cfg = _cfg(rgb=RGB + "/compressed", calibration=str(cal))
    import_recording(tmp_path / "good.bag", tmp_path / "out", cfg, progress=False)
    before = _digest(tmp_path / "out")
    _write(tmp_path / "bad.bag", layout=lay, corrupt_rgb=3)
    bad = _cfg(rgb=RGB + "/broken", calibration=str(cal))  # frames 0-2 decode, frame 3 not
    with pytest.raises(
        DataFormatError, match=rf"topic {RGB}/broken: compressed image .* does not decode"
    ):
        import_recording(tmp_path / "bad.bag", tmp_path / "new", bad, progress=False)
    _nothing_written(tmp_path, tmp_path / "new")
    with pytest.raises(DataFormatError, match="does not decode"):
        import_recording(tmp_path / "bad.bag", tmp_path / "out", bad, append=True, progress=False)
    assert _digest(tmp_path / "out") == before
    assert not [p for p in tmp_path.iterdir() if ".import-" in p.name]


def test_poses_on_another_clock_and_bad_calibrations_are_clear_errors(tmp_path):
    cal = _write(tmp_path / "r.bag", pose_stamps=np.arange(6) / 3.0 + 1000.0)  # sim time vs wall
    with pytest.raises(
        DataFormatError, match=r"pose source /robot0/pose: no pose at any of the 6 frames"
    ):
        import_recording(
            tmp_path / "r.bag", tmp_path / "out", _cfg(calibration=str(cal)), progress=False
        )
    bad = tmp_path / "bad.json"
    bad.write_text(
        json.dumps({"T_world_camera": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]})
    )
    with pytest.raises(DataFormatError, match=rf"{bad}: T_world_camera is not a rigid transform"):
        import_recording(tmp_path / "r.bag", tmp_path / "out", _cfg(calibration=str(bad)))
    _write(tmp_path / "ok.bag")
    with pytest.raises(DataFormatError, match="no camera pose: pass --calibration"):
        import_recording(tmp_path / "ok.bag", tmp_path / "out", _cfg(), progress=False)
    _nothing_written(tmp_path, tmp_path / "out")


def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    from sanet.cli.main import main

    cal = _write(tmp_path / "r.bag", depth_size=(16, 12))
    argv = [
        "import",
        str(tmp_path / "r.bag"),
        "--out",
        str(tmp_path / "out"),
        "--rgb",
        RGB,
        "--depth",
        DEPTH,
        "--pose",
        "/robot0/pose",
        "--calibration",
        str(cal),
        "--no-progress",
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("sanet import: error: depth topic") and "\n" not in err
    assert main(["import", str(tmp_path / "r.bag")]) == 2
    assert "--out --rgb --depth required" in capsys.readouterr().err
    assert main(["import", str(tmp_path / "nope.bag"), "--list"]) == 2
    assert "no such bag" in capsys.readouterr().err


def _digest(root) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }
