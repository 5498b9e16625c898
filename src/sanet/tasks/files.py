"""Tasks described in files: a TOML file with a :class:`~sanet.tasks.spec.TaskSpec`'s fields.

The built-in tasks are such files (``patrol.toml``, ``manipulation.toml`` beside this
module), so a lab's own task is written the same way and accepted wherever a task name is
(``sanet import --task my_task.toml``, ``sanet export --task ...``); a data set records
its task in its ``meta.json``, so training and evaluation need no file. A bad file is one
line naming the file, the field and what was expected.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from sanet.settings import read_toml
from sanet.tasks.motion import MOTIONS
from sanet.tasks.spec import TaskSpec

HERE = Path(__file__).resolve().parent


def _numbers(n: tuple[int, ...], kind: type) -> tuple[str, Any]:
    what = f"a list of {' or '.join(map(str, n))} {'integers' if kind is int else 'numbers'}"

    def ok(v: Any) -> bool:
        good = (int,) if kind is int else (int, float)
        items_ok = all(isinstance(x, good) and not isinstance(x, bool) for x in v)
        return isinstance(v, list) and len(v) in n and items_ok

    return what, ok


def _strings(what: str) -> tuple[str, Any]:
    return what, lambda v: isinstance(v, list) and v and all(isinstance(x, str) for x in v)


def _number() -> tuple[str, Any]:
    return "a number", lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)


#: each field of a task file: (what is expected, its check)
FIELDS: dict[str, tuple[str, Any]] = {
    "name": ("a string", lambda v: isinstance(v, str) and v != ""),
    "grid_shape": _numbers((2, 3), int),
    "cell_size": _numbers((2, 3), float),
    "origin": _numbers((2, 3), float),
    "orientations": _strings("a list of orientation names"),
    "orientation_yaws": ("a list of yaws (radians)", lambda v: _numbers((len(v),), float)[1](v)),
    "actions": _strings("a list of action names"),
    "motion": (" or ".join(map(repr, MOTIONS)), lambda v: v in MOTIONS),
    "cell_map": _strings("a list of rows of '.' (free) and '#' (wall)"),
    "stop_action": ("an action name", lambda v: isinstance(v, str)),
    "linear_threshold": _number(),
    "angular_threshold": _number(),
}
REQUIRED = ("name", "grid_shape", "cell_size", "origin", "orientations", "actions")


def task_from_file(path: str | os.PathLike) -> TaskSpec:
    """The TaskSpec of a TOML task file (see module docstring)."""
    path = Path(path)
    d = read_toml(path, "task file")
    unknown = sorted(set(d) - set(FIELDS))
    if unknown:
        raise ValueError(
            f"{path}: unknown field {unknown[0]!r}; a task file has {', '.join(FIELDS)}"
        )
    missing = [k for k in REQUIRED if k not in d]
    if missing:
        raise ValueError(f"{path}: field {missing[0]!r} is missing ({FIELDS[missing[0]][0]})")
    for k, v in d.items():
        what, ok = FIELDS[k]
        if not ok(v):
            raise ValueError(f"{path}: field {k!r}: expected {what}, got {v!r}")
    try:
        return TaskSpec.from_dict(d)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


def builtin_task(name: str) -> TaskSpec:
    """A task file shipped with the package (``name.toml`` beside this module)."""
    return task_from_file(HERE / f"{name}.toml")
