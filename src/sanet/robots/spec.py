"""The :class:`RobotSpec` of an observed robot and the files it is read from."""

from __future__ import annotations

import functools
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

from sanet.settings import from_dict, read_toml

HERE = Path(__file__).resolve().parent
_EXTENT = re.compile(r"^(cylinder|box):\d+(\.\d*)?(,\d+(\.\d*)?)*$")
#: bodies the simulator builds itself (``model = "builtin:NAME"``)
BUILTIN_MODELS = ("turtlebot", "arm")
MODEL_SUFFIXES = (".xml", ".urdf")

#: the robot each built-in task's world simulates
TASK_ROBOTS = {"patrol": "turtlebot", "manipulation": "arm_effector"}


@dataclass(frozen=True)
class RobotSpec:
    """An observed robot's body as sanet reads it.

    Attributes:
        name: the robot's name.
        model: the body the simulator renders: an MJCF (``.xml``) or URDF (``.urdf``) file
            (a file's relative path is read from the robot file's folder), or
            ``builtin:NAME`` for a body the simulator builds itself (:data:`BUILTIN_MODELS`).
            The body's origin is on the floor at the robot's centre, x forward (see
            ``front_yaw_deg``).
        extent: its volume about its origin (ground robots: on the floor at the body's
            centre, x forward; end effectors: the tool point), ``cylinder:R,H[,R2,H2...]``
            (stacked cylinders, radius and top height each, metres) or ``box:SX,SY,SZ``;
            the importer projects it into each frame as the robot's box.
        height: metres from the floor to the top of the body (marker included).
        center_height: metres from the floor to a point well inside the body, the expert's
            centre a data set records (None: half the height).
        forward_speed: the cruise speed range (m/s) the simulator draws per robot.
        turn_time: the range of seconds a 90-degree turn takes in place.
        front_yaw_deg: the direction of the model's front, counter-clockwise from its x
            axis (degrees); the simulator turns the model so that its front faces the
            robot's heading.
        marker: put a 12 cm cube in the world's marker colour on top of the body (its top
            at ``height``), as the centroid method's tracked marker.
    """

    name: str
    model: str
    extent: str
    height: float
    center_height: float | None = None
    forward_speed: tuple[float, float] = (0.2, 0.3)
    turn_time: tuple[float, float] = (1.0, 2.0)
    front_yaw_deg: float = 0.0
    marker: bool = False

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("name: expected a non-empty string")
        if self.model.startswith("builtin:"):
            if self.model[len("builtin:") :] not in BUILTIN_MODELS:
                raise ValueError(
                    f"model: expected builtin:{'|builtin:'.join(BUILTIN_MODELS)} or an MJCF/URDF "
                    f"file, got {self.model!r}"
                )
        elif not self.model.lower().endswith(MODEL_SUFFIXES):
            raise ValueError(
                f"model: expected an MJCF (.xml) or URDF (.urdf) file, got {self.model!r}"
            )
        if not _EXTENT.match(self.extent.replace(" ", "")):
            raise ValueError(
                f"extent: expected 'cylinder:R,H[,R2,H2...]' or 'box:SX,SY,SZ' (metres), "
                f"got {self.extent!r}"
            )
        if not 0 < self.height <= 3.0:
            raise ValueError(f"height: expected metres in (0, 3], got {self.height}")
        if self.center_height is not None and not 0 < self.center_height < self.height:
            raise ValueError(
                f"center_height: expected metres in (0, height={self.height}), "
                f"got {self.center_height}"
            )
        for field, top in (("forward_speed", 3.0), ("turn_time", 20.0)):
            lo, hi = getattr(self, field)
            if not 0 < lo <= hi <= top:
                raise ValueError(f"{field}: expected 0 < min <= max <= {top}, got {(lo, hi)}")

    @property
    def center_z(self) -> float:
        """The height of the expert's recorded centre (m)."""
        return self.center_height if self.center_height is not None else self.height / 2

    @property
    def radius(self) -> float:
        """The radius (m) of the floor disc the extent covers about the origin."""
        kind, _, values = self.extent.replace(" ", "").partition(":")
        v = [float(x) for x in values.split(",")]
        return max(v[0::2]) if kind == "cylinder" else math.hypot(v[0], v[1]) / 2

    @property
    def builtin(self) -> str | None:
        """The name of a body the simulator builds itself, else None."""
        return self.model[len("builtin:") :] if self.model.startswith("builtin:") else None


def robot_from_file(path: str | os.PathLike) -> RobotSpec:
    """A robot from its TOML file; a bad file is one ValueError naming it and the field.

    A relative ``model`` path is read from the file's folder; the spec holds it absolute."""
    path = Path(path)
    values = read_toml(path, "robot file")
    model = values.get("model")
    if isinstance(model, str) and model and not model.startswith("builtin:"):
        resolved = (path.resolve().parent / model).resolve()
        if model.lower().endswith(MODEL_SUFFIXES) and not resolved.is_file():
            raise ValueError(f"{path}: model: no such file {resolved}")
        values["model"] = str(resolved)
    try:
        return from_dict(RobotSpec, values)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: {e}") from None


def default_ground_robot() -> RobotSpec:
    """The ground robot a config assumes when it is given none: the patrol world's."""
    return _builtin(TASK_ROBOTS["patrol"])


@functools.cache
def _builtin(name: str) -> RobotSpec:
    return robot_from_file(HERE / f"{name}.toml")


def get_robot(name_or_path: str | os.PathLike) -> RobotSpec:
    """A built-in robot by name (its file beside this module), or a robot file."""
    builtin = HERE / f"{name_or_path}.toml"
    if str(name_or_path).endswith(".toml") or not builtin.exists():
        if not str(name_or_path).endswith(".toml"):
            known = sorted(p.stem for p in HERE.glob("*.toml"))
            raise ValueError(
                f"unknown robot {name_or_path!r}; built in: {', '.join(known)}, or a .toml file"
            )
        return robot_from_file(name_or_path)
    return _builtin(str(name_or_path))


def task_robot(task_name: str) -> RobotSpec | None:
    """The robot a built-in task's world simulates (None for another task)."""
    name = TASK_ROBOTS.get(task_name)
    return get_robot(name) if name else None
