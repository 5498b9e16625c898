"""The patrol MDP: states (cell, heading) of a task's hallway grid, the four patrol actions.

This is the decision-level model of a patroller that the inverse RL learns in and the
attacker predicts with (Bogert & Doshi's hallway patrol MDP):

* **states**: every free cell of the task's ``cell_map`` (``'.'``) times every heading
  of ``task.orientations`` (PATROL: 66 cells x N, E, S, W = 264 states);
* **actions**: the task's actions (``forward``, ``stop``, ``turn_left``, ``turn_right``);
* **transitions**: one step is one motion primitive of the patrol world
  (:mod:`sanet.sim.patrol_motion`): ``forward`` drives to the neighbouring cell the
  heading points at, ``turn_left``/``turn_right`` rotate 90 degrees on the spot,
  ``stop`` dwells. A wall (a ``'#'`` cell or the grid's edge) blocks ``forward``: the
  robot stays where it is. Deterministic by default; with ``slip`` > 0 the intended
  primitive fails with that probability and one of the other three happens instead
  (uniformly), the usual noisy-actuation variant of the patrol MDP.

A step is a primitive, not a frame: at the 3 Hz of the recorded sets one ``forward``
spans about 7 frames (0.5 m at 0.2-0.3 m/s plus braking), a turn 3-6 and a dwell 2-9.
:mod:`sanet.lfo.primitives` turns per-frame labels into such steps, and the time a
step takes is carried beside the MDP (:class:`sanet.lfo.game.Durations`), not in it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sanet.tasks.spec import TaskSpec

REQUIRED_ACTIONS = ("forward", "stop", "turn_left", "turn_right")


@dataclass(frozen=True)
class MDPConfig:
    """Options of the patrol MDP: ``slip`` is the probability that a primitive fails."""

    slip: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.slip < 1.0:
            raise ValueError(f"MDPConfig.slip must be in [0, 1), got {self.slip}")


class PatrolMDP:
    """States, actions and transition model of a planar task's hallway (see module docstring).

    Attributes:
        cells: the free cells ``(ix, iy)``, in the order of :meth:`TaskSpec.free_cells`.
        successor: ``(S, A)`` state reached by each primitive when it does not slip.
        blocked: ``(S,)`` True where a wall blocks ``forward``.
        outcome: ``(A, A)`` probability that intended action ``a`` executes as ``b``.
    """

    def __init__(self, task: TaskSpec, config: MDPConfig | None = None):
        if not task.motion_model.heading or task.ndim != 2:
            raise ValueError(f"the patrol MDP needs a planar 2D task, got {task.name!r}")
        missing = set(REQUIRED_ACTIONS) - set(task.actions)
        if missing:
            raise ValueError(f"task {task.name!r} lacks the patrol actions {sorted(missing)}")
        self.task, self.config = task, config or MDPConfig()
        self.actions = task.actions
        self.forward, self.stop = task.actions.index("forward"), task.actions.index("stop")
        self.turn_left = task.actions.index("turn_left")
        self.turn_right = task.actions.index("turn_right")
        self.cells = task.free_cells()
        self._cell_index = {c: i for i, c in enumerate(self.cells)}
        yaws = np.asarray(task.orientation_yaws, dtype=np.float64)
        self.headings = task.orientations
        self.steps = np.stack([np.rint(np.cos(yaws)), np.rint(np.sin(yaws))], 1).astype(np.int64)
        if np.any(np.abs(self.steps).sum(1) != 1):
            raise ValueError(f"task {task.name!r}: every heading must point along a grid axis")
        self.left_of = np.array([self._rotated(yaws, i, math.pi / 2) for i in range(len(yaws))])
        self.right_of = np.array([self._rotated(yaws, i, -math.pi / 2) for i in range(len(yaws))])
        self.num_headings = len(yaws)
        self.num_states = len(self.cells) * self.num_headings
        self.num_actions = len(self.actions)
        self.successor, self.blocked = self._successors()
        a, p = self.num_actions, self.config.slip
        self.outcome = np.full((a, a), p / (a - 1)) if a > 1 else np.ones((1, 1))
        np.fill_diagonal(self.outcome, 1.0 - p if a > 1 else 1.0)

    @staticmethod
    def _rotated(yaws: np.ndarray, i: int, by: float) -> int:
        d = np.abs(np.angle(np.exp(1j * (yaws - (yaws[i] + by)))))
        j = int(d.argmin())
        if d[j] > 1e-6:
            raise ValueError("headings must be closed under 90-degree turns")
        return j

    # -- indexing ---------------------------------------------------------------------------
    def state(self, cell: tuple[int, int], heading: int) -> int:
        """Index of state (cell, heading); ValueError for a wall cell or a bad heading."""
        i = self._cell_index.get((int(cell[0]), int(cell[1])))
        if i is None or not 0 <= heading < self.num_headings:
            raise ValueError(
                f"({cell}, heading {heading}) is not a state of the {self.task.name} MDP"
            )
        return i * self.num_headings + int(heading)

    def states_of(self, cells: np.ndarray, headings: np.ndarray) -> np.ndarray:
        """State indices of ``(N, 2)`` cells and ``(N,)`` headings; ``-1`` where there is none."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        headings = np.asarray(headings, dtype=np.int64).reshape(-1)
        nx, ny = self.task.grid_shape
        lut = np.full((nx, ny), -1, dtype=np.int64)
        for i, (x, y) in enumerate(self.cells):
            lut[x, y] = i
        ok = (cells[:, 0] >= 0) & (cells[:, 0] < nx) & (cells[:, 1] >= 0) & (cells[:, 1] < ny)
        ok &= (headings >= 0) & (headings < self.num_headings)
        idx = np.full(len(cells), -1, dtype=np.int64)
        ci = lut[cells[ok, 0], cells[ok, 1]]
        idx[np.flatnonzero(ok)] = np.where(ci >= 0, ci * self.num_headings + headings[ok], -1)
        return idx

    def cell_of_state(self, s: int | np.ndarray) -> np.ndarray:
        """``(..., 2)`` cells of state indices."""
        return np.asarray(self.cells, dtype=np.int64)[np.asarray(s) // self.num_headings]

    def heading_of_state(self, s: int | np.ndarray) -> np.ndarray:
        return np.asarray(s) % self.num_headings

    def yaw_of_state(self, s: int | np.ndarray) -> np.ndarray:
        return np.asarray(self.task.orientation_yaws)[self.heading_of_state(s)]

    def position_of_state(self, s: int | np.ndarray) -> np.ndarray:
        """``(..., 2)`` world coordinates (m) of the centres of the states' cells."""
        c = self.cell_of_state(s)
        o, cs = np.asarray(self.task.origin), np.asarray(self.task.cell_size)
        return o + (c + 0.5) * cs

    # -- dynamics ---------------------------------------------------------------------------
    def _successors(self) -> tuple[np.ndarray, np.ndarray]:
        S, H = self.num_states, self.num_headings
        succ = np.zeros((S, self.num_actions), dtype=np.int64)
        blocked = np.zeros(S, dtype=bool)
        for ci, (x, y) in enumerate(self.cells):
            for h in range(H):
                s = ci * H + h
                dx, dy = self.steps[h]
                ahead = self._cell_index.get((x + int(dx), y + int(dy)))
                blocked[s] = ahead is None
                succ[s] = s  # stop, and any action this task adds, stays
                succ[s, self.forward] = s if ahead is None else ahead * H + h
                succ[s, self.turn_left] = ci * H + int(self.left_of[h])
                succ[s, self.turn_right] = ci * H + int(self.right_of[h])
        return succ, blocked

    def transition_matrix(self) -> np.ndarray:
        """Dense ``(S, A, S)`` transition probabilities (for checks and small tasks)."""
        S, A = self.num_states, self.num_actions
        P = np.zeros((S, A, S))
        for a in range(A):
            for b in range(A):
                np.add.at(P, (np.arange(S), a, self.successor[:, b]), self.outcome[a, b])
        return P

    def expected_next(self, values: np.ndarray) -> np.ndarray:
        """``E[values(s') | s, a]`` as ``(S, A, ...)`` for state values ``(S, ...)``."""
        nxt = values[self.successor]  # (S, B, ...) value after executed action b
        if self.config.slip == 0:  # outcome is the identity: the inner loop of value iteration
            return nxt
        return np.einsum("ab,sb...->sa...", self.outcome, nxt)

    def sample_next(self, states: np.ndarray, actions: np.ndarray, rng: np.random.Generator):
        """Successor states of ``(N,)`` states and intended actions, slipping as configured."""
        executed = np.asarray(actions)
        if self.config.slip > 0:
            cum = np.cumsum(self.outcome[executed], axis=1)
            executed = (rng.random(len(executed))[:, None] > cum).sum(1)
            executed = np.minimum(executed, self.num_actions - 1)
        return self.successor[np.asarray(states), executed]


def route_policy(mdp: PatrolMDP, cells: list[tuple[int, int]], turn_sign: int) -> dict[int, int]:
    """The patrol world's controller as a deterministic policy: ``{state: action}``.

    For the states a patroller on the cyclic route ``cells`` passes through (every route
    cell with the headings it arrives with and turns through), the primitive
    :func:`sanet.sim.patrol_motion.plan_route` executes next: ``forward`` when facing the
    next cell, else a 90-degree turn towards it (a reversal is two turns in the route's
    ``turn_sign`` direction, +1 = left). Dwell stops are left out: the controller stops at
    random, which no deterministic policy states.
    """
    if turn_sign not in (1, -1):
        raise ValueError("turn_sign must be +1 (left) or -1 (right)")
    n = len(cells)
    if n < 2:
        raise ValueError("a route needs at least two cells")
    policy: dict[int, int] = {}
    for i, c in enumerate(cells):
        prev, nxt = cells[i - 1], cells[(i + 1) % n]
        h_in = _heading_towards(mdp, prev, c)
        h_out = _heading_towards(mdp, c, nxt)
        h = h_in
        for _ in range(4):
            if h == h_out:
                break
            quarter = _quarter_turns(mdp, h, h_out)
            left = quarter > 0 if abs(quarter) == 1 else turn_sign > 0
            policy[mdp.state(c, h)] = mdp.turn_left if left else mdp.turn_right
            h = int(mdp.left_of[h] if left else mdp.right_of[h])
        policy[mdp.state(c, h_out)] = mdp.forward
    return policy


def _heading_towards(mdp: PatrolMDP, a: tuple[int, int], b: tuple[int, int]) -> int:
    d = (int(b[0]) - int(a[0]), int(b[1]) - int(a[1]))
    for h, step in enumerate(mdp.steps):
        if (int(step[0]), int(step[1])) == d:
            return h
    raise ValueError(f"route cells {a} and {b} are not 4-neighbours")


def _quarter_turns(mdp: PatrolMDP, h: int, target: int) -> int:
    """Signed number of 90-degree turns (+ = left) from heading ``h`` to ``target``, in
    -2..2 (+-2: a reversal)."""
    yaws = mdp.task.orientation_yaws
    return round(math.remainder(yaws[target] - yaws[h], 2 * math.pi) / (math.pi / 2))
