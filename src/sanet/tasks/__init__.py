"""Task specifications: grids, orientations and actions of each LfO task."""

from sanet.tasks.manipulation import MANIPULATION
from sanet.tasks.patrol import PATROL
from sanet.tasks.spec import TaskSpec

# One explicit table of the built-in tasks; add a task by adding its spec here.
TASKS: dict[str, TaskSpec] = {"patrol": PATROL, "manipulation": MANIPULATION}


def get_task(name: str) -> TaskSpec:
    """The built-in TaskSpec called ``name``; a clear error lists the known ones."""
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(
            f"unknown task {name!r}; known tasks: {', '.join(sorted(TASKS))}"
        ) from None


__all__ = ["MANIPULATION", "PATROL", "TASKS", "TaskSpec", "get_task"]
