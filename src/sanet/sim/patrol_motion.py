"""Patrol behaviour: cyclic routes on the cell grid, executed with the four actions.

A patroller stands at a cell centre facing one of the four headings. It repeats: turn
(90 degrees left or right; a reversal is two turns in the route's turning direction)
until it faces the next cell of its route, drive forward one cell, and sometimes dwell
(stop) for a while. Motions have trapezoidal velocity profiles (short acceleration and
braking), so the motion is smooth and continuous between cells; the cruise speed
(0.2-0.3 m/s) and the time per 90-degree turn (1-2 s) are drawn per patroller and
episode, with a little jitter per move.

Routes never share a cell and stay at least one cell apart from each other or run in
adjacent lanes, so two patrollers pass (and occlude each other) without colliding. The
whole motion is a pure function of the route and the random generator; it is sampled
analytically at any times, which is how the frames (and the human walker's collision
look-ahead) read it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from sanet.tasks.spec import TaskSpec

Cell = tuple[int, int]


@dataclass(frozen=True)
class MotionConfig:
    """Speeds and dwell behaviour of the patrollers.

    ``forward_speed`` (m/s cruise) and ``turn_time`` (s per 90 degrees), each a range drawn
    per patroller and episode, are the robot file's when None (:class:`sanet.robots.RobotSpec`);
    a value here overrides the robot's for one data set."""

    forward_speed: tuple[float, float] | None = None
    turn_time: tuple[float, float] | None = None
    accel_time: float = 0.3  # s to reach cruise speed (and to brake)
    jitter: float = 0.08  # relative variation of each move's speed
    stop_probability: float = 0.2  # chance to dwell on reaching a cell
    stop_time: tuple[float, float] = (0.6, 3.0)  # s

    def __post_init__(self) -> None:
        for name in ("forward_speed", "turn_time", "stop_time"):
            value = getattr(self, name)
            if value is None:
                continue
            lo, hi = value
            if not 0 < lo <= hi:
                raise ValueError(f"MotionConfig.{name} must be 0 < min <= max, got {(lo, hi)}")
        if self.forward_speed is not None and self.forward_speed[1] > 3.0:
            raise ValueError(
                f"MotionConfig.forward_speed above 3 m/s is not a patrol, got {self.forward_speed}"
            )
        shortest_turn = self.turn_time[0] if self.turn_time is not None else math.inf
        if not 0 <= self.accel_time <= 0.5 * shortest_turn:
            raise ValueError("accel_time must be in [0, turn_time_min / 2]")
        if not 0 <= self.jitter < 0.5 or not 0 <= self.stop_probability < 1:
            raise ValueError("jitter must be in [0, 0.5) and stop_probability in [0, 1)")

    def for_robot(self, forward_speed: tuple[float, float], turn_time: tuple[float, float]):
        """This config with a robot's speed ranges where it leaves them None."""
        return replace(
            self,
            forward_speed=self.forward_speed or tuple(forward_speed),
            turn_time=self.turn_time or tuple(turn_time),
        )


@dataclass(frozen=True)
class Route:
    """A cyclic sequence of 4-adjacent cells; ``turn_sign`` +1 reverses by turning left."""

    name: str
    cells: tuple[Cell, ...]
    turn_sign: int = 1

    def __post_init__(self) -> None:
        if len(self.cells) < 2:
            raise ValueError(f"route {self.name!r} needs at least two cells")
        for a, b in zip(self.cells, self.cells[1:] + self.cells[:1], strict=True):
            if abs(a[0] - b[0]) + abs(a[1] - b[1]) != 1:
                raise ValueError(f"route {self.name!r}: cells {a} and {b} are not neighbours")
        if self.turn_sign not in (1, -1):
            raise ValueError("turn_sign must be +1 (left) or -1 (right)")


def loop_route(name: str, x0: int, x1: int, y0: int, y1: int, left: bool) -> Route:
    """The perimeter of the cell rectangle ``[x0, x1] x [y0, y1]``; ``left`` = counter-clockwise
    (every corner a left turn), otherwise clockwise (right turns)."""
    if x1 <= x0 or y1 <= y0:
        raise ValueError("a loop needs x0 < x1 and y0 < y1")
    ring = [(x, y0) for x in range(x0, x1)] + [(x1, y) for y in range(y0, y1)]
    ring += [(x, y1) for x in range(x1, x0, -1)] + [(x0, y) for y in range(y1, y0, -1)]
    return Route(name, tuple(ring if left else ring[:1] + ring[:0:-1]), 1 if left else -1)


def shuttle_route(name: str, x0: int, x1: int, y: int, left: bool) -> Route:
    """Back and forth along row ``y`` between ``x0`` and ``x1``, reversing with two turns."""
    if x1 - x0 < 2:
        raise ValueError("a shuttle needs at least three cells")
    cells = [(x, y) for x in range(x0, x1 + 1)] + [(x, y) for x in range(x1 - 1, x0, -1)]
    return Route(name, tuple(cells), 1 if left else -1)


@dataclass(frozen=True)
class Segment:
    """One motion: from pose (x0, y0, yaw0) at t0 to (x1, y1, yaw1) at t1 (yaw unwrapped)."""

    t0: float
    t1: float
    start: tuple[float, float, float]
    end: tuple[float, float, float]
    action: str  # forward, stop, turn_left, turn_right


def _heading(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


def plan_route(
    task: TaskSpec, route: Route, rng: np.random.Generator, cfg: MotionConfig, duration: float
) -> list[Segment]:
    """Motion segments covering ``[0, duration]`` seconds, starting at a random phase
    (``cfg`` with its speed ranges set: :meth:`MotionConfig.for_robot`)."""
    if cfg.forward_speed is None or cfg.turn_time is None:
        raise ValueError("plan_route needs the motion's speed ranges: MotionConfig.for_robot")
    speed = rng.uniform(*cfg.forward_speed)
    turn_time = rng.uniform(*cfg.turn_time)
    n = len(route.cells)
    i = int(rng.integers(n))
    here = task.cell_center(route.cells[i])
    yaw = _heading(here, task.cell_center(route.cells[(i + 1) % n]))
    t = -float(rng.uniform(0.0, 6.0))  # start mid-way through some motion
    segs: list[Segment] = []

    def push(action: str, dt: float, end: tuple[float, float, float]) -> None:
        nonlocal t
        segs.append(Segment(t, t + dt, (*here, yaw), end, action))
        t += dt

    while t < duration:
        nxt = task.cell_center(route.cells[(i + 1) % n])
        quarter = round(math.remainder(_heading(here, nxt) - yaw, 2 * math.pi) / (math.pi / 2))
        turns = (
            [route.turn_sign] * 2
            if abs(quarter) == 2
            else [int(math.copysign(1, quarter))] * abs(quarter)
        )
        for s in turns:
            dt = turn_time * (1 + rng.uniform(-cfg.jitter, cfg.jitter))
            push("turn_left" if s > 0 else "turn_right", dt, (*here, yaw + s * math.pi / 2))
            yaw += s * math.pi / 2
        dist = math.dist(here, nxt)
        v = speed * (1 + rng.uniform(-cfg.jitter, cfg.jitter))
        push("forward", dist / v + cfg.accel_time, (*nxt, yaw))
        here, i = nxt, (i + 1) % n
        if rng.random() < cfg.stop_probability:
            push("stop", float(rng.uniform(*cfg.stop_time)), (*here, yaw))
    return segs


def _profile(tau: np.ndarray, total: np.ndarray, accel: float) -> np.ndarray:
    """Trapezoidal-velocity progress 0..1 at time ``tau`` into a motion of length ``total``."""
    ta = np.minimum(accel, total / 2)
    vmax = 1.0 / np.maximum(total - ta, 1e-9)
    rise = 0.5 * vmax / np.maximum(ta, 1e-9) * tau**2
    cruise = vmax * (tau - ta / 2)
    fall = 1.0 - 0.5 * vmax / np.maximum(ta, 1e-9) * (total - tau) ** 2
    s = np.where(tau < ta, rise, np.where(tau > total - ta, fall, cruise))
    return np.clip(s, 0.0, 1.0)


def sample_segments(segs: list[Segment], times: np.ndarray, accel: float) -> np.ndarray:
    """Poses ``(T, 3)`` = x, y, yaw (wrapped to [-pi, pi)) at ``times``."""
    times = np.asarray(times, dtype=np.float64)
    t0 = np.array([s.t0 for s in segs])
    t1 = np.array([s.t1 for s in segs])
    if len(segs) == 0 or times.min() < t0[0] or times.max() > t1[-1]:
        raise ValueError("times fall outside the planned motion")
    k = np.clip(np.searchsorted(t0, times, side="right") - 1, 0, len(segs) - 1)
    start = np.array([s.start for s in segs])[k]
    end = np.array([s.end for s in segs])[k]
    total = (t1 - t0)[k]
    s = _profile(times - t0[k], total, accel)[:, None]
    pose = start + (end - start) * s
    pose[:, 2] = (pose[:, 2] + math.pi) % (2 * math.pi) - math.pi
    return pose


def segment_actions(segs: list[Segment], times: np.ndarray) -> np.ndarray:
    """The commanded action at each time (for checks; labels come from the poses)."""
    t0 = np.array([s.t0 for s in segs])
    k = np.clip(np.searchsorted(t0, np.asarray(times), side="right") - 1, 0, len(segs) - 1)
    return np.array([segs[j].action for j in k])


# -- a walking human that yields to the patrollers --------------------------------------------
@dataclass(frozen=True)
class WalkerConfig:
    """A pedestrian walking back and forth along a line across the main corridor."""

    speed: tuple[float, float] = (0.9, 1.3)  # m/s
    pause: tuple[float, float] = (0.5, 2.5)  # s at each end of the line
    clearance: float = 0.5  # m between the walker's line and any patroller while crossing
    stride: float = 1.3  # m per gait cycle
    dt: float = 0.05  # planning step (s)


def plan_walker(
    line_x: float,
    y_ends: tuple[float, float],
    zone: tuple[float, float],
    patrollers: list[list[Segment]],
    accel: float,
    rng: np.random.Generator,
    duration: float,
    cfg: WalkerConfig = WalkerConfig(),
) -> dict[str, np.ndarray]:
    """Walker track on a ``dt`` grid: ``t, x, y, yaw, phase, walking``.

    The walker moves along ``x = line_x`` between ``y_ends``; before entering the
    crossing ``zone`` (y interval of the main corridor) it waits until every patroller
    stays at least ``clearance`` away from its line for the whole crossing.
    """
    speed = rng.uniform(*cfg.speed)
    n = int(math.ceil(duration / cfg.dt)) + 1
    t = np.arange(n) * cfg.dt
    horizon = (zone[1] - zone[0]) / speed + 1.0
    look = np.arange(0.0, horizon, cfg.dt)
    px = [
        sample_segments(p, np.clip(t[:, None] + look, None, p[-1].t1).ravel(), accel)[:, 0]
        for p in patrollers
    ]
    clear = np.ones(n, bool)
    for x in px:
        clear &= np.all(np.abs(x.reshape(n, len(look)) - line_x) >= cfg.clearance, axis=1)
    y = np.empty(n)
    walking = np.zeros(n, bool)
    pos, target = (y_ends[0], 1) if rng.random() < 0.5 else (y_ends[1], 0)
    first_heading = math.pi / 2 if target == 1 else -math.pi / 2
    wait = float(rng.uniform(*cfg.pause))
    for i in range(n):
        y[i] = pos
        if wait > 0:
            wait -= cfg.dt
            continue
        goal = y_ends[target]
        step = math.copysign(min(speed * cfg.dt, abs(goal - pos)), goal - pos)
        entering = not (zone[0] <= pos <= zone[1]) and zone[0] <= pos + step <= zone[1]
        if entering and not clear[i]:
            continue
        pos += step
        walking[i] = True
        if pos == goal:
            target, wait = 1 - target, float(rng.uniform(*cfg.pause))
    # face the direction of travel, turning at most 4 rad/s (while pausing at the ends)
    heading = np.where(
        np.gradient(y) > 0, math.pi / 2, np.where(np.gradient(y) < 0, -math.pi / 2, np.nan)
    )
    heading[0] = heading[0] if not np.isnan(heading[0]) else first_heading
    yaw = np.empty(n)
    yaw[0] = heading[0]
    for i in range(1, n):
        want = yaw[i - 1] if np.isnan(heading[i]) else heading[i]
        yaw[i] = yaw[i - 1] + np.clip(
            math.remainder(want - yaw[i - 1], 2 * math.pi), -4 * cfg.dt, 4 * cfg.dt
        )
    phase = np.cumsum(walking * speed * cfg.dt / cfg.stride * 2 * math.pi)
    return {"t": t, "x": np.full(n, line_x), "y": y, "yaw": yaw, "phase": phase, "walking": walking}
