"""The motion strategies: what a ground robot's and an end effector's tracks label."""

import numpy as np
import pytest

from sanet.tasks import MANIPULATION, PATROL
from sanet.tasks.motion import EFFECTOR, GROUND, MOTIONS


def test_each_task_names_its_strategy():
    assert PATROL.motion_model is GROUND and MANIPULATION.motion_model is EFFECTOR
    assert set(MOTIONS) == {"planar", "cartesian"}
    assert GROUND.heading and GROUND.on_floor and GROUND.motion_head == "theta"
    assert not EFFECTOR.heading and not EFFECTOR.on_floor and EFFECTOR.motion_head == "action"
    assert GROUND.pose_names(PATROL) == ("x", "y", "yaw")
    assert GROUND.velocity_names(PATROL) == ("v", "omega")
    assert EFFECTOR.pose_names(MANIPULATION) == ("x", "y", "z")
    assert EFFECTOR.velocity_names(MANIPULATION) == ("vx", "vy", "vz")
    turns = [PATROL.actions[i] for i in GROUND.turn_actions(PATROL)]
    assert turns == ["turn_left", "turn_right"] and EFFECTOR.turn_actions(MANIPULATION) == ()


def test_a_ground_track_drives_turns_and_stops():
    # x y z yaw at 1 s steps: 0.3 m forward, a quarter turn left, still, backwards 0.3 m
    poses = np.array(
        [[0, 0, 0, 0], [0.3, 0, 0, 0], [0.3, 0, 0, np.pi / 2], [0.3, 0, 0, np.pi / 2]], float
    )
    poses = np.vstack([poses, [0.3, -0.3, 0, np.pi / 2]])
    dt = np.ones(4)
    got = [PATROL.actions[a] for a in GROUND.action_labels(PATROL, dt, poses)]
    assert got == ["forward", "turn_left", "stop", "forward"]
    vel = GROUND.velocity_labels(PATROL, dt, poses)
    np.testing.assert_allclose(vel, [[0.3, 0], [0, np.pi / 2], [0, 0], [-0.3, 0]], atol=1e-12)
    assert [GROUND.motion_of(PATROL, v) for v in vel] == ["moving", "turning", "stopped", "moving"]


def test_an_effector_track_moves_along_signed_axes():
    poses = np.array([[0, 0, 0.5, 0], [0, 0, 0.6, 0], [0, 0, 0.6, 0], [-0.2, 0.05, 0.6, 0]])
    dt = np.ones(3)
    got = [MANIPULATION.actions[a] for a in EFFECTOR.action_labels(MANIPULATION, dt, poses)]
    # no stop action: the still interval keeps the last motion's label
    assert MANIPULATION.stop_action is None and got == ["+z", "+z", "-x"]
    vel = EFFECTOR.velocity_labels(MANIPULATION, dt, poses)
    np.testing.assert_allclose(vel[2], [-0.2, 0.05, 0])
    assert EFFECTOR.motion_of(MANIPULATION, vel[1]) == "stopped"


def test_each_strategy_checks_the_task_declares_what_it_needs():
    from dataclasses import replace

    with pytest.raises(ValueError, match="planar tasks need actions \\['turn_right'\\]"):
        replace(PATROL, actions=("forward", "stop", "turn_left"))
    with pytest.raises(ValueError, match="cartesian tasks need actions"):
        replace(MANIPULATION, actions=MANIPULATION.actions[:-1])
    with pytest.raises(ValueError, match="motion must be one of 'planar', 'cartesian'"):
        replace(PATROL, motion="legged")
