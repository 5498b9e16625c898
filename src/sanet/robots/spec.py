"""The :class:`RobotSpec` of an observed robot and the files it is read from."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from sanet.settings import from_dict

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

HERE = Path(__file__).resolve().parent
_EXTENT = re.compile(r"^(cylinder|box):\d+(\.\d*)?(,\d+(\.\d*)?)*$")

#: the robot each built-in task's world simulates
TASK_ROBOTS = {"patrol": "turtlebot", "manipulation": "arm_effector"}


@dataclass(frozen=True)
class RobotSpec:
    """An observed robot's body as sanet reads it.

    Attributes:
        name: the robot's name.
        extent: its volume about its origin (ground robots: on the floor at the body's
            centre, x forward; end effectors: the tool point), ``cylinder:R,H[,R2,H2...]``
            (stacked cylinders, radius and top height each, metres) or ``box:SX,SY,SZ``;
            the importer projects it into each frame as the robot's box.
    """

    name: str
    extent: str

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("name: expected a non-empty string")
        if not _EXTENT.match(self.extent.replace(" ", "")):
            raise ValueError(
                f"extent: expected 'cylinder:R,H[,R2,H2...]' or 'box:SX,SY,SZ' (metres), "
                f"got {self.extent!r}"
            )


def robot_from_file(path: str | os.PathLike) -> RobotSpec:
    """A robot from its TOML file; a bad file is one ValueError naming it and the field."""
    path = Path(path)
    try:
        values = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such robot file") from None
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not TOML ({e})") from None
    try:
        return from_dict(RobotSpec, values)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: {e}") from None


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
    return robot_from_file(builtin)


def task_robot(task_name: str) -> RobotSpec | None:
    """The robot a built-in task's world simulates (None for another task)."""
    name = TASK_ROBOTS.get(task_name)
    return get_robot(name) if name else None
