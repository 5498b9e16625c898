"""The contract between the generator core and a world (patrol hallway, manipulation table).

A world turns a random generator into an :class:`EpisodePlan`: the scene as MJCF, where
the observer's camera is, and the continuous motion of everything that moves, sampled at
the frame times. The plan is plain data (no MuJoCo state), so a world's behaviour can be
tested without rendering, and the core needs no world-specific code: it compiles the
scene, poses the bodies each frame, renders, labels the expert poses with
:func:`sanet.labeling.label_track` and writes the episode.

Conventions a world must follow:

* geoms go into the groups of :mod:`sanet.sim.scene` (expert ``k`` in
  ``expert_group(k)``, covers in ``ATTACHMENT_GROUP``, moving distractors in
  ``DISTRACTOR_GROUP``, everything else in ``STATIC_GROUP``);
* moving bodies are mocap bodies (posed through :class:`Animation`), and joints below
  them are set through ``Animation.joints``: nothing is simulated;
* the scene contains a camera named ``plan.camera_name`` built with
  :func:`camera_xml`, so its field of view matches the sensor model.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import mujoco
import numpy as np

from sanet.sim.scenarios import ScenarioConfig
from sanet.sim.scene import el
from sanet.sim.sensor import SensorConfig, mujoco_xyaxes
from sanet.tasks.spec import TaskSpec


@dataclass
class Animation:
    """Per-frame poses of mocap bodies and values of scalar joints, keyed by name."""

    positions: dict[str, np.ndarray] = field(default_factory=dict)  # body -> (F, 3)
    quaternions: dict[str, np.ndarray] = field(default_factory=dict)  # body -> (F, 4) wxyz
    joints: dict[str, np.ndarray] = field(default_factory=dict)  # hinge/slide joint -> (F,)

    def bind(self, model: mujoco.MjModel) -> BoundAnimation:
        return BoundAnimation(self, model)


class BoundAnimation:
    """An :class:`Animation` resolved against a compiled model (names become indices)."""

    def __init__(self, anim: Animation, model: mujoco.MjModel):
        def mocap(name: str) -> int:
            body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            if body < 0 or model.body_mocapid[body] < 0:
                raise ValueError(
                    f"animation names {name!r}, which is not a mocap body of the scene"
                )
            return int(model.body_mocapid[body])

        def joint(name: str) -> int:
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if j < 0:
                raise ValueError(f"animation names joint {name!r}, which the scene does not have")
            return int(model.jnt_qposadr[j])

        self._pos = [(mocap(n), v) for n, v in anim.positions.items()]
        self._quat = [(mocap(n), v) for n, v in anim.quaternions.items()]
        self._joints = [(joint(n), v) for n, v in anim.joints.items()]

    def apply(self, model: mujoco.MjModel, data: mujoco.MjData, frame: int) -> None:
        """Pose the scene at ``frame`` and update its kinematics (no dynamics)."""
        for i, v in self._pos:
            data.mocap_pos[i] = v[frame]
        for i, v in self._quat:
            data.mocap_quat[i] = v[frame]
        for adr, v in self._joints:
            data.qpos[adr] = v[frame]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)


@dataclass
class ObserverView:
    """Where the observer's camera is for one episode."""

    T_world_camera: np.ndarray  # 4x4, OpenCV camera axes
    observer_cell: tuple[int, ...]
    observer_pose: tuple[float, ...]  # x, y, z, yaw of the observer robot
    vantage: str


@dataclass
class EpisodePlan:
    """Everything the core needs to render and label one episode."""

    xml: str
    files: dict[str, bytes]
    camera_name: str
    view: ObserverView
    times: np.ndarray  # (F,) seconds
    expert_poses: np.ndarray  # (F, K, 4) x, y, z, yaw
    expert_centers: np.ndarray  # (F, K, 3) a point inside each expert (for checks)
    animation: Animation
    expert_orientation: np.ndarray | None = None  # (F, K) classes, for cartesian tasks
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        f = len(self.times)
        if self.expert_poses.ndim != 3 or self.expert_poses.shape[::2] != (f, 4):
            raise ValueError(f"expert_poses must be (F={f}, K, 4), got {self.expert_poses.shape}")
        if self.expert_centers.shape != self.expert_poses.shape[:2] + (3,):
            raise ValueError("expert_centers must be (F, K, 3) like expert_poses")

    @property
    def num_experts(self) -> int:
        return int(self.expert_poses.shape[1])


class World(Protocol):
    """A simulated world: a task plus a way to plan seeded episodes of it."""

    name: str
    task: TaskSpec
    config: Any  # the world's config dataclass (recorded in meta.json)

    def plan_episode(
        self,
        rng: np.random.Generator,
        frames: int,
        fps: float,
        scenario: ScenarioConfig,
        sensor: SensorConfig,
        index: int = 0,
    ) -> EpisodePlan:
        """A new random episode: scene, observer view and motion for ``frames`` frames.

        ``index`` is the episode's number in its data set; a world may use it to deal
        something out evenly over episodes (the patrol world's ``vantage_order="cycle"``).
        """
        ...


def camera_xml(name: str, T_world_camera: np.ndarray, sensor: SensorConfig) -> str:
    """A fixed MJCF camera at ``T_world_camera`` with the sensor's vertical field of view."""
    T = np.asarray(T_world_camera)
    return el("camera", name=name, pos=T[:3, 3], xyaxes=mujoco_xyaxes(T), fovy=sensor.fovy_deg)
