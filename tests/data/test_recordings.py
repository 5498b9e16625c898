"""Importing recordings: a simulated episode written as ROS 1 / ROS 2 sqlite3 / MCAP bags must
come back with the same labels, the same pixels and overlapping boxes; encodings, pose
interpolation, frame rate, episode splits, tasks and the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sanet.data.format import Episode, RecordingSet
from sanet.data.recordings.bagwriter import BagLayout, write_episode_bag
from sanet.data.recordings.importer import ImportConfig, import_recording
from sanet.labeling import label_track, wrap_angle
from sanet.tasks import MANIPULATION, PATROL

from .recording_helpers import (
    bag_target,
    iou,
    layout_storage,
    render_episode,
    robot_pose,
    write_moving_recording,
)

HEADS = ("X", "Y", "theta", "action", "dX", "dY")


@pytest.fixture(scope="module")
def sim_episode(tmp_path_factory):
    return render_episode(tmp_path_factory.mktemp("sim") / "ds")


def _config(layout: BagLayout, robots: int, **kw) -> ImportConfig:
    rgb = layout.rgb_topic + ("/compressed" if layout.rgb_encoding in ("png", "jpeg") else "")
    poses = tuple(layout.pose_source(k) for k in range(robots))
    return ImportConfig(rgb=rgb, depth=layout.depth_topic, poses=poses, **kw)


# (storage, pose kinds of the two robots, camera pose from tf instead of the calibration)
FORMATS = [
    ("rosbag1", ("odometry", "tf"), False),
    ("sqlite3", ("pose", "odometry"), True),
    ("mcap", ("tf", "pose"), True),
    ("mcap-file", ("odometry", "pose"), False),
]


@pytest.mark.slow
@pytest.mark.parametrize("storage,kinds,camera_tf", FORMATS, ids=[f[0] for f in FORMATS])
def test_simulated_episode_round_trips_through_every_format(
    sim_episode, tmp_path, storage, kinds, camera_tf
):
    lay = BagLayout(storage=layout_storage(storage), pose_kinds=kinds, camera_tf=camera_tf)
    write_to, read_from = bag_target(tmp_path, storage)
    write_episode_bag(sim_episode, write_to, lay)
    calibration = None if camera_tf else str(sim_episode / "camera.json")
    s = import_recording(
        read_from, tmp_path / "out", _config(lay, 2, calibration=calibration), progress=False
    )
    assert s["episodes"] == ["ep_00000"] and s["frames"] == 8 and s["notes"] == []
    sim, got = Episode(sim_episode), RecordingSet(tmp_path / "out").episodes()[0]
    for h in HEADS:  # the same discretiser on the same poses: the same labels
        np.testing.assert_array_equal(got.labels[h], sim.labels[h], err_msg=h)
    np.testing.assert_allclose(got.labels["time"], sim.labels["time"], atol=1e-6)
    yaw_err = wrap_angle(got.labels["yaw"] - sim.labels["yaw"])  # the csv keeps 6 decimals
    np.testing.assert_allclose(yaw_err, 0, atol=2e-6)
    for f in range(sim.num_frames):  # pixel for pixel, depth in mm
        np.testing.assert_array_equal(got.rgb(f), sim.rgb(f))
        np.testing.assert_array_equal(got.depth_mm(f), sim.depth_mm(f))
    np.testing.assert_allclose(got.camera.T_world_camera, sim.camera.T_world_camera, atol=1e-9)
    assert got.camera.observer_cell == sim.camera.observer_cell
    assert (got.camera.fx, got.camera.cx) == (sim.camera.fx, sim.camera.cx)
    box = ("x1", "y1", "x2", "y2")
    seen = sim.labels["visible"] >= 0.25
    assert seen.sum() >= 8
    for i in np.flatnonzero(seen):
        a = [sim.labels[c][i] for c in box]
        b = [got.labels[c][i] for c in box]
        assert iou(a, b) >= 0.7, (i, a, b)
        assert got.labels["visible"][i] >= 0.5
    mask = got.mask(0)  # instance ids as the simulator writes them
    assert set(np.unique(mask)) <= {0, 1, 2} and (mask > 0).any()
    assert got.background() is not None
    assert (
        got.info["source_format"]
        == {
            "rosbag1": "rosbag1",
            "sqlite3": "rosbag2-sqlite3",
            "mcap": "rosbag2-mcap",
            "mcap-file": "mcap",
        }[storage]
    )


@pytest.mark.slow
def test_imported_set_is_read_by_the_existing_commands(sim_episode, tmp_path):
    from sanet.data.dataset import SampleCache, build_cache
    from sanet.data.inspect import summarize
    from sanet.data.samples import CropConfig, SampleConfig

    lay = BagLayout(pose_kinds=("odometry",))
    write_episode_bag(sim_episode, tmp_path / "r.bag", lay)
    cfg = _config(lay, 2, calibration=str(sim_episode / "camera.json"), vantage="lab_door")
    import_recording(tmp_path / "r.bag", tmp_path / "out", cfg, progress=False)
    s = summarize(tmp_path / "out")
    assert s["episodes"] == 1 and s["frames"] == 8 and s["vantages"] == {"lab_door": 1}
    sample = SampleConfig(frame_size=(60, 80), crop=CropConfig(out_size=(20, 30)))
    cache = SampleCache(build_cache(tmp_path / "out", sample, progress=False))
    assert len(cache) > 0
    meta = json.loads((tmp_path / "out" / "meta.json").read_text())
    assert (
        meta["task"]["name"] == "patrol" and meta["generator"]["importer"]["rgb"] == lay.rgb_topic
    )


@pytest.mark.parametrize("rgb,depth", [("bgr8", "32FC1"), ("png", "16UC1"), ("jpeg", "32FC1")])
def test_colour_and_depth_encodings(synthetic_dataset, tmp_path, rgb, depth):
    ep = Episode(synthetic_dataset / "episodes" / "ep_00000")
    lay = BagLayout(storage="sqlite3", rgb_encoding=rgb, depth_encoding=depth, pose_kinds=("pose",))
    write_episode_bag(ep, tmp_path / "r", lay)
    import_recording(
        tmp_path / "r",
        tmp_path / "out",
        _config(lay, 2, calibration=str(ep.path / "camera.json")),
        progress=False,
    )
    got = RecordingSet(tmp_path / "out").episodes()[0]
    for f in range(ep.num_frames):
        np.testing.assert_array_equal(got.depth_mm(f), ep.depth_mm(f))  # 32FC1 m -> mm exactly
        diff = np.abs(got.rgb(f).astype(int) - ep.rgb(f).astype(int))
        assert diff.max() == 0 if rgb != "jpeg" else diff.mean() < 4  # JPEG is lossy
    for k in range(2):  # the synthetic set's rows are robot-major, an import's frame-major
        for h in HEADS:
            np.testing.assert_array_equal(got.rows(k)[h], ep.rows(k)[h])


def test_poses_are_interpolated_at_frame_stamps_and_frames_kept_at_fps(tmp_path):
    lay = BagLayout(pose_kinds=("odometry", "tf"), depth_delay=0.004)
    cam = write_moving_recording(
        tmp_path / "m.bag", lay, robots=2, seconds=2.5, fps=30, pose_rate=50
    )
    (tmp_path / "cal.json").write_text(json.dumps(cam.to_dict()))
    cfg = _config(lay, 2, calibration=str(tmp_path / "cal.json"), fps=10.0)
    s = import_recording(tmp_path / "m.bag", tmp_path / "out", cfg, progress=False)
    ep = RecordingSet(tmp_path / "out").episodes()[0]
    assert s["frames"] == 25 and ep.num_frames == 25  # 75 frames at 30 Hz kept at 10 Hz
    times = np.asarray(ep.info["frame_times"])
    np.testing.assert_allclose(np.diff(times), 0.1, atol=1e-6)
    for k in range(2):  # 30 Hz frames between 50 Hz poses: interpolated, not the nearest sample
        r = ep.rows(k)
        truth = robot_pose(k, times)
        np.testing.assert_allclose(
            np.stack([r["x"], r["y"], r["yaw"]], 1), truth[:, [0, 1, 3]], atol=1e-9
        )
        want = label_track(PATROL, times, truth, tuple(ep.camera.observer_cell))
        for h in HEADS:
            np.testing.assert_array_equal(r[h], want[h], err_msg=f"robot {k} {h}")
        names = [PATROL.actions[a] for a in r["action"]]
        assert names[3] == "forward" and names[15] == "turn_left" and names[-1] == "stop"


def test_a_pause_splits_episodes(tmp_path):
    lay = BagLayout(pose_kinds=("pose",))
    cam = write_moving_recording(tmp_path / "p.bag", lay, seconds=3.0, fps=10, pause=(1.0, 1.0))
    (tmp_path / "cal.json").write_text(json.dumps(cam.to_dict()))
    cfg = dict(calibration=str(tmp_path / "cal.json"))
    one = import_recording(
        tmp_path / "p.bag", tmp_path / "one", _config(lay, 1, **cfg), progress=False
    )
    two = import_recording(
        tmp_path / "p.bag", tmp_path / "two", _config(lay, 1, split_gap=0.5, **cfg), progress=False
    )
    assert one["episodes"] == ["ep_00000"] and one["frames"] == 20
    assert two["episodes"] == ["ep_00000", "ep_00001"]
    eps = RecordingSet(tmp_path / "two").episodes()
    assert [e.num_frames for e in eps] == [10, 10]
    assert eps[1].info["start_stamp_ns"] - eps[0].info["start_stamp_ns"] == 2_000_000_000


def test_append_adds_episodes_and_records_the_recordings(tmp_path):
    lay = BagLayout(pose_kinds=("pose",))
    cam = write_moving_recording(tmp_path / "a.bag", lay, seconds=1.0, fps=10)
    write_moving_recording(tmp_path / "b.bag", lay, seconds=1.0, fps=10)
    (tmp_path / "cal.json").write_text(json.dumps(cam.to_dict()))
    cfg = _config(lay, 1, calibration=str(tmp_path / "cal.json"))
    import_recording(tmp_path / "a.bag", tmp_path / "out", cfg, progress=False)
    with pytest.raises(FileExistsError, match="--append"):
        import_recording(tmp_path / "b.bag", tmp_path / "out", cfg, progress=False)
    s = import_recording(tmp_path / "b.bag", tmp_path / "out", cfg, append=True, progress=False)
    assert s["episodes"] == ["ep_00001"]
    rs = RecordingSet(tmp_path / "out")
    assert len(rs) == 2 and [r["path"][-5:] for r in rs.meta["recordings"]] == ["a.bag", "b.bag"]


def test_without_poses_frames_are_written_unlabelled(synthetic_dataset, tmp_path):
    from sanet.runtime.sources import folder_background, frame_pairs

    ep = Episode(synthetic_dataset / "episodes" / "ep_00000")
    lay = BagLayout(pose_kinds=("pose",))
    write_episode_bag(ep, tmp_path / "r.bag", lay)
    s = import_recording(tmp_path / "r.bag", tmp_path / "out", _config(lay, 0), progress=False)
    assert any("identity" in n for n in s["notes"])
    got = RecordingSet(tmp_path / "out").episodes()[0]
    assert got.num_frames == ep.num_frames and len(got.labels["frame"]) == 0
    pairs = frame_pairs(got.path)  # what sanet predict reads from a frame folder
    assert len(pairs) == ep.num_frames
    bg_rgb, bg_depth = folder_background(got.path, pairs)  # the stored temporal median
    np.testing.assert_array_equal(bg_rgb, got.background()[0])


def test_manipulation_orientation_and_actions_from_end_effector_poses(tmp_path):
    """A gripper pointing down moves +x then +z: theta point-z, actions +x then +z."""
    from sanet.data.recordings.bagwriter import RecordingWriter
    from sanet.data.recordings.transforms import matrix_to_quat

    from .recording_helpers import BASE_NS, corridor_camera

    cam = corridor_camera(32, 24)
    down = matrix_to_quat(np.array([[0, 0, 1.0], [0, 1, 0], [-1, 0, 0]]))  # x axis -> world -z
    t = np.arange(12) / 3.0
    pos = np.stack(
        [np.minimum(t, 2) * 0.06 - 0.1, np.zeros_like(t), 0.80 + np.maximum(t - 2, 0) * 0.03], 1
    )
    lay = BagLayout(pose_kinds=("pose",))
    with RecordingWriter(tmp_path / "arm.bag", lay, cam) as w:
        for ti, p in zip(t, pos, strict=True):
            w.frame(
                BASE_NS + round(ti * 1e9),
                np.zeros((24, 32, 3), np.uint8),
                np.full((24, 32), 900, np.uint16),
            )
            w.pose(0, BASE_NS + round(ti * 1e9), p, down)
    cal = {k: v for k, v in cam.to_dict().items() if k != "observer_cell"}  # a 2D cell
    (tmp_path / "cal.json").write_text(json.dumps(cal))
    cfg = _config(lay, 1, calibration=str(tmp_path / "cal.json"), task="manipulation")
    import_recording(tmp_path / "arm.bag", tmp_path / "out", cfg, progress=False)
    ep = RecordingSet(tmp_path / "out").episodes()[0]
    assert ep.camera.observer_cell == [2, 4, 1]  # the cell nearest the camera, clamped
    r = ep.rows(0)
    assert {MANIPULATION.orientations[c] for c in r["theta"]} == {"point-z"}
    acts = [MANIPULATION.actions[a] for a in r["action"]]
    assert acts[1:7] == ["+x"] * 6 and acts[8:] == ["+z"] * 4
    want = label_track(MANIPULATION, t, np.column_stack([pos, np.zeros(12)]), (2, 4, 1), r["theta"])
    for h in ("X", "Y", "Z", "action", "dX", "dY", "dZ"):
        np.testing.assert_array_equal(r[h], want[h])


@pytest.mark.slow
def test_cli_lists_topics_and_imports(sim_episode, tmp_path, capsys):
    from sanet.cli.main import main

    lay = BagLayout(storage="mcap", pose_kinds=("odometry", "tf"), camera_tf=True)
    write_episode_bag(sim_episode, tmp_path / "r", lay)
    assert main(["import", str(tmp_path / "r"), "--list"]) == 0
    out = capsys.readouterr().out
    assert "/camera/rgb/image_raw" in out and "rgb8 160x120  [--rgb]" in out
    assert "16UC1 160x120  [--depth]" in out and "camera_link -> camera_rgb_optical_frame" in out
    argv = [
        "import",
        str(tmp_path / "r"),
        "--out",
        str(tmp_path / "out"),
        "--rgb",
        lay.rgb_topic,
        "--depth",
        lay.depth_topic,
        "--pose",
        "/robot0/odom",
        "--pose",
        "tf:robot1/base_link",
        "--fps",
        "3",
        "--no-progress",
    ]
    assert main(argv) == 0
    assert "wrote 1 episode(s), 8 frames" in capsys.readouterr().out
    assert main(argv) == 2  # the output exists now: never overwritten
    assert "exists and is not empty" in capsys.readouterr().err


@pytest.mark.slow
def test_a_robot_file_gives_the_imported_boxes_their_extent(sim_episode, tmp_path):
    """`--robot FILE`: the robot's extent from its file is what the importer projects (a
    bigger body, bigger boxes), and meta.json records the robot with the extent."""
    lay = BagLayout(pose_kinds=("odometry",))
    write_episode_bag(sim_episode, tmp_path / "r.bag", lay)
    robot = tmp_path / "big.toml"
    robot.write_text(
        'name = "big"\nmodel = "builtin:turtlebot"\nextent = "box:0.8,0.8,0.9"\nheight = 0.9\n'
    )
    areas = {}
    for name, kw in (("default", {}), ("big", {"robot": str(robot)})):
        cfg = _config(lay, 2, calibration=str(sim_episode / "camera.json"), **kw)
        import_recording(tmp_path / "r.bag", tmp_path / name, cfg, progress=False)
        lab = RecordingSet(tmp_path / name).episodes()[0].labels
        ok = lab["x1"] >= 0
        areas[name] = float(np.mean(((lab["x2"] - lab["x1"]) * (lab["y2"] - lab["y1"]))[ok]))
    assert areas["big"] > 1.5 * areas["default"]
    importer = json.loads((tmp_path / "big" / "meta.json").read_text())["generator"]["importer"]
    assert importer["robot"] == str(robot) and importer["extent"] == "box:0.8,0.8,0.9"
    with pytest.raises(ValueError, match="not both"):
        _config(lay, 2, robot=str(robot), extent="box:1,1,1")


@pytest.mark.slow
def test_a_bag_on_a_custom_grid_imports_with_the_task_and_robot_files(tmp_path):
    """`sanet import BAG --task my_task.toml --robot my_robot.toml`: a Pioneer in the lab bend
    (a 13 x 10 grid) recorded to a bag comes back with the simulator's labels, boxes from the
    robot's extent, and the robot in meta.json."""
    import shutil

    import sanet.robots
    import sanet.tasks
    from sanet.cli.main import main

    world = {"robot": "pioneer", "task": "lab_bend"}
    sim_root = render_episode(tmp_path / "sim", frames=10, seed=0, world=world)
    task_file = shutil.copy(Path(sanet.tasks.__file__).parent / "lab_bend.toml", tmp_path)
    robot_file = Path(sanet.robots.__file__).parent / "pioneer.toml"
    lay = BagLayout(pose_kinds=("odometry", "pose"))
    write_episode_bag(sim_root, tmp_path / "r.bag", lay)
    argv = ["import", str(tmp_path / "r.bag"), "--out", str(tmp_path / "out")]
    argv += ["--rgb", lay.rgb_topic, "--depth", lay.depth_topic, "--task", str(task_file)]
    argv += ["--pose", lay.pose_source(0), "--pose", lay.pose_source(1)]
    argv += ["--calibration", str(sim_root / "camera.json"), "--robot", str(robot_file)]
    assert main([*argv, "--no-progress"]) == 0
    data = RecordingSet(tmp_path / "out")
    assert data.task.grid_shape == (13, 10) and data.robot.name == "pioneer"
    sim, got = Episode(sim_root), data.episodes()[0]
    for h in HEADS:
        np.testing.assert_array_equal(got.labels[h], sim.labels[h], err_msg=h)
    seen = sim.labels["visible"] >= 0.5
    assert seen.sum() >= 4
    for i in np.flatnonzero(seen):  # the extent's box about the rendered body's
        box = ("x1", "y1", "x2", "y2")
        assert iou([sim.labels[c][i] for c in box], [got.labels[c][i] for c in box]) >= 0.5
