import math

import numpy as np
import pytest

from sanet.labeling import (
    action_labels,
    cell_of,
    label_track,
    orientation_class,
    relative_offset_class,
)
from sanet.tasks import PATROL, TaskSpec

CART = TaskSpec(
    name="cart",
    grid_shape=(5, 5, 4),
    cell_size=(0.04, 0.04, 0.04),
    origin=(0.0, 0.0, 0.0),
    orientations=tuple("abcdef"),
    actions=("+x", "-x", "+y", "-y", "+z", "-z"),
    motion="cartesian",
)


def test_cell_boundaries_and_off_grid():
    p = np.array(
        [
            [0.0, 0.0],
            [0.4999, 0.5],
            [0.5, 0.9999],
            [8.99, 2.99],
            [-0.01, 1.0],
            [9.0, 1.0],
            [1.0, 3.0],
        ]
    )
    cells = cell_of(PATROL, p)
    assert cells.tolist() == [[0, 0], [0, 1], [1, 1], [17, 5], [-1, -1], [-1, -1], [-1, -1]]


def test_cell_3d_uses_z():
    cells = cell_of(CART, np.array([[0.05, 0.01, 0.159], [0.05, 0.01, 0.16]]))
    assert cells.tolist() == [[1, 0, 3], [-1, -1, -1]]


def test_orientation_nearest_heading_with_wraparound():
    names = PATROL.orientations
    yaw = np.radians([0, 44, 46, 90, 179, -179, 181, 270, -91, 360 + 10, 720 - 30])
    got = [names[i] for i in orientation_class(PATROL, yaw)]
    assert got == ["E", "E", "N", "N", "W", "W", "W", "S", "S", "E", "E"]


def test_orientation_tie_goes_to_lower_class():
    # 45 degrees is exactly between N (class 0) and E (class 1)
    assert orientation_class(PATROL, np.radians([45.0])).tolist() == [0]


def _track(v=0.0, w=0.0, n=6, dt=0.1, yaw0=0.0):
    t = np.arange(n) * dt
    yaw = yaw0 + w * t
    x = 1.0 + v * t * math.cos(yaw0)
    y = 1.0 + v * t * math.sin(yaw0)
    return t, np.stack([x, y * np.ones(n), np.zeros(n), yaw], axis=1)


@pytest.mark.parametrize(
    ("v", "w", "name"),
    [
        (0.25, 0.0, "forward"),
        (0.0, 0.0, "stop"),
        (0.0, 1.0, "turn_left"),
        (0.0, -1.0, "turn_right"),
        (0.01, 0.05, "stop"),
        (0.2, 1.0, "turn_left"),
    ],
)
def test_each_planar_action(v, w, name):
    t, poses = _track(v, w)
    acts = action_labels(PATROL, t, poses)
    assert all(PATROL.actions[a] == name for a in acts)


def test_action_is_motion_between_previous_and_current_frame():
    t = np.arange(5) * 0.1
    poses = np.zeros((5, 4))
    poses[:, 0] = [0, 0, 0.03, 0.06, 0.06]  # still, then moving for two intervals, then still
    acts = [PATROL.actions[a] for a in action_labels(PATROL, t, poses)]
    assert acts == ["stop", "stop", "forward", "forward", "stop"]


def test_turn_across_wraparound_is_left():
    t = np.arange(4) * 0.1
    yaw = np.radians([170, 178, -174, -166])  # counter-clockwise through 180
    poses = np.stack([np.ones(4), np.ones(4), np.zeros(4), yaw], axis=1)
    assert {PATROL.actions[a] for a in action_labels(PATROL, t, poses)} == {"turn_left"}


def test_cartesian_actions_hold_last_motion_when_still():
    t = np.arange(6) * 0.1
    p = np.zeros((6, 4))
    p[:, 2] = [0.10, 0.10, 0.09, 0.08, 0.08, 0.08]  # still, down, down, still, still
    p[5, 1] = 0.01  # then +y
    acts = [CART.actions[a] for a in action_labels(CART, t, p)]
    assert acts == ["-z", "-z", "-z", "-z", "-z", "+y"]


def test_bad_timestamps_rejected():
    with pytest.raises(ValueError, match="increasing"):
        action_labels(PATROL, np.array([0.0, 0.0]), np.zeros((2, 4)))


def test_relative_offset_classes():
    e = np.array([[3, 2], [0, 0], [-1, -1]])
    cls = relative_offset_class(PATROL, e, np.array([0, 2]))
    assert cls.tolist() == [[3 + 17, 0 + 5], [0 + 17, -2 + 5], [-1, -1]]


def test_label_track_keys_follow_task_heads():
    t, poses = _track(0.25)
    lab = label_track(PATROL, t, poses, (0, 2))
    assert set(lab) == set(PATROL.heads)
    assert all(len(v) == len(t) for v in lab.values())
