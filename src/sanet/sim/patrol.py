"""The patrol world: two robots patrol a building's corridors while a third one watches.

The robot is a :class:`sanet.robots.RobotSpec` (the TurtleBot by default, or any MJCF/URDF
body from a robot file, :mod:`sanet.sim.bodies`) and the building is the planar task's cell
map (the lab hallway of :data:`sanet.tasks.PATROL` by default, or a task file's grid).

Per episode (all drawn from the episode's random generator):

* the hallway's colours, textures and lights (:mod:`sanet.sim.hallway`);
* a route family: ``nested`` (a loop on the outer lanes around a shuttle on the middle
  lane) or ``tandem`` (two loops side by side). One route turns left at its corners and
  the other right, so every orientation and action class appears in every episode; the
  robots pass each other in adjacent lanes, never in the same cell;
* each patroller's speed, turn rate, dwell stops and start phase
  (:mod:`sanet.sim.patrol_motion`);
* the observer's vantage point (:data:`VANTAGES`: both corridor ends and corners
  looking along the hallway, the side-corridor mouths looking across or diagonally),
  with jittered camera height (0.5-1 m), position, heading and tilt;
* the scenario's disturbances: marker-coloured boxes, a walking human in a
  marker-coloured shirt, dimmed light, or covers over the patrollers.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from sanet.robots import RobotSpec, get_robot
from sanet.sim import human, turtlebot
from sanet.sim.bodies import robot_body
from sanet.sim.hallway import build_hallway
from sanet.sim.patrol_motion import (
    MotionConfig,
    Route,
    WalkerConfig,
    loop_route,
    plan_route,
    plan_walker,
    sample_segments,
    shuttle_route,
)
from sanet.sim.scenarios import ScenarioConfig
from sanet.sim.scene import STATIC_GROUP, SceneBuilder, el, expert_group, jitter, rgba, yaw_quat
from sanet.sim.sensor import SensorConfig, camera_pose
from sanet.sim.world import Animation, EpisodePlan, ObserverView, camera_xml
from sanet.tasks import PATROL, TaskSpec, get_task

CAMERA = "observer"


@dataclass(frozen=True)
class Vantage:
    """An observer placement: its cell, position (m), heading (deg) and typical view distance."""

    cell: tuple[int, int]
    xy: tuple[float, float]
    yaw_deg: float
    look: float  # m; sets the downward tilt that centres robots at this distance


VANTAGES: dict[str, Vantage] = {
    "west_end": Vantage((0, 2), (0.12, 1.25), 0.0, 3.0),
    "east_end": Vantage((17, 2), (8.88, 1.25), 180.0, 3.0),
    "west_corner": Vantage((0, 1), (0.12, 0.62), 18.0, 3.0),
    "east_corner": Vantage((17, 3), (8.88, 1.88), -162.0, 3.0),
    "north_mouth_w": Vantage((4, 4), (2.1, 2.1), -38.0, 2.5),
    "north_mouth_e": Vantage((13, 4), (6.9, 2.1), -142.0, 2.5),
    "south_mouth_w": Vantage((4, 0), (2.1, 0.4), 38.0, 2.5),
    "south_mouth_e": Vantage((13, 0), (6.9, 0.4), 142.0, 2.5),
    "north_across_w": Vantage((5, 4), (2.55, 2.45), -90.0, 1.7),
    "north_across_e": Vantage((12, 4), (6.45, 2.45), -90.0, 1.7),
}


@dataclass(frozen=True)
class VantagePoint:
    """A named observer placement of a world file (``[[config.vantage_points]]``).

    Attributes:
        name: what the episode records as its ``vantage`` (``sanet cv --split vantage``).
        cell: the grid cell the observer stands in (a free cell of the task's map).
        position: the camera's floor position (m, world frame), inside that cell.
        yaw_deg: its heading (degrees from the world x axis, counter-clockwise).
        look: the distance (m) at which robots appear centred (it sets the downward tilt).
    """

    name: str
    cell: tuple[int, int]
    position: tuple[float, float]
    yaw_deg: float
    look: float = 3.0

    @property
    def vantage(self) -> Vantage:
        return Vantage(self.cell, self.position, self.yaw_deg, self.look)


ROUTE_FAMILIES = ("nested", "tandem", "side_loop")
MAIN_ROWS = (1, 2, 3)  # rows of PATROL's main corridor
HUMAN_LINES = (2.5, 6.5)  # x of the side corridors' centre lines (cells 4-5 and 12-13)


@dataclass(frozen=True)
class PatrolConfig:
    """Knobs of the patrol world (the defaults are what the data sets use)."""

    # a built-in robot's name or a robot TOML file; a list: one robot per episode, dealt in
    # shuffled rounds (robot_of_episode: a lab with several bodies); each episode records its
    robot: str | tuple[str, ...] = "turtlebot"
    task: str = "patrol"  # a built-in planar task's name or a task TOML file (its cell map)
    motion: MotionConfig = field(default_factory=MotionConfig)
    walker: WalkerConfig = field(default_factory=WalkerConfig)
    vantages: tuple[str, ...] = tuple(VANTAGES)
    # a world file's own observer placements: used instead of the built-in ones (the lab
    # hallway's VANTAGES, room_vantages' rule elsewhere); all of them, or those that a
    # `vantages` other than the default names
    vantage_points: tuple[VantagePoint, ...] = ()
    # "random": each episode draws its vantage; "cycle": episode i takes vantages[i % n]
    # (or the next one free of its routes), so every vantage gets its share of episodes,
    # which small data sets split by vantage need (each test vantage also seen in training).
    vantage_order: str = "random"
    route_families: tuple[str, ...] = ROUTE_FAMILIES
    camera_height: tuple[float, float] = (0.5, 1.0)
    camera_jitter: float = 0.04  # m, position
    yaw_jitter_deg: float = 8.0
    tilt_jitter_deg: float = 3.0
    marker_rgb: tuple[float, float, float] = (0.95, 0.42, 0.08)
    wall_height: float = 2.4
    shadows: bool = False  # real shadows cost ~3x render time on a CPU; robots get blob shadows
    # None: a new hallway look (textures, colours, lights, fixtures) every episode (domain
    # randomisation); an int: one building for the whole data set, drawn from this seed,
    # as in a lab that records in one hallway (camera, exposure and motion still vary); a
    # list: one building per seed, dealt to the episodes in turn (``sanet cv --split
    # appearance`` holds one out). Each episode records its ``appearance``.
    appearance_seed: int | tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        names = (self.robot,) if isinstance(self.robot, str) else self.robot
        if not names:
            raise ValueError("robot: expected a robot (a name or a file) or a list of them")
        for name in names:
            robot = get_robot(name)  # a bad robot file: its name, field and expectation
            if robot.builtin not in (None, "turtlebot"):
                raise ValueError(f"robot: {name!r} is not a ground robot ({robot.model})")
        task = get_task(self.task)
        if not task.motion_model.on_floor or len(task.grid_shape) != 2:
            raise ValueError(f"task: {self.task!r} is not a planar task (motion {task.motion!r})")
        self._check_vantage_points(task)
        known = [p.name for p in self.vantage_points] or list(VANTAGES)
        if not self.vantages or (set(self.vantages) - set(VANTAGES) - set(known)):
            raise ValueError(f"vantages must be a non-empty subset of {known}, got {self.vantages}")
        if self.vantage_order not in ("random", "cycle"):
            raise ValueError(
                f"vantage_order must be 'random' or 'cycle', got {self.vantage_order!r}"
            )
        if not self.route_families or set(self.route_families) - set(ROUTE_FAMILIES):
            raise ValueError(
                f"route_families must be a non-empty subset of {ROUTE_FAMILIES}, "
                f"got {self.route_families}"
            )
        lo, hi = self.camera_height
        if not 0.5 <= lo <= hi <= 1.0:
            raise ValueError(f"camera_height must lie within 0.5-1.0 m, got {self.camera_height}")
        if not 0 <= self.camera_jitter <= 0.08:
            raise ValueError("camera_jitter must be 0-0.08 m (the camera must stay in its cell)")
        if not 0 <= self.yaw_jitter_deg <= 30 or not 0 <= self.tilt_jitter_deg <= 10:
            raise ValueError("yaw_jitter_deg must be 0-30 and tilt_jitter_deg 0-10")
        if len(self.marker_rgb) != 3 or not all(0 <= c <= 1 for c in self.marker_rgb):
            raise ValueError(f"marker_rgb must be three values in [0, 1], got {self.marker_rgb}")
        if not 2.0 <= self.wall_height <= 4.0:
            raise ValueError(f"wall_height must be 2-4 m, got {self.wall_height}")

    def _check_vantage_points(self, task: TaskSpec) -> None:
        names = [p.name for p in self.vantage_points]
        if len(set(names)) != len(names) or not all(names):
            raise ValueError(f"vantage_points: names must be unique and non-empty, got {names}")
        free = set(task.free_cells())
        for p in self.vantage_points:
            where = f"vantage_points: {p.name!r}"
            if tuple(p.cell) not in free:
                raise ValueError(f"{where}: cell {list(p.cell)} is not a free cell of the map")
            lo = [o + c * s for o, c, s in zip(task.origin, p.cell, task.cell_size, strict=True)]
            inside = all(
                a <= x <= a + s for x, a, s in zip(p.position, lo, task.cell_size, strict=True)
            )
            if not inside:
                raise ValueError(
                    f"{where}: position {list(p.position)} m is not inside its cell "
                    f"{list(p.cell)} ({lo[0]:g}-{lo[0] + task.cell_size[0]:g} x "
                    f"{lo[1]:g}-{lo[1] + task.cell_size[1]:g} m)"
                )
            if not 0.5 <= p.look <= 10.0:
                raise ValueError(f"{where}: look must be 0.5-10 m, got {p.look}")

    def vantage_table(self, task: TaskSpec, hfov_deg: float) -> tuple[dict[str, Vantage], bool]:
        """The observer placements an episode picks from and whether they are fixed points
        (the world file's or the lab hallway's, free when no route takes their cell) or
        :func:`room_vantages`' (free two cells from the routes where the building allows)."""
        if self.vantage_points:
            table = {p.name: p.vantage for p in self.vantage_points}
            chosen = [n for n in self.vantages if n in table]
            if self.vantages == tuple(VANTAGES) or not chosen:  # not set: all of the file's
                return table, True
            return {n: table[n] for n in chosen}, True
        if is_lab_hallway(task):
            return {n: VANTAGES[n] for n in self.vantages}, True
        return room_vantages(task, hfov_deg), False


def is_lab_hallway(task: TaskSpec) -> bool:
    """Whether ``task``'s map is the lab hallway's (its routes, vantages and fixtures)."""
    return task.grid_shape == PATROL.grid_shape and task.cell_map == PATROL.cell_map


def patrol_routes(rng: np.random.Generator, families: tuple[str, ...]) -> tuple[str, list[Route]]:
    """Two disjoint routes on the PATROL map, one turning left and one right, in random order
    (expert 0 gets either). ``nested``: a loop on the outer lanes (y = 1, 3) around a shuttle
    on the middle lane; ``tandem``: two loops side by side; ``side_loop``: a narrow loop
    through one side corridor, crossing the main corridor, beside a loop on the far half."""
    family = families[int(rng.integers(len(families)))]
    x0, x1 = int(rng.integers(1, 4)), int(rng.integers(14, 17))
    left_first = bool(rng.random() < 0.5)
    if family == "nested":
        a = loop_route("loop", x0, x1, 1, 3, left=left_first)
        b = shuttle_route(
            "shuttle",
            x0 + 1 + int(rng.integers(0, 3)),
            x1 - 1 - int(rng.integers(0, 3)),
            2,
            left=not left_first,
        )
    elif family == "tandem":
        xm = int(rng.integers(7, 10))
        a = loop_route("west_loop", x0, xm, 1, 3, left=left_first)
        b = loop_route("east_loop", xm + 1, x1, 1, 3, left=not left_first)
    else:
        if rng.random() < 0.5:
            a = loop_route("west_side_loop", 4, 5, 0, 5, left=left_first)
            b = loop_route("east_loop", int(rng.integers(7, 9)), x1, 1, 3, left=not left_first)
        else:
            a = loop_route("east_side_loop", 12, 13, 0, 5, left=left_first)
            b = loop_route("west_loop", x0, int(rng.integers(9, 11)), 1, 3, left=not left_first)
    routes = [a, b] if rng.random() < 0.5 else [b, a]
    return family, routes


def robot_of_episode(index: int, n: int) -> int:
    """Which of ``n`` robots episode ``index`` shows: every round of ``n`` episodes shows each
    once, in an order drawn from the round's number (so the bodies do not fall in step with
    the vantage points an episode cycle deals; the episode's own random stream is untouched)."""
    if n == 1:
        return 0
    return int(np.random.default_rng(index // n).permutation(n)[index % n])


def room_routes(task: TaskSpec, rng: np.random.Generator, robot_radius: float) -> list[Route]:
    """Routes on any planar cell map: the perimeters of two rectangles of free cells (each
    at least 2 x 2 cells), disjoint, one turning left at its corners and the other right, in
    random order; a map with room for one loop only gets one patroller. Robots wider than
    80 % of a cell keep a free cell between their routes."""
    free = set(task.free_cells())
    nx, ny = task.grid_shape[:2]
    rings = []
    for x0 in range(nx):
        for x1 in range(x0 + 1, nx):
            for y0 in range(ny):
                for y1 in range(y0 + 1, ny):
                    ring = loop_route("", x0, x1, y0, y1, left=True).cells
                    if all(c in free for c in ring):
                        rings.append((x0, x1, y0, y1, frozenset(ring)))
    if not rings:
        raise ValueError(
            f"task {task.name!r}: its cell map has no loop of free cells (2 x 2 at least) to patrol"
        )
    gap = 2 if robot_radius > 0.4 * min(task.cell_size[:2]) else 1

    def apart(a: frozenset, b: frozenset) -> bool:
        return all(max(abs(p[0] - q[0]), abs(p[1] - q[1])) >= gap for p in a for q in b)

    first = rings[int(rng.integers(len(rings)))]
    others = [r for r in rings if apart(r[4], first[4])]
    left_first = bool(rng.random() < 0.5)
    picked = [first] + ([others[int(rng.integers(len(others)))]] if others else [])
    routes = [
        loop_route(f"loop_{x0}_{y0}_{x1}_{y1}", x0, x1, y0, y1, left=left_first == (k == 0))
        for k, (x0, x1, y0, y1, _) in enumerate(picked)
    ]
    return routes if rng.random() < 0.5 else routes[::-1]


ROOM_VANTAGES = 6  # vantage points of a building other than the lab hallway


@functools.lru_cache(maxsize=16)
def room_vantages(task: TaskSpec, hfov_deg: float) -> dict[str, Vantage]:
    """The vantage points of a building other than the lab hallway, from its cell map alone
    (the same in every episode, as the hallway's): of the free cells beside an outer wall
    (the grid's edge or wall cells joined to it), those that see the most free cells 1-5 m
    away in one camera view (``hfov_deg`` wide; a sight line through wall cells is blocked),
    at least three cells apart, :data:`ROOM_VANTAGES` at most; each looks where it sees the
    most."""
    free = set(task.free_cells())
    (ox, oy), (cx, cy) = task.origin[:2], task.cell_size[:2]
    nx, ny = task.grid_shape[:2]
    steps = ((1, 0), (-1, 0), (0, 1), (0, -1))
    # the outer walls: wall cells joined to the grid's edge (a pillar or a block of furniture
    # in the middle of a room is not a place for the observer)
    outer = {(x, y) for x in range(-1, nx + 1) for y in range(-1, ny + 1)} - free
    inside = {c for c in outer if 0 <= c[0] < nx and 0 <= c[1] < ny}
    reach, todo = outer - inside, list(outer - inside)
    while todo:
        x, y = todo.pop()
        for dx, dy in steps:
            n = (x + dx, y + dy)
            if n in inside and n not in reach:
                reach.add(n)
                todo.append(n)

    def sees(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
        n = max(2, int(math.dist(a, b) / (0.25 * min(cx, cy))))
        for t in np.linspace(0.0, 1.0, n + 1)[1:-1]:
            x, y = a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t
            if (math.floor((x - ox) / cx), math.floor((y - oy) / cy)) not in free:
                return False
        return True

    half_fov = math.radians(hfov_deg) / 2 * 0.8  # a margin: a robot is wider than its centre
    scored = []
    for c in sorted(free):
        if not any((c[0] + dx, c[1] + dy) in reach for dx, dy in steps):
            continue
        xy = np.asarray(task.cell_center(c))
        offsets = ((q, np.asarray(task.cell_center(q)) - xy) for q in sorted(free))
        seen = [
            d
            for q, d in offsets
            if 1.0 <= np.hypot(*d) <= 5.0 and sees(task.cell_center(c), task.cell_center(q))
        ]
        if not seen:
            continue
        bearings = np.array([math.atan2(d[1], d[0]) for d in seen])
        best = (0, 0.0, 0.0)
        for yaw in np.radians(np.arange(0.0, 360.0, 5.0)):
            off = np.abs(np.remainder(bearings - yaw + math.pi, 2 * math.pi) - math.pi)
            inside_fov = np.flatnonzero(off <= half_fov)
            if len(inside_fov) > best[0]:
                dist = float(np.mean([np.hypot(*seen[i]) for i in inside_fov]))
                best = (len(inside_fov), float(math.degrees(yaw)), dist)
        scored.append((best[0], c, best[1], best[2]))
    scored.sort(key=lambda v: (-v[0], v[1]))
    out: dict[str, Vantage] = {}
    for _, c, yaw, dist in scored:
        if all(max(abs(c[0] - v.cell[0]), abs(c[1] - v.cell[1])) >= 3 for v in out.values()):
            xy = task.cell_center(c)
            look = float(np.clip(dist, 1.5, 4.0))
            out[f"cell_{c[0]}_{c[1]}"] = Vantage(c, (float(xy[0]), float(xy[1])), yaw, look)
        if len(out) == ROOM_VANTAGES:
            break
    if not out:
        raise ValueError(f"task {task.name!r}: no cell beside an outer wall sees the building")
    return out


class PatrolWorld:
    """The patrol world; implements :class:`sanet.sim.world.World`.

    On the lab hallway (:data:`PATROL`'s cell map) the routes and vantage points are the
    hand-laid ones above; on another cell map they follow a rule (:func:`room_routes`,
    :func:`room_vantages`)."""

    name = "patrol"

    def __init__(self, config: PatrolConfig | None = None, task: TaskSpec | None = None):
        self.config = config or PatrolConfig()
        self.task = task or get_task(self.config.task)
        names = (self.config.robot,) if isinstance(self.config.robot, str) else self.config.robot
        self.robots: tuple[RobotSpec, ...] = tuple(get_robot(n) for n in names)
        # the robot a data set records (its training is sized for it): the tallest
        self.robot: RobotSpec = max(self.robots, key=lambda r: (r.height, r.radius))
        self.motions = tuple(
            self.config.motion.for_robot(r.forward_speed, r.turn_time) for r in self.robots
        )
        self.motion = self.motions[self.robots.index(self.robot)]
        self.hallway = is_lab_hallway(self.task)

    def plan_episode(
        self,
        rng: np.random.Generator,
        frames: int,
        fps: float,
        scenario: ScenarioConfig,
        sensor: SensorConfig,
        index: int = 0,
    ) -> EpisodePlan:
        cfg, task = self.config, self.task
        pick = robot_of_episode(index, len(self.robots))
        robot, motion = self.robots[pick], self.motions[pick]
        times = np.arange(frames) / fps
        duration = float(times[-1]) + 1.0
        sb = SceneBuilder("patrol")
        seeds = cfg.appearance_seed
        if isinstance(seeds, list | tuple):
            seeds = seeds[index % len(seeds)]
        look = rng if seeds is None else np.random.default_rng(seeds)
        build_hallway(sb, task, look, cfg.wall_height, scenario.light_scale, cfg.shadows)

        if self.hallway:
            family, routes = patrol_routes(rng, cfg.route_families)
        else:
            family, routes = "room", room_routes(task, rng, robot.radius)
        taken = {c for r in routes for c in r.cells}
        marker = jitter(rng, cfg.marker_rgb, 0.04)
        anim = Animation()
        poses = np.zeros((frames, len(routes), 4))
        tracks, covers = [], []
        for k, route in enumerate(routes):
            segs = plan_route(task, route, rng, motion, duration)
            tracks.append(segs)
            xyyaw = sample_segments(segs, times, motion.accel_time)
            poses[:, k, :2], poses[:, k, 3] = xyyaw[:, :2], xyyaw[:, 2]
            attach = []
            if scenario.occlusion > 0:
                covers.append("box" if rng.random() < 0.5 else "cloth")
                attach.append(
                    turtlebot.cover(
                        covers[-1],
                        rng,
                        scenario.occlusion,
                        robot.height,
                        robot.radius + 0.02,
                    )
                )
            body = f"patroller{k}"
            sb.add(robot_body(sb, robot, body, expert_group(k), marker, rng, attach))
            anim.positions[body] = np.column_stack([xyyaw[:, :2], np.zeros(frames)])
            anim.quaternions[body] = np.array([yaw_quat(y) for y in xyyaw[:, 2]])
        info: dict = {
            "robot": robot.name,
            "appearance": f"seed{seeds}" if seeds is not None else f"episode{index}",
            "route_family": family,
            "marker_rgb": marker,
            "covers": covers,
            "routes": [
                {
                    "name": r.name,
                    "turn": "left" if r.turn_sign > 0 else "right",
                    "cells": [list(c) for c in r.cells],
                }
                for r in routes
            ],
        }

        human_cells: set[tuple[int, int]] = set()
        if scenario.human:
            if not self.hallway:
                raise ValueError(
                    "the walking human crosses the lab hallway's side corridors; a task with "
                    "another cell map has no human scenario"
                )
            human_cells = self._add_human(
                sb, anim, rng, taken, tracks, marker, times, duration, info
            )
        vantages, fixed = cfg.vantage_table(task, sensor.hfov_deg)
        names = tuple(vantages)
        if fixed:
            free_vantages = [v for v in names if vantages[v].cell not in taken | human_cells]
        else:  # off the routes, two cells from them where the building allows

            def clearance(v: str) -> int:
                a = vantages[v].cell
                return min(max(abs(a[0] - q[0]), abs(a[1] - q[1])) for q in taken)

            free_vantages = [v for v in names if clearance(v) >= 2]
            free_vantages = free_vantages or [v for v in names if clearance(v) >= 1]
        if not free_vantages:
            raise ValueError(
                f"no vantage point of {list(names)} is free of the {family} routes"
                + (" and the walking human" if scenario.human else "")
            )
        pick = int(rng.integers(len(free_vantages)))  # drawn in both modes: same rng stream
        if cfg.vantage_order == "cycle":
            n = len(names)
            turn = [names[(index + j) % n] for j in range(n)]
            free_vantages = [v for v in turn if v in free_vantages]
            pick = 0
        info["vantage"] = vantage_name = free_vantages[pick]
        view = self._observer(vantages[vantage_name], vantage_name, rng)
        sb.add(camera_xml(CAMERA, view.T_world_camera, sensor))
        lo, hi = scenario.distractor_boxes
        if hi > 0:
            blocked = taken | human_cells | {view.observer_cell}
            info["boxes"] = self._add_boxes(
                sb, rng, int(rng.integers(lo, hi + 1)), blocked, view, sensor, marker
            )

        centres = np.concatenate(
            [poses[..., :2], np.full(poses.shape[:2] + (1,), robot.center_z)], axis=-1
        )
        (ox, oy) = task.origin[:2]
        width, depth = (n * c for n, c in zip(task.grid_shape[:2], task.cell_size[:2], strict=True))
        ambient = 0.28 * scenario.light_scale * float(rng.uniform(0.8, 1.2))
        xml = sb.to_xml(
            extent=max(10.0, math.hypot(width, depth)),
            center=(ox + width / 2, oy + depth / 2, 1.0),
            max_size=(sensor.width, sensor.height),
            ambient=ambient,
        )
        return EpisodePlan(
            xml=xml,
            files=sb.files,
            camera_name=CAMERA,
            view=view,
            times=times,
            expert_poses=poses,
            expert_centers=centres,
            animation=anim,
            info=info,
        )

    # -- parts of an episode ------------------------------------------------------------------
    def _observer(self, v: Vantage, name: str, rng: np.random.Generator) -> ObserverView:
        cfg = self.config
        (ox, oy), (cx, cy) = self.task.origin[:2], self.task.cell_size[:2]
        lo = np.array([ox + v.cell[0] * cx, oy + v.cell[1] * cy]) + 0.05
        hi = lo + np.array([cx, cy]) - 0.1
        xy = np.clip(np.array(v.xy) + rng.uniform(-cfg.camera_jitter, cfg.camera_jitter, 2), lo, hi)
        h = float(rng.uniform(*cfg.camera_height))
        yaw = math.radians(v.yaw_deg + rng.uniform(-cfg.yaw_jitter_deg, cfg.yaw_jitter_deg))
        tilt = math.atan2(h - 0.3, v.look) + math.radians(
            rng.uniform(-cfg.tilt_jitter_deg, cfg.tilt_jitter_deg)
        )
        roll = math.radians(rng.normal(0.0, 0.7))
        T = camera_pose(np.array([xy[0], xy[1], h]), yaw, tilt, roll)
        return ObserverView(T, v.cell, (float(xy[0]), float(xy[1]), 0.0, yaw), name)

    def _add_human(
        self,
        sb: SceneBuilder,
        anim: Animation,
        rng: np.random.Generator,
        taken: set,
        tracks: list,
        marker: tuple,
        times: np.ndarray,
        duration: float,
        info: dict,
    ) -> set[tuple[int, int]]:
        """A pedestrian crossing the main corridor along a side corridor that no route uses;
        returns the cells it walks through (kept free of boxes and of the observer)."""
        cx = self.task.cell_size[0]

        def cells_of(x: float) -> set[tuple[int, int]]:
            cols = (round(x / cx) - 1, round(x / cx))
            return {c for c in self.task.free_cells() if c[0] in cols}

        options = [
            x for x in HUMAN_LINES if not {c for c in cells_of(x) if c[1] not in MAIN_ROWS} & taken
        ]
        line_x = options[int(rng.integers(len(options)))]
        walk = plan_walker(
            line_x,
            (0.3, 2.7),
            (0.37, 2.13),
            tracks,
            self.motion.accel_time,
            rng,
            duration,
            self.config.walker,
        )
        sb.add(human.human("human", jitter(rng, marker, 0.05), rng))
        pick = np.minimum(np.rint(times / self.config.walker.dt).astype(int), len(walk["t"]) - 1)
        anim.positions["human"] = np.column_stack(
            [walk["x"][pick], walk["y"][pick], np.zeros(len(times))]
        )
        anim.quaternions["human"] = np.array([yaw_quat(y) for y in walk["yaw"][pick]])
        for j, angles in human.gait_angles(walk["phase"][pick], walk["walking"][pick]).items():
            anim.joints[f"human_{j}"] = angles
        info["human_line_x"] = line_x
        return cells_of(line_x)

    def _add_boxes(
        self,
        sb: SceneBuilder,
        rng: np.random.Generator,
        n: int,
        blocked: set,
        view: ObserverView,
        sensor: SensorConfig,
        marker: tuple,
    ) -> list[dict]:
        """``n`` marker-coloured boxes in free cells off the routes, half of them in view if possible."""
        cells = [c for c in self.task.free_cells() if c not in blocked]
        centres = np.array([self.task.cell_center(c) for c in cells])
        T = np.linalg.inv(view.T_world_camera)
        p = np.column_stack([centres, np.full(len(cells), 0.1)]) @ T[:3, :3].T + T[:3, 3]
        u = p[:, 0] / np.maximum(p[:, 2], 1e-6) * sensor.fx + sensor.width / 2
        seen = (p[:, 2] > 0.7) & (p[:, 2] < 6.0) & (u > 0) & (u < sensor.width)
        order = list(rng.permutation(np.flatnonzero(seen))[: (n + 1) // 2])
        rest = [i for i in rng.permutation(len(cells)) if i not in order]
        out = []
        for i in [*order, *rest][:n]:
            half = rng.uniform(0.05, 0.15, 3)
            half[2] = min(half[2], 0.15)
            room = 0.25 - math.hypot(half[0], half[1]) - 0.01
            xy = centres[i] + rng.uniform(-1, 1, 2) * max(room, 0.0)
            yaw = float(rng.uniform(0, math.pi))
            sb.add(
                el(
                    "geom",
                    type="box",
                    size=half,
                    pos=(*xy, half[2]),
                    euler=(0, 0, yaw),
                    group=STATIC_GROUP,
                    rgba=rgba(jitter(rng, marker, 0.05)),
                )
            )
            out.append({"cell": list(cells[i]), "size": (2 * half).tolist()})
        return out
