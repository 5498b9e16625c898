import numpy as np
import pytest
from PIL import Image

from sanet.data.format import (
    LABEL_COLUMNS,
    CameraInfo,
    DataFormatError,
    EpisodeWriter,
    RecordingSet,
    depth_to_mm,
    instance_box,
    open_for_writing,
    read_labels,
)
from sanet.tasks import PATROL


def _row(frame, expert, **kw):
    r = dict.fromkeys(LABEL_COLUMNS, 0)
    r.update(
        frame=frame,
        expert=expert,
        time=frame * 0.1,
        visible=1.0,
        x1=1,
        y1=1,
        x2=5,
        y2=6,
        Z=-1,
        dZ=-1,
    )
    r.update(kw)
    return r


def _camera():
    return CameraInfo(
        width=8,
        height=6,
        fx=5.0,
        fy=5.0,
        cx=4.0,
        cy=3.0,
        T_world_camera=np.eye(4).tolist(),
        observer_cell=[0, 2],
    )


def write_tiny(root, n_frames=3):
    open_for_writing(
        root, {"task": PATROL.to_dict(), "generator": {"a": 1}, "seed": 3}, resume=False
    )
    w = EpisodeWriter(root, 0)
    rng = np.random.default_rng(0)
    for i in range(n_frames):
        w.write_frame(
            i,
            rng.integers(0, 255, (6, 8, 3), dtype=np.uint8),
            rng.integers(0, 8000, (6, 8)).astype(np.uint16),
            np.zeros((6, 8), np.uint8),
        )
    w.write_background(np.zeros((6, 8, 3), np.uint8), np.zeros((6, 8), np.uint16))
    rows = [_row(i, e) for i in range(n_frames) for e in range(2)]
    return w.finish(_camera(), rows, {"frames": n_frames})


def test_round_trip_and_plain_reader(tmp_path):
    ep_dir = write_tiny(tmp_path / "ds")
    rs = RecordingSet(tmp_path / "ds")
    assert len(rs) == 1 and rs.task == PATROL
    ep = rs.episodes()[0]
    assert ep.num_frames == 3 and ep.num_experts == 2
    # a plain reader (PIL) sees the same pixels and the documented dtypes
    depth = np.asarray(Image.open(ep_dir / "depth" / "000001.png"))
    assert depth.dtype == np.uint16 and np.array_equal(depth, ep.depth_mm(1))
    rgb = np.asarray(Image.open(ep_dir / "rgb" / "000001.png").convert("RGB"))
    assert np.array_equal(rgb, ep.rgb(1))
    assert ep.rows(1)["frame"].tolist() == [0, 1, 2]


def test_existing_output_without_resume_is_an_error_and_untouched(tmp_path):
    write_tiny(tmp_path / "ds")
    before = sorted(p.read_bytes() for p in (tmp_path / "ds").rglob("*") if p.is_file())
    with pytest.raises(FileExistsError, match="--resume"):
        open_for_writing(
            tmp_path / "ds",
            {"task": PATROL.to_dict(), "generator": {"a": 1}, "seed": 3},
            resume=False,
        )
    with pytest.raises(ValueError, match="differs in"):
        open_for_writing(
            tmp_path / "ds",
            {"task": PATROL.to_dict(), "generator": {"a": 2}, "seed": 3},
            resume=True,
        )
    after = sorted(p.read_bytes() for p in (tmp_path / "ds").rglob("*") if p.is_file())
    assert before == after


def test_partial_episode_is_not_listed_and_is_redone(tmp_path):
    root = tmp_path / "ds"
    open_for_writing(root, {"task": PATROL.to_dict(), "generator": {}, "seed": 0}, resume=False)
    w = EpisodeWriter(root, 0)
    w.write_background(
        np.zeros((6, 8, 3), np.uint8), np.zeros((6, 8), np.uint16)
    )  # interrupted here
    assert len(RecordingSet(root)) == 0
    w2 = EpisodeWriter(root, 0)  # a resumed run starts the episode afresh
    assert not (w2.tmp / "background" / "rgb.png").exists()


def test_bad_labels_file_names_file_and_column(tmp_path):
    p = tmp_path / "labels.csv"
    p.write_text(",".join(LABEL_COLUMNS) + "\n" + ",".join(["x"] * len(LABEL_COLUMNS)) + "\n")
    with pytest.raises(DataFormatError, match=r"labels.csv: column 'frame'"):
        read_labels(p)
    p.write_text("a,b\n")
    with pytest.raises(DataFormatError, match="header"):
        read_labels(p)


def test_depth_to_mm_invalid_and_range():
    mm = depth_to_mm(np.array([0.0, np.nan, 1.2345, 70.0, -1.0]))
    assert mm.tolist() == [0, 0, 1234, 0, 0] or mm.tolist() == [0, 0, 1235, 0, 0]
    assert mm.dtype == np.uint16


def test_camera_projection_of_point_on_axis():
    cam = _camera()
    uv, z = cam.project(np.array([[0.0, 0.0, 2.0]]))
    assert np.allclose(uv, [[4.0, 3.0]]) and np.allclose(z, [2.0])


def test_atomic_writes_get_the_permissions_of_the_umask(tmp_path):
    import os

    from sanet.data.format import atomic_write_text

    old = os.umask(0o027)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
        os.umask(0o002)
        atomic_write_text(tmp_path / "b.txt", "x")
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o640
    assert (tmp_path / "b.txt").stat().st_mode & 0o777 == 0o664


def test_frame_sizes_are_read_from_png_headers(tmp_path):
    from sanet.data.format import DataFormatError, check_frame_sizes, png_size, write_png

    for i, (h, w) in enumerate([(48, 64), (48, 64), (30, 40)]):
        write_png(tmp_path / f"{i}.png", np.zeros((h, w, 3), np.uint8))
    assert png_size(tmp_path / "0.png") == (64, 48)
    assert check_frame_sizes([tmp_path / "0.png", tmp_path / "1.png"]) == (64, 48)
    with pytest.raises(DataFormatError, match=r"2\.png: 40x30 pixels, but 0\.png"):
        check_frame_sizes(sorted(tmp_path.glob("*.png")))
    (tmp_path / "bad.png").write_bytes(b"GIF89a" + bytes(30))
    with pytest.raises(DataFormatError, match="not a PNG"):
        png_size(tmp_path / "bad.png")


def test_instance_box_is_the_exclusive_box_of_an_experts_pixels():
    mask = np.zeros((6, 8), np.uint8)
    mask[1:3, 2:5] = 1  # expert 0: rows 1-2, columns 2-4
    mask[5, 7] = 2  # expert 1: one pixel in the corner
    assert instance_box(mask, 0) == ((2, 1, 5, 3), 6)
    assert instance_box(mask, 1) == ((7, 5, 8, 6), 1)
    assert instance_box(mask, 2) == ((-1, -1, -1, -1), 0)  # not in the image
