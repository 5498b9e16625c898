"""Task specifications: grids, orientations and actions of each LfO task (TOML task files)."""

from pathlib import Path

from sanet.tasks.files import builtin_task, task_from_file
from sanet.tasks.manipulation import MANIPULATION
from sanet.tasks.patrol import PATROL
from sanet.tasks.spec import TaskSpec

# One explicit table of the built-in tasks; add a task by adding its spec here.
TASKS: dict[str, TaskSpec] = {
    "patrol": PATROL,
    "manipulation": MANIPULATION,
    # a corridor with a corner (lab_bend.toml): a second building for the patrol world
    "lab_bend": builtin_task("lab_bend"),
}


def get_task(name: str) -> TaskSpec:
    """The built-in TaskSpec called ``name``, or the task of a TOML task file
    (:mod:`sanet.tasks.files`); a clear error lists the known ones."""
    if name in TASKS:
        return TASKS[name]
    if name.endswith(".toml") or Path(name).is_file():
        if not Path(name).is_file():
            raise FileNotFoundError(f"task file {name}: no such file")
        return task_from_file(name)
    raise ValueError(
        f"unknown task {name!r}; known tasks: {', '.join(sorted(TASKS))}, or a .toml task file"
    )


__all__ = ["MANIPULATION", "PATROL", "TASKS", "TaskSpec", "get_task", "task_from_file"]
