"""Observed robots described in files: a TOML file per body (``turtlebot.toml``,
``arm_effector.toml`` beside this module for the built-in worlds' robots).

A robot file holds a :class:`RobotSpec`'s fields; ``sanet import --robot FILE|NAME`` reads
the robot's extent from it (the box projected into each frame), and a built-in task's
default robot is :data:`TASK_ROBOTS`'s. A bad file is one line naming the file, the field
and what was expected.
"""

from sanet.robots.spec import (
    TASK_ROBOTS,
    RobotSpec,
    default_ground_robot,
    get_robot,
    robot_from_file,
    task_robot,
)

__all__ = [
    "TASK_ROBOTS",
    "RobotSpec",
    "default_ground_robot",
    "get_robot",
    "robot_from_file",
    "task_robot",
]
