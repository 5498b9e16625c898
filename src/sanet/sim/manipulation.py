"""The manipulation world: a 5-DOF arm sorts objects into two bins, watched by a Kinect.

Per episode (all drawn from the episode's random generator):

* the lab's materials, the table's clutter and the lights (:mod:`sanet.sim.workcell`);
* 4-8 objects of two types (cubes and cylinders in two colours drawn from a palette) at
  random places in the two work areas, and which bin collects which type;
* the arm's colours, speed and behaviour (:mod:`sanet.sim.sorting`): what it picks
  first, whether it inspects an object, how it drops it, where it waits;
* the observer's vantage point (:data:`VANTAGES`: eight directions around the table),
  with a jittered distance (0.85-1.15 m), height (0.45-0.75 m above the table), aim
  and roll;
* the scenario's disturbances: boxes of the objects' colours, a walking human in a shirt
  of one of those colours behind the arm, dimmed light, or cloth sleeves over the arm.

The expert is the arm (all its geoms, base to fingertips, in expert group 0); its pose
is the tool centre point between the fingertips with the base yaw, and its orientation
class is the gripper's pointing direction (:mod:`sanet.tasks.manipulation`). The
objects are mocap bodies in ``ATTACHMENT_GROUP``: they move with the arm while
grasped, are hidden in the background image, and occlude the arm like a cover does.

Observer cell: the Kinect stands outside the grid, so its cell is the grid cell nearest
to its position, clamped to the grid on each axis (e.g. ``(4, 2, 3)`` for the front
vantage). Each vantage's jitter keeps its camera inside that cell's clamped prism, so a
vantage always has the same cell and ``dX, dY, dZ`` = end-effector cell minus observer
cell are well-defined classes. The camera always looks down from above the grid, so its
``Z`` cell is the top level (3) and ``dZ`` only takes the offsets -3..0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sanet.sim import human
from sanet.sim.arm import (
    FINGERS,
    JOINTS,
    ArmGeometry,
    arm_xml,
    hand_rotation,
    inverse,
    pointing_class,
)
from sanet.sim.scenarios import ScenarioConfig
from sanet.sim.scene import (
    ATTACHMENT_GROUP,
    STATIC_GROUP,
    SceneBuilder,
    el,
    expert_group,
    jitter,
    rgba,
    yaw_quat,
)
from sanet.sim.sensor import SensorConfig, camera_pose
from sanet.sim.sorting import Item, SortingConfig, SortingPlanner, item_tracks
from sanet.sim.workcell import BIN_Y, Bin, build_workcell
from sanet.sim.world import Animation, EpisodePlan, ObserverView, camera_xml
from sanet.tasks.manipulation import MANIPULATION
from sanet.tasks.spec import TaskSpec

CAMERA = "observer"
# azimuth (deg, counter-clockwise from +x) of each vantage point around the table
VANTAGES: dict[str, float] = {
    "front": 0.0,
    "front_left": 45.0,
    "left": 90.0,
    "back_left": 135.0,
    "back": 180.0,
    "back_right": -135.0,
    "right": -90.0,
    "front_right": -45.0,
}
# work areas: front (X = 3, 4) and back (X = 0, 1), Y = 1..3, without the two cells beside the base
WORK_CELLS = tuple((x, y) for x in (0, 1, 3, 4) for y in (1, 2, 3) if not (x in (1, 3) and y == 2))
ITEM_PALETTE = (
    (0.85, 0.12, 0.1),
    (0.1, 0.35, 0.85),
    (0.1, 0.65, 0.2),
    (0.95, 0.75, 0.1),
    (0.6, 0.2, 0.7),
    (0.95, 0.45, 0.05),
)


@dataclass(frozen=True)
class ManipulationConfig:
    """Knobs of the manipulation world (the defaults are what the data sets use)."""

    arm: ArmGeometry = field(default_factory=ArmGeometry)
    sorting: SortingConfig = field(default_factory=SortingConfig)
    vantages: tuple[str, ...] = tuple(VANTAGES)
    camera_distance: tuple[float, float] = (0.85, 1.15)  # m, horizontal, from the arm's base
    camera_height: tuple[float, float] = (0.45, 0.75)  # m above the table
    azimuth_jitter_deg: float = 1.5  # keeps each vantage in its observer cell
    aim_jitter: float = 0.04  # m, of the point the camera looks at
    item_palette: tuple[tuple[float, float, float], ...] = ITEM_PALETTE
    shadows: bool = False  # real shadows cost ~9x the RGB pass on a CPU (38 vs 4 ms at 320x240)

    def __post_init__(self) -> None:
        unknown = set(self.vantages) - set(VANTAGES)
        if not self.vantages or unknown:
            raise ValueError(
                f"vantages must be a non-empty subset of {list(VANTAGES)}, got {self.vantages}"
            )
        lo, hi = self.camera_distance
        if not 0.7 <= lo <= hi <= 1.6:
            raise ValueError(
                "camera_distance must lie within 0.7-1.6 m (Kinect range), "
                f"got {self.camera_distance}"
            )
        lo, hi = self.camera_height
        if not 0.3 <= lo <= hi <= 1.0:
            raise ValueError(f"camera_height must lie within 0.3-1.0 m, got {self.camera_height}")
        if not 0 <= self.azimuth_jitter_deg <= 1.8:
            raise ValueError(
                "azimuth_jitter_deg must be 0-1.8 (the camera must stay in its observer cell)"
            )
        if not 0 <= self.aim_jitter <= 0.1:
            raise ValueError("aim_jitter must be 0-0.1 m")
        if len(self.item_palette) < 2 or any(
            len(c) != 3 or not all(0 <= v <= 1 for v in c) for c in self.item_palette
        ):
            raise ValueError("item_palette needs at least two RGB colours in [0, 1]")


def observer_cell(task: TaskSpec, position: np.ndarray) -> tuple[int, ...]:
    """The grid cell nearest to ``position``: its cell index clamped to the grid per axis."""
    idx = np.floor((np.asarray(position) - np.asarray(task.origin)) / np.asarray(task.cell_size))
    return tuple(int(v) for v in np.clip(idx, 0, np.asarray(task.grid_shape) - 1))


class ManipulationWorld:
    """The table-top sorting world; implements :class:`sanet.sim.world.World`."""

    name = "manipulation"

    def __init__(self, config: ManipulationConfig | None = None, task: TaskSpec = MANIPULATION):
        self.config = config or ManipulationConfig()
        self.task = task
        same = (task.grid_shape, task.cell_size, task.origin[:2])
        if same != (MANIPULATION.grid_shape, MANIPULATION.cell_size, MANIPULATION.origin[:2]):
            raise ValueError(
                "ManipulationWorld's work areas and bins are laid out for the MANIPULATION grid"
            )
        self.base = np.array([0.0, 0.0, task.origin[2]])  # the arm stands at the grid's centre

    def plan_episode(
        self,
        rng: np.random.Generator,
        frames: int,
        fps: float,
        scenario: ScenarioConfig,
        sensor: SensorConfig,
        index: int = 0,
    ) -> EpisodePlan:
        del index  # every episode draws its own view
        cfg, task, table_z = self.config, self.task, self.task.origin[2]
        times = np.arange(frames) / fps
        colours = [
            jitter(rng, cfg.item_palette[i], 0.04)
            for i in rng.choice(len(cfg.item_palette), 2, replace=False)
        ]
        left_kind = int(rng.integers(2))
        bins = [Bin(0.0, BIN_Y, left_kind), Bin(0.0, -BIN_Y, 1 - left_kind)]
        items = self._items(rng, table_z)

        sb = SceneBuilder("manipulation")
        build_workcell(sb, rng, table_z, bins, colours, scenario.light_scale, cfg.shadows)
        vantage = cfg.vantages[int(rng.integers(len(cfg.vantages)))]
        view = self._observer(vantage, rng)
        sb.add(camera_xml(CAMERA, view.T_world_camera, sensor))
        sb.add(arm_xml(cfg.arm, expert_group(0), self.base, rng, sleeves=scenario.occlusion))
        for i, it in enumerate(items):
            sb.add(_item_xml(f"item{i}", it, colours[it.kind]))

        planner = SortingPlanner(
            cfg.arm,
            cfg.sorting,
            rng,
            self.base,
            task.cell_size[0],
            tuple(task.cell_center((0, 0, z))[2] for z in range(task.grid_shape[2])),
        )
        plan = planner.run(items, {b.kind: b.y for b in bins}, float(times[-1]))
        states = plan.sample(times, cfg.sorting.motion.accel_time)
        q = np.unwrap(
            inverse(cfg.arm, states[:, :3], states[:, 3], states[:, 4], self.base), axis=0
        )
        rot = hand_rotation(q[:, 0], states[:, 3], states[:, 4])
        anim = Animation(joints={n: q[:, j] for j, n in enumerate(JOINTS)})
        anim.joints.update({n: states[:, 5].copy() for n in FINGERS})
        pos, quat = item_tracks(items, plan, times, planner.hand, bins, table_z)
        for i in range(len(items)):
            anim.positions[f"item{i}"], anim.quaternions[f"item{i}"] = pos[:, i], quat[:, i]

        info: dict = {
            "vantage": vantage,
            "item_rgb": colours,
            "bins": {"left": left_kind, "right": 1 - left_kind},
            "items": [{"kind": it.kind, "shape": it.shape, "pos": it.pos.tolist()} for it in items],
            "sleeves": scenario.occlusion > 0,
        }
        if scenario.human:
            info["human"] = self._add_human(sb, anim, rng, vantage, times, colours)
        lo, hi = scenario.distractor_boxes
        if hi > 0:
            info["boxes"] = self._add_boxes(
                sb, rng, int(rng.integers(lo, hi + 1)), table_z, colours
            )

        poses = np.column_stack([states[:, :3], q[:, 0]])[:, None, :]
        palm = states[:, :3] - rot[:, :, 0] * cfg.arm.tcp  # the wrist-roll servo's centre
        centres = palm[:, None, :]
        ambient = 0.3 * scenario.light_scale * float(rng.uniform(0.8, 1.2))
        xml = sb.to_xml(
            extent=3.0,
            center=(0.0, 0.0, 1.0),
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
            expert_orientation=pointing_class(rot[:, :, 0])[:, None],
            info=info,
        )

    # -- parts of an episode ------------------------------------------------------------------
    def _items(self, rng: np.random.Generator, table_z: float) -> list[Item]:
        """Objects of both types at random places in distinct work cells."""
        lo, hi = self.config.sorting.objects
        n = int(rng.integers(lo, min(hi, len(WORK_CELLS)) + 1))
        kinds = rng.permutation([i % 2 for i in range(n)])
        items = []
        for kind, c in zip(kinds, rng.choice(len(WORK_CELLS), n, replace=False), strict=True):
            centre = np.array(self.task.cell_center((*WORK_CELLS[c], 0)))
            if kind == 0:
                a = float(rng.uniform(0.016, 0.019))
                shape, half, yaw = "box", (a, a, a), float(rng.uniform(0, math.pi / 2))
            else:
                r = float(rng.uniform(0.015, 0.018))
                shape, half, yaw = "cylinder", (r, r, float(rng.uniform(0.017, 0.021))), 0.0
            xy = centre[:2] + rng.uniform(-0.015, 0.015, 2)
            items.append(Item(int(kind), shape, half, np.array([*xy, table_z + half[2]]), yaw))
        return items

    def _observer(self, name: str, rng: np.random.Generator) -> ObserverView:
        cfg = self.config
        az = math.radians(
            VANTAGES[name] + rng.uniform(-cfg.azimuth_jitter_deg, cfg.azimuth_jitter_deg)
        )
        d = float(rng.uniform(*cfg.camera_distance))
        pos = self.base + np.array(
            [d * math.cos(az), d * math.sin(az), rng.uniform(*cfg.camera_height)]
        )
        aim = self.base + np.array(
            [*rng.uniform(-cfg.aim_jitter, cfg.aim_jitter, 2), rng.uniform(0.06, 0.14)]
        )
        look = aim - pos
        yaw = math.atan2(look[1], look[0])
        tilt = math.atan2(-look[2], math.hypot(look[0], look[1]))
        T = camera_pose(pos, yaw, tilt, math.radians(rng.normal(0.0, 0.7)))
        return ObserverView(T, observer_cell(self.task, pos), (*pos.tolist(), yaw), name)

    def _add_human(
        self,
        sb: SceneBuilder,
        anim: Animation,
        rng: np.random.Generator,
        vantage: str,
        times: np.ndarray,
        colours: list,
    ) -> dict:
        """A person walking back and forth behind the arm (seen from the camera), 1.1-1.6 m away."""
        az = math.radians(VANTAGES[vantage])
        away, across = (
            -np.array([math.cos(az), math.sin(az)]),
            np.array([-math.sin(az), math.cos(az)]),
        )
        centre = self.base[:2] + away * rng.uniform(1.1, 1.6)
        half, speed, stride = float(rng.uniform(0.8, 1.2)), float(rng.uniform(0.8, 1.2)), 1.3
        u, direction, wait, dt = (
            float(rng.uniform(-half, half)),
            1 if rng.random() < 0.5 else -1,
            0.0,
            0.05,
        )
        track = []
        dist = 0.0
        for _ in range(int(math.ceil(times[-1] / dt)) + 2):
            walking = wait <= 0
            track.append((u, direction, dist, walking))
            if not walking:
                wait -= dt
                continue
            u += direction * speed * dt
            dist += speed * dt
            if abs(u) >= half:
                u, direction, wait = (
                    math.copysign(half, u),
                    -direction,
                    float(rng.uniform(0.5, 2.0)),
                )
        pick = np.minimum(np.rint(times / dt).astype(int), len(track) - 1)
        u_, dir_, dist_, walk_ = (np.array(v)[pick] for v in zip(*track, strict=True))
        xy = centre + u_[:, None] * across
        heading = math.atan2(across[1], across[0])
        sb.add(human.human("human", jitter(rng, colours[int(rng.integers(2))], 0.05), rng))
        anim.positions["human"] = np.column_stack([xy, np.zeros(len(times))])
        anim.quaternions["human"] = np.array(
            [yaw_quat(heading if s > 0 else heading + math.pi) for s in dir_]
        )
        for j, angles in human.gait_angles(
            dist_ / stride * 2 * math.pi, walk_.astype(bool)
        ).items():
            anim.joints[f"human_{j}"] = angles
        return {"centre": centre.tolist(), "across": across.tolist(), "half_length": half}

    def _add_boxes(
        self, sb: SceneBuilder, rng: np.random.Generator, n: int, table_z: float, colours: list
    ) -> list[dict]:
        """``n`` boxes of the objects' colours on the table outside the grid and on the floor."""
        out = []
        for k in range(n):
            half = rng.uniform(0.015, 0.04, 3)
            if k % 2 == 0:  # on the table, in the band between the grid and the table's edge
                side = rng.choice([-1, 1])
                xy = np.array([side * rng.uniform(0.27, 0.5), rng.uniform(-0.38, 0.38)])
                if rng.random() < 0.5:
                    xy = np.array([rng.uniform(-0.5, 0.5), side * rng.uniform(0.26, 0.38)])
                z = table_z + half[2]
            else:  # on the floor beside the table
                a = rng.uniform(-math.pi, math.pi)
                xy, z = rng.uniform(0.7, 1.3) * np.array([math.cos(a), math.sin(a)]), half[2]
            sb.add(
                el(
                    "geom",
                    type="box",
                    size=half,
                    pos=(*xy, z),
                    euler=(0, 0, rng.uniform(0, math.pi)),
                    group=STATIC_GROUP,
                    rgba=rgba(jitter(rng, colours[k % 2], 0.05)),
                )
            )
            out.append({"pos": [*xy.tolist(), float(z)], "size": (2 * half).tolist()})
        return out


def _item_xml(name: str, item: Item, rgb: tuple[float, ...]) -> str:
    a, b, c = item.half
    size, kind = ((a, b, c), "box") if item.shape == "box" else ((a, c), "cylinder")
    geom = el(
        "geom",
        type=kind,
        size=size,
        rgba=rgba(rgb),
        group=ATTACHMENT_GROUP,
        contype=0,
        conaffinity=0,
    )
    return el("body", [geom], name=name, mocap=True, pos=item.pos, quat=yaw_quat(item.yaw))
