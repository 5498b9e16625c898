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

from sanet.tasks.files import builtin_task

# the task's fields (grid, headings, actions, the hallway's byte map) are in patrol.toml
PATROL = builtin_task("patrol")
PATROL_MAP = PATROL.cell_map
