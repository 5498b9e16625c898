"""Axis-aligned motion of the arm's tool: legs, turns of the gripper, feasibility.

The tool centre point (TCP) moves along one world axis at a time with a trapezoidal
speed profile, so every frame of a video shows one clear action. A travel from one
pose to another goes up or down to a travel height, along the two horizontal axes
(around the base axis: the tool cannot pass over its own base) and down to the goal.
A change of the gripper's pointing elevation ``phi`` and roll is spread over the legs of
a travel, done on its first or last leg, in place before or after it, or the gripper
points down on the way, whichever keeps every pose on the way reachable and clear of
the table (checked with the closed-form inverse kinematics of :mod:`sanet.sim.arm`).

The result, a :class:`Plan`, is plain data sampled analytically at any times: the state
``(x, y, z, phi, roll, grip)`` (TCP, pointing elevation, wrist roll, finger opening).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sanet.sim.arm import ArmGeometry, Unreachable, forward, hand_rotation, inverse, joint_points

DOWN, LEVEL, UP = -math.pi / 2, 0.0, math.pi / 2
AXIS_CLEARANCE = 0.055  # m the tool keeps from the base axis (the base is 5 cm in radius)
TABLE_CLEARANCE = 0.03  # m the elbow and wrist axes keep above the table (servos are 5 cm)


@dataclass(frozen=True)
class ArmMotionConfig:
    """How fast the arm moves its tool and turns its wrist."""

    speed: tuple[float, float] = (0.09, 0.14)  # m/s cruise of the tool centre point, per episode
    accel_time: float = 0.25  # s to reach cruise speed (and to brake)
    jitter: float = 0.1  # relative variation of each leg's speed
    wrist_speed: tuple[float, float] = (1.6, 2.6)  # rad/s when turning the gripper, per episode
    pause: tuple[float, float] = (0.0, 0.25)  # s standing still after a leg

    def __post_init__(self) -> None:
        for name in ("speed", "wrist_speed", "pause"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ValueError(f"ArmMotionConfig.{name} must be 0 <= min <= max, got {(lo, hi)}")
        if self.speed[0] <= 0 or self.speed[1] > 0.5 or self.wrist_speed[0] <= 0:
            raise ValueError("speed must be in (0, 0.5] m/s and wrist_speed positive")
        if not 0 < self.accel_time <= 1.0 or not 0 <= self.jitter < 0.5:
            raise ValueError("accel_time must be in (0, 1] s and jitter in [0, 0.5)")


@dataclass
class Plan:
    """The planned behaviour: piecewise moves of the state ``(x, y, z, phi, roll, grip)``."""

    t0: list[float] = field(default_factory=list)
    t1: list[float] = field(default_factory=list)
    s0: list[np.ndarray] = field(default_factory=list)
    s1: list[np.ndarray] = field(default_factory=list)
    events: list[tuple[float, str, int]] = field(default_factory=list)  # time, grasp/release, item

    def cruising_after(self, t: float, accel: float, min_left: float = 0.3) -> float:
        """The first time at or after ``t`` at which the tool cruises along a leg (past its
        speed-up, with at least ``min_left`` seconds of the leg left)."""
        for t0, t1, s0, s1 in zip(self.t0, self.t1, self.s0, self.s1, strict=True):
            start = max(t, t0 + accel)
            if np.linalg.norm(s1[:3] - s0[:3]) > 0.01 and start <= t1 - max(min_left, accel):
                return start
        raise ValueError(f"the tool never moves after {t:.1f} s")

    def shift(self, dt: float) -> None:
        """Move the plan's clock by ``dt`` seconds."""
        self.t0 = [t + dt for t in self.t0]
        self.t1 = [t + dt for t in self.t1]
        self.events = [(t + dt, e, k) for t, e, k in self.events]

    def sample(self, times: np.ndarray, accel: float) -> np.ndarray:
        """States ``(T, 6)`` at ``times`` (each move's progress follows a trapezoidal speed)."""
        t0, t1 = np.asarray(self.t0), np.asarray(self.t1)
        times = np.asarray(times, float)
        if times.min() < t0[0] or times.max() > t1[-1]:
            raise ValueError("times fall outside the planned behaviour")
        k = np.clip(np.searchsorted(t0, times, side="right") - 1, 0, len(t0) - 1)
        s0, s1 = np.asarray(self.s0)[k], np.asarray(self.s1)[k]
        u = trapezoid(times - t0[k], t1[k] - t0[k], accel)
        return s0 + (s1 - s0) * u[:, None]


def trapezoid(tau: np.ndarray, total: np.ndarray, accel: float) -> np.ndarray:
    """Progress 0..1 at time ``tau`` into a motion of length ``total`` with ramps of ``accel`` s."""
    ta = np.minimum(accel, total / 2)
    vmax = 1.0 / np.maximum(total - ta, 1e-9)
    rise = 0.5 * vmax / np.maximum(ta, 1e-9) * tau**2
    fall = 1.0 - 0.5 * vmax / np.maximum(ta, 1e-9) * (total - tau) ** 2
    s = np.where(tau < ta, rise, np.where(tau > total - ta, fall, vmax * (tau - ta / 2)))
    return np.clip(s, 0.0, 1.0)


class ArmMotion:
    """Builds a :class:`Plan` move by move from a random generator (speeds drawn once).

    ``cell`` is the grid's horizontal cell size (detours go round the base two cells
    out) and ``level_z`` the world heights of the grid's level centres.
    """

    def __init__(
        self,
        geo: ArmGeometry,
        cfg: ArmMotionConfig,
        rng: np.random.Generator,
        base: np.ndarray,
        cell: float,
        level_z: tuple[float, ...],
    ):
        self.geo, self.motion, self.rng, self.base = geo, cfg, rng, np.asarray(base, float)
        self.cell, self.level_z = cell, level_z
        self.speed = float(rng.uniform(*cfg.speed))
        self.wrist = float(rng.uniform(*cfg.wrist_speed))
        self.plan = Plan()
        self.t = 0.0
        self.state = np.zeros(6)

    def hand(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP positions ``(T, 3)`` and gripper rotations ``(T, 3, 3)`` at plan times ``t``."""
        s = self.plan.sample(np.atleast_1d(t), self.motion.accel_time)
        yaw = np.arctan2(s[:, 1] - self.base[1], s[:, 0] - self.base[0])
        return s[:, :3], hand_rotation(yaw, s[:, 3], s[:, 4])

    # -- feasibility ---------------------------------------------------------------------------
    def feasible(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether every pose on the straight move ``a -> b`` is reachable and clear of the
        table."""
        n = max(
            3,
            int(np.ceil(np.linalg.norm(b[:3] - a[:3]) / 0.005)),
            int(np.ceil(np.abs(b[3:5] - a[3:5]).max() / 0.05)) + 1,
        )
        s = a + (b - a) * np.linspace(0.0, 1.0, n)[:, None]
        try:
            q = inverse(self.geo, s[:, :3], s[:, 3], s[:, 4], self.base)
        except Unreachable:
            return False
        elbow, wrist = joint_points(self.geo, q, self.base)
        tip = s[:, :3] + self.geo.tcp_inset * forward(self.geo, q, self.base)[1][:, :, 0]
        joints_z = min(elbow[:, 2].min(), wrist[:, 2].min())
        return bool(joints_z >= self.base[2] + TABLE_CLEARANCE and tip[:, 2].min() >= self.base[2])

    # -- primitive moves -----------------------------------------------------------------------
    def _push(self, target: np.ndarray, dt: float) -> None:
        self.plan.t0.append(self.t)
        self.plan.t1.append(self.t + dt)
        self.plan.s0.append(self.state.copy())
        self.plan.s1.append(target.copy())
        self.t += dt
        self.state = target.copy()

    def wait(self, dt: float) -> None:
        if dt > 1e-6:
            self._push(self.state, dt)

    def _leg_time(self, a: np.ndarray, b: np.ndarray) -> float:
        dist = float(np.linalg.norm(b[:3] - a[:3]))
        turn = float(np.abs(b[3:5] - a[3:5]).max())
        v = self.speed * (1 + self.rng.uniform(-self.motion.jitter, self.motion.jitter))
        moving = dist / v + self.motion.accel_time if dist > 1e-9 else 0.0
        return max(moving, turn / self.wrist + 0.2 if turn > 1e-9 else 0.0, 0.15)

    def grip(self, opening: float, dt: float) -> None:
        target = self.state.copy()
        target[5] = opening
        self._push(target, dt)

    def paths(self, goal: np.ndarray, height: float) -> list[list[np.ndarray]]:
        """Axis-aligned paths (corner points) from the current TCP to ``goal`` via travel
        ``height`` that keep clear of the base axis (the tool cannot pass over its own base):
        the two L-shaped ones in random order, then detours around the base."""
        p, base = self.state[:3], self.base[:2]
        (ax, ay), (bx, by) = p[:2] - base, np.asarray(goal[:2]) - base
        ring = 2 * self.cell
        options = [[(bx, ay)], [(ax, by)]]
        self.rng.shuffle(options)
        options += [[(ax, d), (bx, d)] for d in (ring, -ring)] + [
            [(d, ay), (d, by)] for d in (ring, -ring)
        ]
        out = []
        for via in options:
            xy = [(ax, ay), *via, (bx, by)]
            if not all(_clear(u, v, AXIS_CLEARANCE) for u, v in zip(xy, xy[1:], strict=False)):
                continue
            pts = [p.copy(), np.array([*p[:2], height])]
            pts += [np.array([x + base[0], y + base[1], height]) for x, y in via]
            pts += [np.array([goal[0], goal[1], height]), np.asarray(goal[:3], float)]
            path = [pts[0]]
            for q in pts[1:]:
                if np.linalg.norm(q - path[-1]) > 1e-9:
                    path.append(q)
            out.append(path)
        return out

    def travel(
        self,
        goal: np.ndarray,
        phi: float | tuple[float, ...],
        roll: float,
        grip: float | None = None,
        height: float | None = None,
        prefer: str | None = None,
    ) -> None:
        """Move the TCP to ``goal`` one axis at a time (via ``height``), ending with the gripper
        at ``(phi, roll)`` (``phi`` may list equivalent choices, e.g. up reached through level
        or through pointing back) and the fingers at ``grip``.

        The turn is spread over the legs, done on the first or the last leg, in place before
        or after, or the gripper points down on the way; the first of these (in random order,
        ``prefer`` first if given, in-place turns last) that keeps every pose on the way
        feasible is taken.
        """
        self.state[3] = math.remainder(self.state[3], 2 * math.pi)  # the same pointing
        start = self.state.copy()
        grip = start[5] if grip is None else grip
        phis = [phi] if isinstance(phi, (int, float)) else list(phi)
        self.rng.shuffle(phis)

        def both_ways(p: float) -> list[float]:  # each pointing, turning either way: shorter first
            return sorted((p, p - 2 * math.pi, p + 2 * math.pi), key=lambda c: abs(c - start[3]))[
                :2
            ]

        phis = [c for p in phis for c in both_ways(p)]
        for path in self.paths(goal, self.state[2] if height is None else height):
            for target in phis:
                for chain in self._chains(start, path, np.array([target, roll]), grip, prefer):
                    if all(self.feasible(a, b) for a, b in zip(chain, chain[1:], strict=False)):
                        for b in chain[1:]:
                            self._push(b, self._leg_time(self.state, b))
                            self.wait(float(self.rng.uniform(*self.motion.pause)))
                        return
        raise Unreachable(f"no feasible way to {np.round(goal[:3], 3).tolist()} at phi {phis} rad")

    def _chains(
        self,
        start: np.ndarray,
        pts: list[np.ndarray],
        angles: np.ndarray,
        grip: float,
        prefer: str | None,
    ):
        """Candidate state sequences along ``pts`` for the turn schedules of :meth:`travel`."""
        n = len(pts)
        lengths = np.array([np.linalg.norm(b - a) for a, b in zip(pts, pts[1:], strict=False)])
        frac = np.concatenate([[0.0], np.cumsum(lengths) / max(lengths.sum(), 1e-9)])
        g = start[5] + (grip - start[5]) * frac
        on_legs = {
            "spread": frac,
            "first": np.minimum(np.arange(n), 1.0),
            "last": (np.arange(n) == n - 1).astype(float),
        }
        order = list(on_legs) if n > 1 else []
        self.rng.shuffle(order)
        if prefer in order:
            order.remove(prefer)
            order.insert(0, prefer)
        turning = np.abs(angles - start[3:5]).max() > 1e-9
        for sched in [*order, "before", "after", "down"] if turning else ["spread", "down"]:
            if sched == "down":  # point down on the way: feasible nearly everywhere
                via = np.array([DOWN, start[4]])
                yield [
                    start,
                    np.array([*pts[0], *via, g[0]]),
                    *(np.array([*q, *via, g[i]]) for i, q in enumerate(pts[1:], 1)),
                    np.array([*pts[-1], *angles, grip]),
                ]
                continue
            u = on_legs.get(sched, np.full(n, 1.0 if sched == "before" else 0.0))
            chain = [start]
            if sched == "before":
                chain.append(np.array([*pts[0], *angles, start[5]]))
            chain += [
                np.array([*pts[i], *(start[3:5] + (angles - start[3:5]) * u[i]), g[i]])
                for i in range(1, n)
            ]
            if sched == "after" or n == 1:
                chain.append(np.array([*pts[-1], *angles, grip]))
            yield chain

    def _level(self, levels: tuple[int, ...]) -> float:
        return self.level_z[int(self.rng.choice(levels))]

    def _jitter(self, amount: float = 0.015) -> float:
        return float(self.rng.uniform(-amount, amount))


def _clear(a: tuple[float, float], b: tuple[float, float], radius: float) -> bool:
    """Whether the segment ``a -> b`` (xy, relative to the base axis) stays ``radius`` away
    from the axis."""
    a_, b_ = np.asarray(a, float), np.asarray(b, float)
    d = b_ - a_
    u = 0.0 if d @ d < 1e-12 else float(np.clip(-(a_ @ d) / (d @ d), 0.0, 1.0))
    return float(np.linalg.norm(a_ + u * d)) >= radius
