"""How a task's expert moves: one strategy object per kind of mover.

A task's ``motion`` names one (``"planar"``: a ground robot, ``"cartesian"``: an end
effector) and :attr:`TaskSpec.motion_model <sanet.tasks.spec.TaskSpec.motion_model>` is
it. Everything that differs between the two kinds is here, and every layer asks it:

* what the orientation classes are (:attr:`Motion.heading`: headings about the vertical,
  read from a pose's yaw; else directions the task's world computes, e.g. an arm's
  pointing) and whether the expert stands on the floor (:attr:`Motion.on_floor`);
* the actions and velocities a pose track labels (:meth:`Motion.action_labels`,
  :meth:`Motion.velocity_labels`) and how a labelled velocity reads
  (:meth:`Motion.motion_of`);
* the continuous pose's and velocity's components (:meth:`Motion.pose_names`,
  :meth:`Motion.velocity_names`), the actions that turn the heading
  (:meth:`Motion.turn_actions`) and the head a translation's direction is evidence of
  (:attr:`Motion.motion_head`: a ground robot's heading, an effector's action);
* what a task of the kind must declare (:meth:`Motion.check`).

Imports only numpy: the task layer sits under every other.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

TaskSpec = Any  # a sanet.tasks.spec.TaskSpec (which imports this module)

AXES = ("x", "y", "z")


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles (radians) to ``[-pi, pi)``."""
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


class Motion:
    """The strategy of one kind of mover (see the module docstring)."""

    name: ClassVar[str]
    heading: ClassVar[bool]  # orientation classes are headings about the vertical (a yaw)
    on_floor: ClassVar[bool]  # the expert stands on the floor

    def check(self, task: TaskSpec) -> None:
        """Raise ValueError, naming the task, if it lacks what this kind needs."""
        raise NotImplementedError

    def pose_names(self, task: TaskSpec) -> tuple[str, ...]:
        """The continuous pose's components (metres, radians)."""
        raise NotImplementedError

    def velocity_names(self, task: TaskSpec) -> tuple[str, ...]:
        """The continuous velocity's components (m/s, rad/s)."""
        raise NotImplementedError

    def action_labels(self, task: TaskSpec, dt: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """The action class of each interval ``(T - 1,)`` of a track: ``dt (T - 1,)`` seconds
        between its ``poses (T, 4)`` rows ``(x, y, z, yaw)``."""
        raise NotImplementedError

    def velocity_labels(self, task: TaskSpec, dt: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """The velocity of each interval ``(T - 1, len(velocity_names))``, as above."""
        raise NotImplementedError

    def motion_of(self, task: TaskSpec, velocity: np.ndarray) -> str:
        """``moving``, ``turning`` or ``stopped`` from one labelled velocity row."""
        raise NotImplementedError

    def turn_actions(self, task: TaskSpec) -> tuple[int, ...]:
        """The indices of the actions that turn the heading (none without a heading)."""
        return ()

    motion_head: ClassVar[str]  # the head whose classes a translation's direction tells

    def __repr__(self) -> str:
        return f"<motion {self.name}>"


class GroundMotion(Motion):
    """A ground robot: drives forward along its heading, turns on the spot, may stop.

    Actions: a yaw rate of at least ``angular_threshold`` is ``turn_left`` (counter-
    clockwise) or ``turn_right``; otherwise a speed of at least ``linear_threshold`` is
    ``forward``; otherwise the stop action. Velocity ``(v, omega)``: the speed along the
    interval's mean heading (negative when driving backwards) and the yaw rate.
    """

    name = "planar"
    heading = True
    on_floor = True
    motion_head = "theta"  # a translation says which way it faces

    def check(self, task: TaskSpec) -> None:
        if len(task.orientation_yaws) != len(task.orientations):
            raise ValueError(f"TaskSpec {task.name!r}: planar tasks need one yaw per orientation")
        missing = {"forward", "turn_left", "turn_right"} - set(task.actions)
        if missing:
            raise ValueError(f"TaskSpec {task.name!r}: planar tasks need actions {sorted(missing)}")

    def pose_names(self, task: TaskSpec) -> tuple[str, ...]:
        return ("x", "y", "yaw")

    def velocity_names(self, task: TaskSpec) -> tuple[str, ...]:
        return ("v", "omega")

    def action_labels(self, task: TaskSpec, dt: np.ndarray, poses: np.ndarray) -> np.ndarray:
        names = task.actions
        speed = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1) / dt
        rate = wrap_angle(np.diff(poses[:, 3])) / dt
        stop = names.index(task.stop_action) if task.stop_action else -1
        out = np.full(len(dt), stop, dtype=np.int64)
        out[speed >= task.linear_threshold] = names.index("forward")
        out[rate >= task.angular_threshold] = names.index("turn_left")
        out[rate <= -task.angular_threshold] = names.index("turn_right")
        if task.stop_action is None and np.any(out < 0):
            raise ValueError(f"task {task.name!r} has no stop action but the track stands still")
        return out

    def velocity_labels(self, task: TaskSpec, dt: np.ndarray, poses: np.ndarray) -> np.ndarray:
        dpos = np.diff(poses[:, :2], axis=0) / dt[:, None]
        dyaw = wrap_angle(np.diff(poses[:, 3]))
        mid = poses[:-1, 3] + dyaw / 2
        v = dpos[:, 0] * np.cos(mid) + dpos[:, 1] * np.sin(mid)
        return np.stack([v, dyaw / dt], 1)

    def motion_of(self, task: TaskSpec, velocity: np.ndarray) -> str:
        if abs(velocity[1]) >= task.angular_threshold:
            return "turning"
        return "moving" if abs(velocity[0]) >= task.linear_threshold else "stopped"

    def turn_actions(self, task: TaskSpec) -> tuple[int, ...]:
        return tuple(i for i, a in enumerate(task.actions) if a in ("turn_left", "turn_right"))


class EffectorMotion(Motion):
    """An end effector: moves along the world axes, its orientation computed by its world.

    Actions: the signed axis of largest displacement (``+x``, ``-x``, ``+y``, ...); below
    ``linear_threshold`` the stop action, or (a task without one) the last motion's label
    (the first motion's before it). Velocity: the world velocity per axis.
    """

    name = "cartesian"
    heading = False
    on_floor = False
    motion_head = "action"  # a translation's direction is the action

    def check(self, task: TaskSpec) -> None:
        missing = {s + a for a in task.axes for s in "+-"} - set(task.actions)
        if missing:
            raise ValueError(
                f"TaskSpec {task.name!r}: cartesian tasks need actions {sorted(missing)}"
            )

    def pose_names(self, task: TaskSpec) -> tuple[str, ...]:
        return AXES[: task.ndim]

    def velocity_names(self, task: TaskSpec) -> tuple[str, ...]:
        return tuple("v" + a for a in AXES[: task.ndim])

    def action_labels(self, task: TaskSpec, dt: np.ndarray, poses: np.ndarray) -> np.ndarray:
        names = task.actions
        d = np.diff(poses[:, : task.ndim], axis=0)
        speed = np.linalg.norm(d, axis=1) / dt
        axis = np.argmax(np.abs(d), axis=1)
        sign = np.take_along_axis(d, axis[:, None], axis=1)[:, 0] >= 0
        out = np.asarray(
            [names.index(("+" if s else "-") + AXES[a]) for a, s in zip(axis, sign, strict=True)],
            dtype=np.int64,
        )
        moving = speed >= task.linear_threshold
        if task.stop_action is not None:
            out[~moving] = names.index(task.stop_action)
            return out
        last = -1
        for i in range(len(out)):
            if moving[i]:
                last = out[i]
            elif last >= 0:
                out[i] = last
        first = np.flatnonzero(moving)
        if len(first) == 0:
            raise ValueError(f"task {task.name!r} has no stop action but the track never moves")
        out[: first[0]] = out[first[0]]
        return out

    def velocity_labels(self, task: TaskSpec, dt: np.ndarray, poses: np.ndarray) -> np.ndarray:
        return np.diff(poses[:, : task.ndim], axis=0) / dt[:, None]

    def motion_of(self, task: TaskSpec, velocity: np.ndarray) -> str:
        return "moving" if np.linalg.norm(velocity) >= task.linear_threshold else "stopped"


GROUND, EFFECTOR = GroundMotion(), EffectorMotion()
MOTIONS: dict[str, Motion] = {m.name: m for m in (GROUND, EFFECTOR)}
