"""Tasks from TOML files: the built-in ones, a lab's own grid through the importer, bad files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sanet.tasks import MANIPULATION, PATROL, get_task, task_from_file
from sanet.tasks.files import HERE

CORRIDOR = """
name = "corridor"
grid_shape = [10, 4]
cell_size = [1.0, 1.0]
origin = [0.0, 0.0]
orientations = ["N", "E", "S", "W"]
orientation_yaws = [1.5707963267948966, 0.0, -1.5707963267948966, 3.141592653589793]
actions = ["forward", "stop", "turn_left", "turn_right"]
stop_action = "stop"
"""


def test_the_built_in_tasks_are_task_files():
    assert task_from_file(HERE / "patrol.toml") == PATROL and get_task("patrol") is PATROL
    assert task_from_file(HERE / "manipulation.toml") == MANIPULATION
    assert PATROL.grid_shape == (18, 6) and PATROL.orientation_yaws[0] == math.pi / 2
    assert len(PATROL.cell_map) == 6 and MANIPULATION.origin == (-0.2, -0.2, 0.72)


def test_a_task_file_is_accepted_where_a_task_name_is(tmp_path):
    path = tmp_path / "corridor.toml"
    path.write_text(CORRIDOR)
    task = get_task(str(path))
    assert task.name == "corridor" and task.grid_shape == (10, 4) and task.cell_size == (1.0, 1.0)
    assert task.head_sizes()["X"] == 10 and task.motion == "planar"


@pytest.mark.parametrize(
    "change, message",
    [
        ("grid_shape = [10, 4]", "unknown field 'colour'"),
        ("", "field 'origin' is missing"),
        ('grid_shape = [10, "4"]', "field 'grid_shape': expected a list of 2 or 3 integers"),
        ('motion = "flying"', "field 'motion': expected 'planar' or 'cartesian'"),
        ("orientation_yaws = [0.0]", "planar tasks need one yaw per orientation"),
        ("name = ", "not a valid TOML file"),
    ],
)
def test_a_bad_task_file_is_one_line_naming_the_file_and_field(tmp_path, change, message):
    text = CORRIDOR
    if message.startswith("unknown"):
        text += 'colour = "red"\n'
    elif message.startswith("field 'origin'"):
        text = text.replace("origin = [0.0, 0.0]\n", "")
    else:
        key = change.split(" =")[0]
        lines = [ln for ln in text.splitlines() if not ln.startswith(key + " =")]
        text = "\n".join([*lines, change]) + "\n"
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as e:
        get_task(str(path))
    assert str(path) in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(FileNotFoundError, match="no such file"):
        get_task(str(tmp_path / "missing.toml"))


def test_import_labels_a_bag_on_the_task_files_grid(tmp_path):
    from data.test_recordings_errors import _cfg, _write  # (tests/ is on the path)
    from sanet.data.format import Episode
    from sanet.data.recordings.importer import import_recording

    path = tmp_path / "corridor.toml"
    path.write_text(CORRIDOR)
    cal = _write(tmp_path / "r.bag", frames=8)  # one robot moving along x at 0.3 m/s
    import_recording(
        tmp_path / "r.bag",
        tmp_path / "out",
        _cfg(calibration=str(cal), task=str(path), extent="cylinder:0.18,0.45"),
        progress=False,
    )
    ep = Episode(tmp_path / "out" / "episodes" / "ep_00000")
    r = ep.rows(0)
    np.testing.assert_array_equal(r["X"], np.floor(r["x"] / 1.0).astype(int))  # 1 m cells
    assert r["Y"].tolist() == [1] * 8 and set(r["action"].tolist()) <= {0, 1}
    from sanet.data.format import RecordingSet

    assert RecordingSet(tmp_path / "out").task.name == "corridor"
