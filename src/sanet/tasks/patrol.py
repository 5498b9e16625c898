"""The patrol task: TurtleBots patrolling a hallway, watched by a static observer (paper 4.1).

Bogert & Doshi's patrolling domain as the paper's lab models it: the hallway is a byte map
of corridor cells, the state is a robot's cell ``(X, Y)`` plus one of four headings, and
the four actions are ``forward``, ``stop``, ``turn_left`` and ``turn_right`` (a planar task:
the action of a frame comes from the robot's speed and yaw rate, see
:mod:`sanet.labeling`). Grid: 18 x 6 cells of 0.5 m, origin at the lower corner of cell
``(0, 0)``, x along the main corridor. The simulated hallway (:mod:`sanet.sim.hallway`) is
built from :data:`PATROL_MAP`.
"""

from __future__ import annotations

import math

from sanet.tasks.spec import TaskSpec


def _deg(*a: float) -> tuple[float, ...]:
    return tuple(math.radians(x) for x in a)


# The hallway (a Bogert & Doshi style byte map), 18 x 6 cells of 0.5 m:
# a 1.5 m wide main corridor (y = 1..3) with two side corridors.  Rows from y = 5 down to y = 0.
PATROL_MAP = (
    "####..######..####",
    "####..######..####",
    "..................",
    "..................",
    "..................",
    "####..######..####",
)

PATROL = TaskSpec(
    name="patrol",
    grid_shape=(18, 6),
    cell_size=(0.5, 0.5),
    origin=(0.0, 0.0),
    orientations=("N", "E", "S", "W"),
    orientation_yaws=_deg(90.0, 0.0, -90.0, 180.0),
    actions=("forward", "stop", "turn_left", "turn_right"),
    motion="planar",
    cell_map=PATROL_MAP,
    stop_action="stop",
)
