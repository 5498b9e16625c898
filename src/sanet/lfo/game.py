"""The penetration game: predict the patrollers, pick when to go, check whether it worked.

The attacker waits at its start cell (its vantage point) while it observes, then drives
along a fixed shortest path to the goal cell at ``speed``. It is **seen** when it is
inside a patroller's field of view before it reaches the goal: within ``fov_range``
metres, within ``fov_half_angle_deg`` of the patroller's heading (a Kinect-like 57
degree camera by default) and with a line of sight through free cells only (walls
block). While it waits at the start it is hidden (parked out of sight, as the paper's
observer was); only the run itself counts.

The only decision is *when* to start: a search over start times ``0, dt, 2 dt, ...,
max_wait`` seconds after the observation ends. For each candidate the planner estimates
the probability of passing unseen from Monte-Carlo predictions of each patroller:
``rollouts`` runs of the learnt policy in the patrol MDP, starting from the state and
time it last saw that patroller, each primitive taking a duration drawn from those it
measured (:class:`Durations`). Patrollers are treated as independent; the planner takes
the candidate with the highest predicted success (the earliest among equals). A search
over start times is the time-indexed MDP of the attacker collapsed to its only choice
(wait or go): once it goes, the path is fixed.

Everything is in continuous time on a grid of ``dt / substeps`` seconds; the planner
places a patroller at its state's cell centre, the truth uses the patroller's exact pose.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from sanet.lfo.mdp import PatrolMDP
from sanet.robots import RobotSpec, default_ground_robot
from sanet.tasks.spec import TaskSpec


@dataclass(frozen=True)
class GameConfig:
    """The attacker's task and the patrollers' sensing (see the module docstring)."""

    start: tuple[int, int] = (0, 2)
    goal: tuple[int, int] = (4, 5)
    speed: float = field(  # m/s: the default ground robot's top cruise speed
        default_factory=lambda: max(default_ground_robot().forward_speed)
    )
    fov_range: float = 3.0  # m
    fov_half_angle_deg: float = 28.5
    max_wait: float = 60.0  # s after the observation ends
    dt: float = 1.0 / 3.0  # s between candidate start times (the frame period)
    substeps: int = 3  # visibility checks per dt
    rollouts: int = 200
    los_step: float = 0.05  # m between line-of-sight samples

    def __post_init__(self) -> None:
        if tuple(self.start) == tuple(self.goal):
            raise ValueError("GameConfig: start and goal must differ")
        if not 0 < self.speed <= 2.0 or self.fov_range <= 0 or self.los_step <= 0:
            raise ValueError("GameConfig: speed must be in (0, 2] m/s, fov_range and los_step > 0")
        if not 0 < self.fov_half_angle_deg <= 180:
            raise ValueError("GameConfig.fov_half_angle_deg must be in (0, 180]")
        if self.max_wait < 0 or self.dt <= 0 or self.substeps < 1 or self.rollouts < 1:
            raise ValueError("GameConfig: max_wait >= 0, dt > 0, substeps >= 1, rollouts >= 1")

    @property
    def step(self) -> float:
        return self.dt / self.substeps

    @property
    def candidates(self) -> int:
        return int(math.floor(self.max_wait / self.dt + 1e-9)) + 1


# -- geometry -----------------------------------------------------------------------------
def _free(task: TaskSpec) -> np.ndarray:
    lut = np.zeros(task.grid_shape[:2], dtype=bool)
    for x, y in task.free_cells():
        lut[x, y] = True
    return lut


def line_of_sight(task: TaskSpec, p: np.ndarray, q: np.ndarray, step: float = 0.05) -> np.ndarray:
    """Whether the segments ``p -> q`` (``(N, 2)`` m) run through free cells only."""
    p, q = np.atleast_2d(p).astype(np.float64), np.atleast_2d(q).astype(np.float64)
    n = int(math.ceil(float(np.max(np.linalg.norm(q - p, axis=1), initial=0.0)) / step)) + 1
    t = np.linspace(0.0, 1.0, max(n, 2))
    pts = p[:, None, :] + t[None, :, None] * (q - p)[:, None, :]  # (N, n, 2)
    idx = np.floor((pts - np.asarray(task.origin[:2])) / np.asarray(task.cell_size[:2]))
    idx = idx.astype(np.int64)
    nx, ny = task.grid_shape[:2]
    inside = (idx[..., 0] >= 0) & (idx[..., 0] < nx) & (idx[..., 1] >= 0) & (idx[..., 1] < ny)
    free = _free(task)
    ok = np.zeros(idx.shape[:2], dtype=bool)
    ok[inside] = free[idx[..., 0][inside], idx[..., 1][inside]]
    return ok.all(1)


def sees(
    task: TaskSpec, pos: np.ndarray, yaw: np.ndarray, target: np.ndarray, cfg: GameConfig
) -> np.ndarray:
    """Whether observers at ``pos (N, 2)`` facing ``yaw (N,)`` see points ``target (N, 2)``."""
    pos, target = np.atleast_2d(pos), np.atleast_2d(target)
    d = target - pos
    dist = np.linalg.norm(d, axis=1)
    off = np.abs(np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - np.asarray(yaw)))))
    cand = (dist <= cfg.fov_range) & (off <= math.radians(cfg.fov_half_angle_deg))
    out = np.zeros(len(pos), dtype=bool)
    if cand.any():
        out[cand] = line_of_sight(task, pos[cand], target[cand], cfg.los_step)
    return out


def attacker_path(task: TaskSpec, start: tuple[int, int], goal: tuple[int, int]) -> list:
    """A shortest 4-connected path of free cells from ``start`` to ``goal`` (BFS, E/N/W/S order)."""
    free = set(task.free_cells())
    for name, c in (("start", start), ("goal", goal)):
        if tuple(c) not in free:
            raise ValueError(f"the attacker's {name} {tuple(c)} is not a free cell of {task.name}")
    prev: dict = {tuple(start): None}
    todo = deque([tuple(start)])
    while todo:
        c = todo.popleft()
        if c == tuple(goal):
            break
        for dx, dy in ((1, 0), (0, 1), (-1, 0), (0, -1)):
            n = (c[0] + dx, c[1] + dy)
            if n in free and n not in prev:
                prev[n] = c
                todo.append(n)
    if tuple(goal) not in prev:
        raise ValueError(f"no path of free cells from {tuple(start)} to {tuple(goal)}")
    path, c = [], tuple(goal)
    while c is not None:
        path.append(c)
        c = prev[c]
    return path[::-1]


def path_track(task: TaskSpec, cells: list, speed: float, step: float) -> np.ndarray:
    """Attacker positions ``(J, 2)`` every ``step`` seconds from the start to the goal centre."""
    pts = np.array([task.cell_center(c) for c in cells], dtype=np.float64)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.append(np.arange(0.0, along[-1], speed * step), along[-1])
    return np.stack([np.interp(s, along, pts[:, 0]), np.interp(s, along, pts[:, 1])], 1)


def interpolate_poses(times: np.ndarray, poses: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Poses ``(T, K, 3)`` (x, y, yaw) at times ``at``, linear between ``poses (F, K, 3)``."""
    times, poses = np.asarray(times), np.asarray(poses, dtype=np.float64)
    if np.min(at) < times[0] - 1e-9 or np.max(at) > times[-1] + 1e-9:
        raise ValueError(
            f"the patrol is known for t = {times[0]:.1f}..{times[-1]:.1f} s, "
            f"the game needs {np.min(at):.1f}..{np.max(at):.1f} s"
        )
    out = np.empty((len(at), poses.shape[1], 3))
    for k in range(poses.shape[1]):
        yaw = np.unwrap(poses[:, k, 2])
        for i, v in enumerate((poses[:, k, 0], poses[:, k, 1], yaw)):
            out[:, k, i] = np.interp(at, times, v)
    return out


# -- the patrollers' predicted and true positions ------------------------------------------
@dataclass(frozen=True)
class Durations:
    """Seconds each primitive takes, per action: the measured ones, else a prior value."""

    samples: dict[int, tuple[float, ...]]
    prior: dict[int, float]
    DWELL_S: ClassVar[float] = 1.8  # s: the simulated patrollers' mean stop_time

    @classmethod
    def from_observed(
        cls, mdp: PatrolMDP, observed: dict[int, list[float]], robot: RobotSpec | None = None
    ) -> Durations:
        """Measured durations, with a prior for an action never measured from the
        patrollers' ``robot`` (default: the default ground robot): a cell at its mean
        cruise speed, a 90-degree turn in its mean turn time, ``DWELL_S`` per dwell."""
        robot = robot or default_ground_robot()
        cell = float(np.mean(mdp.task.cell_size))
        turn = float(np.mean(robot.turn_time))
        prior = {a: cls.DWELL_S for a in range(mdp.num_actions)}
        prior[mdp.forward] = cell / float(np.mean(robot.forward_speed))
        prior[mdp.turn_left] = prior[mdp.turn_right] = turn
        samples = {a: tuple(float(d) for d in v if d > 0) for a, v in observed.items()}
        return cls(samples, prior)

    def sample(self, actions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        out = np.empty(len(actions))
        for a in np.unique(actions):
            sel = actions == a
            pool = self.samples.get(int(a), ())
            if pool:
                out[sel] = rng.choice(np.asarray(pool), int(sel.sum()))
            else:
                out[sel] = self.prior[int(a)] * rng.uniform(0.9, 1.1, int(sel.sum()))
        return out


def predict_states(
    mdp: PatrolMDP,
    policy: np.ndarray,
    durations: Durations,
    start_state: int,
    start_time: float,
    at: np.ndarray,
    rollouts: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Predicted states ``(R, T)`` of a patroller at times ``at`` (one row per rollout).

    The rollouts start at ``start_time`` in ``start_state`` (``-1``: never seen, a uniform
    state) part-way through a primitive (its remaining share uniform). A primitive from
    ``s`` to ``s'`` shows ``s'`` from its half-way point on (cells change half-way).
    """
    at = np.asarray(at, dtype=np.float64)
    R = rollouts
    if start_state < 0 or not np.isfinite(start_time):
        state = rng.integers(mdp.num_states, size=R)
        start_time = float(at[0])
    else:
        state = np.full(R, int(start_state))
    t = np.full(R, float(start_time))
    switch_t, switch_s = [np.full(R, -np.inf)], [state.copy()]
    first = True
    while t.min() <= at[-1]:
        cum = np.cumsum(policy[state], axis=1)
        action = np.minimum((rng.random(R)[:, None] > cum).sum(1), mdp.num_actions - 1)
        d = durations.sample(action, rng)
        if first:
            d *= rng.random(R)
            first = False
        nxt = mdp.sample_next(state, action, rng)
        switch_t.append(t + d / 2)
        switch_s.append(nxt)
        t, state = t + d, nxt
    st, ss = np.stack(switch_t, 1), np.stack(switch_s, 1)  # (R, M), times increase per row
    out = np.empty((R, len(at)), dtype=np.int64)
    for r in range(R):
        out[r] = ss[r, np.searchsorted(st[r], at, side="right") - 1]
    return out


def visibility_table(mdp: PatrolMDP, track: np.ndarray, cfg: GameConfig) -> np.ndarray:
    """``(S, J)``: whether a patroller in state s (at its cell centre) sees ``track[j]``."""
    S, J = mdp.num_states, len(track)
    pos = np.repeat(mdp.position_of_state(np.arange(S)), J, axis=0)
    yaw = np.repeat(mdp.yaw_of_state(np.arange(S)), J)
    return sees(mdp.task, pos, yaw, np.tile(track, (S, 1)), cfg).reshape(S, J)


def _candidate_index(cfg: GameConfig, J: int) -> np.ndarray:
    return np.arange(cfg.candidates)[:, None] * cfg.substeps + np.arange(J)[None, :]


def plan_success(vis: np.ndarray, predictions: list[np.ndarray], cfg: GameConfig) -> np.ndarray:
    """Predicted probability of passing unseen for every candidate start time."""
    J = vis.shape[1]
    idx = _candidate_index(cfg, J)  # (C, J) fine-grid index of path step j
    p = np.ones(cfg.candidates)
    for pred in predictions:
        seen = vis[pred[:, idx], np.arange(J)].any(2)  # (R, C)
        p *= 1.0 - seen.mean(0)
    return p


def true_safety(
    task: TaskSpec, poses: np.ndarray, track: np.ndarray, cfg: GameConfig
) -> np.ndarray:
    """For every candidate start, whether the attacker really passes unseen.

    ``poses (T, K, 3)``: the patrollers' exact x, y, yaw on the game's fine grid (``T`` at
    least ``(candidates - 1) * substeps + J``).
    """
    J = len(track)
    idx = _candidate_index(cfg, J)
    if poses.shape[0] < idx.max() + 1:
        raise ValueError(f"poses cover {poses.shape[0]} steps, the game needs {idx.max() + 1}")
    seen = np.zeros(idx.shape, dtype=bool)
    for k in range(poses.shape[1]):
        p = poses[idx.ravel(), k]
        tgt = np.tile(track, (cfg.candidates, 1))
        seen |= sees(task, p[:, :2], p[:, 2], tgt, cfg).reshape(idx.shape)
    return ~seen.any(1)
