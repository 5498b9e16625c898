"""Sorting behaviour: the arm picks objects of two types and drops each into its type's bin.

The work cell around the arm's base (see :mod:`sanet.tasks.manipulation` for the grid):
objects start in the two work areas in front of and behind the base (grid rows
``X = 0, 1`` and ``X = 3, 4``, columns ``Y = 1..3``); the two bins lie left and right of
the base (rows ``Y = 0`` and ``Y = 4``).

Per object the arm: travels to above it pointing down, descends, closes the gripper,
lifts; sometimes inspects the object, holding it up (pointing up) or out over its work
area (pointing horizontally) while turning the wrist; carries it to its bin and drops it
from above (pointing down) or reaching out sideways (pointing ``±y``); then mostly waits
in a ready pose over the next object's work area, pointing horizontally at it (``±x``).
The motions themselves are :mod:`sanet.sim.arm_motion`'s axis-aligned legs.

Items follow the gripper while grasped and fall into their bin when released
(:func:`item_tracks`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from sanet.sim.arm import ArmGeometry, Unreachable
from sanet.sim.arm_motion import DOWN, LEVEL, UP, ArmMotion, ArmMotionConfig, Plan
from sanet.sim.workcell import Bin

GRAVITY = 9.81


@dataclass(frozen=True)
class SortingConfig:
    """Timings and sub-task probabilities of the sorting arm, and its motion."""

    motion: ArmMotionConfig = field(default_factory=ArmMotionConfig)
    grasp_time: tuple[float, float] = (0.4, 0.7)
    release_time: tuple[float, float] = (0.3, 0.5)
    inspect_probability: float = 0.6
    inspect_up_probability: float = 0.7  # else the object is held out horizontally
    inspect_time: tuple[float, float] = (0.6, 1.5)
    side_drop_probability: float = 0.7
    ready_probability: float = 0.9
    ready_time: tuple[float, float] = (0.5, 1.6)
    objects: tuple[int, int] = (4, 8)
    # s of behaviour skipped before frame 0, then on to the next moment the tool cruises
    start_offset: tuple[float, float] = (0.0, 8.0)

    def __post_init__(self) -> None:
        for name in ("grasp_time", "release_time", "inspect_time", "ready_time", "start_offset"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ValueError(f"SortingConfig.{name} must be 0 <= min <= max, got {(lo, hi)}")
        for name in (
            "inspect_probability",
            "inspect_up_probability",
            "side_drop_probability",
            "ready_probability",
        ):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"SortingConfig.{name} must be in [0, 1]")
        lo, hi = self.objects
        if not 1 <= lo <= hi <= 10:
            raise ValueError(
                f"objects must be 1 <= min <= max <= 10 (work cells), got {self.objects}"
            )


@dataclass
class Item:
    """An object to sort: its type (0 or 1), size and resting pose on the table."""

    kind: int
    shape: str  # "box" or "cylinder"
    half: tuple[float, float, float]  # half extents (cylinder: radius, radius, half height)
    pos: np.ndarray  # centre, world (m)
    yaw: float


class SortingPlanner(ArmMotion):
    """Plans one episode of sorting from a random generator."""

    def __init__(
        self,
        geo: ArmGeometry,
        cfg: SortingConfig,
        rng: np.random.Generator,
        base: np.ndarray,
        cell: float,
        level_z: tuple[float, ...],
    ):
        super().__init__(geo, cfg.motion, rng, base, cell, level_z)
        self.cfg = cfg
        self.offset = float(rng.uniform(*cfg.start_offset))

    # -- sub-tasks -------------------------------------------------------------------------------
    def ready_pose(self, side: int) -> np.ndarray:
        """A feasible ready pose over the work area on ``side`` (+1 front, -1 back), pointing
        horizontally at it."""
        for _ in range(50):
            x = self.base[0] + side * (2 * self.cell + self._jitter())
            y = self.base[1] + self.cell * int(self.rng.integers(-1, 2)) + self._jitter()
            roll = float(self.rng.choice([0.0, math.pi / 2, -math.pi / 2])) + self._jitter(0.3)
            s = np.array([x, y, self._level((1, 2, 3)), LEVEL, roll, self.geo.finger_open])
            if self.feasible(s, s):
                return s
        raise Unreachable("no feasible ready pose: the arm is too short for the grid")

    def grasp_roll(self, item: Item) -> float:
        """Wrist roll that closes the fingers across a box's faces when pointing down (any for
        a cylinder): the fingers close along world angle ``yaw + pi/2 - roll``."""
        if item.shape != "box":
            return self._jitter(0.5)
        yaw = math.atan2(item.pos[1] - self.base[1], item.pos[0] - self.base[0])
        r = yaw + math.pi / 2 - item.yaw
        return float((r + math.pi / 4) % (math.pi / 2) - math.pi / 4)

    def pick(self, k: int, item: Item, inspect: bool) -> None:
        """Travel above ``item``, descend, grasp it and lift it; to inspect it, hold it up
        (pointing up) or out over its work area (pointing horizontally), turning the wrist."""
        roll = self.grasp_roll(item)
        above = np.array([item.pos[0], item.pos[1], self._level((1, 2, 3))])
        opening = self.geo.finger_open - 0.002 - self._jitter(0.002)
        self.travel(above, DOWN, roll, grip=opening, height=above[2], prefer="last")
        self.travel(item.pos, DOWN, roll)
        closed = item.half[0] + self.geo.finger_thickness
        self.grip(closed, float(self.rng.uniform(*self.cfg.grasp_time)))
        self.plan.events.append((self.t, "grasp", k))
        if not inspect:
            self.travel(np.array([*item.pos[:2], self._level((1, 2, 3))]), DOWN, roll)
            return
        top = np.array([*item.pos[:2], self.level_z[3]])
        held = [(UP, UP - 2 * math.pi), LEVEL]
        if self.rng.random() >= self.cfg.inspect_up_probability:
            held.reverse()
        for phi in held:
            try:
                self.travel(top, phi, self._jitter(0.6), prefer="spread")
                break
            except Unreachable:
                continue
        else:
            self.travel(top, DOWN, roll)
        self.travel(self.state[:3], float(self.state[3]), float(self.state[4]) + self._jitter(1.2))
        self.wait(float(self.rng.uniform(*self.cfg.inspect_time)))

    def drop(self, k: int, bin_y: float) -> None:
        """Carry the grasped item ``k`` over the bin at ``bin_y`` and open the gripper: reaching
        out sideways (pointing at the bin's side) or from above (pointing down)."""
        x = self.base[0] + self.cell * int(self.rng.integers(-1, 2)) + self._jitter()
        y = bin_y + self._jitter(0.01)
        side = self.rng.random() < self.cfg.side_drop_probability
        for level in self.rng.permutation([1, 2]) if side else []:
            roll = float(self.rng.choice([0.0, math.pi / 2])) + self._jitter(0.3)
            goal = np.array([x, y, self.level_z[level], LEVEL, roll, self.state[5]])
            if self.feasible(goal, goal):
                self.travel(goal[:3], LEVEL, roll, height=self.state[2], prefer="first")
                break
        else:
            roll = self._jitter(0.8)
            self.travel(np.array([x, y, self._level((2, 3))]), DOWN, roll, height=self.state[2])
            self.travel(np.array([x, y, self.level_z[1]]), DOWN, roll)
        self.grip(self.geo.finger_open - 0.002, float(self.rng.uniform(*self.cfg.release_time)))
        self.plan.events.append((self.t, "release", k))

    def ready(self, side: int) -> None:
        """Go to a ready pose over the work area on ``side`` and wait there a moment."""
        goal = self.ready_pose(side)
        height = max(goal[2], self.state[2])
        self.travel(goal[:3], goal[3], goal[4], height=height, prefer="first")
        self.wait(float(self.rng.uniform(*self.cfg.ready_time)))

    def run(self, items: list[Item], bin_y: dict[int, float], duration: float) -> Plan:
        """Sort ``items`` (in random order), then idle between ready and hover poses; the
        plan's clock is set so that time 0 is the first moment past the start offset at which
        the tool cruises (so the first frames show a motion, and every still frame follows
        a motion it can keep the label of), and the plan covers ``[0, duration]``."""
        order = [int(i) for i in self.rng.permutation(len(items))]
        side = [1 if it.pos[0] >= self.base[0] else -1 for it in items]
        self.state = self.ready_pose(side[order[0]] if order else 1)
        end = self.offset + duration + 10.0  # the start moves on by at most a few seconds
        for n, k in enumerate(order):
            if self.t >= end:
                break
            self.pick(k, items[k], inspect=bool(self.rng.random() < self.cfg.inspect_probability))
            self.drop(k, bin_y[items[k].kind])
            if n + 1 < len(order) and self.rng.random() < self.cfg.ready_probability:
                self.ready(side[order[n + 1]])
        while self.t < end:  # idle: look over the work areas
            if self.rng.random() < 0.5:
                self.ready(int(self.rng.choice([-1, 1])))
            else:
                c = self.rng.choice([-2, -1, 1, 2], 2)
                goal = self.base[:2] + c * self.cell + [self._jitter(), self._jitter()]
                self.travel(
                    np.array([*goal, self._level((1, 2, 3))]),
                    DOWN,
                    self._jitter(0.8),
                    height=self._level((2, 3)),
                )
        self.plan.shift(-self.plan.cruising_after(self.offset, self.motion.accel_time))
        if self.plan.t1[-1] < duration:
            raise AssertionError("the sorting plan ends before the episode")  # a planner bug
        return self.plan


def item_tracks(
    items: list[Item],
    plan: Plan,
    times: np.ndarray,
    hand: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    bins: list[Bin],
    table_z: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Positions ``(F, N, 3)`` and quaternions ``(F, N, 4)`` (wxyz) of the items.

    An item rests until it is grasped, then keeps its pose relative to the gripper
    (``hand(t) -> (tcp, rotation)``), and when released falls into its bin's next free
    slot (upright, or on its side if it was held sideways), turning as it falls.
    """
    f, n = len(times), len(items)
    pos = np.zeros((f, n, 3))
    rot = np.zeros((f, n, 3, 3))
    grasp = {k: t for t, e, k in plan.events if e == "grasp"}
    release = {k: t for t, e, k in plan.events if e == "release"}
    filled = dict.fromkeys(range(len(bins)), 0)
    for k in sorted(range(n), key=lambda k: release.get(k, math.inf)):
        it = items[k]
        pos[:, k] = it.pos
        rot[:, k] = Rotation.from_euler("z", it.yaw).as_matrix()
        if k not in grasp:
            continue
        tcp0, r0 = (a[0] for a in hand(grasp[k]))
        rel_p, rel_r = r0.T @ (it.pos - tcp0), r0.T @ rot[0, k]
        tr = release.get(k, math.inf)
        held = (times >= grasp[k]) & (times < tr)
        if held.any():
            tcp, r = hand(times[held])
            pos[held, k] = tcp + r @ rel_p
            rot[held, k] = r @ rel_r
        if k not in release:
            continue
        tcp1, r1 = (a[0] for a in hand(tr))
        p1, q1 = tcp1 + r1 @ rel_p, r1 @ rel_r
        b = next(i for i, bn in enumerate(bins) if bn.kind == it.kind)
        on_side = it.shape == "cylinder" and abs(q1[2, 2]) < 0.7
        rest_half = it.half[0] if on_side else it.half[2]
        p2 = bins[b].slot(filled[b], rest_half, table_z)
        filled[b] += 1
        yaw = math.atan2(q1[1, 0], q1[0, 0])
        r2 = Rotation.from_euler("zx", [yaw, math.pi / 2 if on_side else 0.0])
        fall = math.sqrt(2 * max(p1[2] - p2[2], 1e-4) / GRAVITY)
        falling = (times >= tr) & (times < tr + fall)
        if falling.any():
            u = (times[falling] - tr) / fall
            pos[falling, k] = p1 + (p2 - p1) * np.column_stack([u, u, u**2])
            rot[falling, k] = Slerp([0, 1], Rotation.from_matrix([q1, r2.as_matrix()]))(
                u
            ).as_matrix()
        landed = times >= tr + fall
        pos[landed, k], rot[landed, k] = p2, r2.as_matrix()
    quat = Rotation.from_matrix(rot.reshape(-1, 3, 3)).as_quat(scalar_first=True).reshape(f, n, 4)
    return pos, quat
