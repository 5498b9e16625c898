"""How a recording is imported: :class:`ImportConfig`, read by the importer and its stages."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from sanet.data.recordings.geometry import parse_extent
from sanet.robots import get_robot
from sanet.tasks import get_task


@dataclass
class ImportConfig:
    """How a recording is read, synchronised and labelled (recorded in meta.json).

    Attributes:
        rgb, depth: colour and depth topics (Image or CompressedImage; depth registered to
            colour, 16UC1 mm or 32FC1 m, at the colour resolution).
        camera_info: CameraInfo topic; None: ``<rgb namespace>/camera_info`` or the bag's only one.
        poses: one pose source per observed robot: a topic, or ``tf:FRAME``.
        task: the task whose discretiser labels the poses.
        calibration: JSON file with ``T_world_camera`` (4x4, row-major; camera axes x right,
            y down, z forward), optionally intrinsics, ``observer_cell``, ``vantage``,
            ``world_frame``. None: the camera pose comes from tf.
        world_frame: the tf frame poses are expressed in; None: the calibration's, else the
            root of the tf tree.
        camera_frame: tf frame of the camera (optical axes); None: the colour images' frame_id.
        fps: rate at which frames are kept (the model's training rate); None: every frame.
        tolerance: seconds within which a depth frame pairs with a colour frame, and within
            which a pose sample is used where it cannot be interpolated.
        max_pose_gap: seconds between two pose samples beyond which no pose is interpolated.
        split_gap: a pause (s) in the images longer than this starts a new episode.
        extent: robot volume, ``cylinder:R,H`` or ``box:SX,SY,SZ``; None: ``robot``'s.
        robot: the observed robot, a built-in name or a robot TOML file
            (:mod:`sanet.robots`) whose extent is used; None: the task's default.
        pointing_axis: for cartesian tasks, the pose frame's axis that is the tool's
            pointing direction (its nearest signed world axis is the orientation class).
        vantage: name recorded as the episodes' vantage point (None: the calibration's).
        min_frames: episodes with fewer frames are skipped.
    """

    rgb: str
    depth: str
    camera_info: str | None = None
    poses: tuple[str, ...] = ()
    task: str = "patrol"
    calibration: str | None = None
    world_frame: str | None = None
    camera_frame: str | None = None
    fps: float | None = None
    tolerance: float = 0.02
    max_pose_gap: float = 0.25
    split_gap: float | None = None
    extent: str | None = None
    robot: str | None = None
    pointing_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    vantage: str | None = None
    min_frames: int = 3

    def __post_init__(self) -> None:
        self.poses = tuple(self.poses)
        self.pointing_axis = tuple(float(v) for v in self.pointing_axis)
        for name in ("rgb", "depth"):
            if not getattr(self, name):
                raise ValueError(f"import: the {name} topic must be given")
        if self.rgb == self.depth:
            raise ValueError(f"import: colour and depth must be two topics, both are {self.rgb!r}")
        for p in self.poses:
            if not p or p == "tf:":
                raise ValueError(f"import: pose source {p!r} must be a topic or tf:FRAME")
        if len(set(self.poses)) != len(self.poses):
            raise ValueError(f"import: pose sources {list(self.poses)} name one source twice")
        get_task(self.task)
        if self.fps is not None and not 0 < self.fps <= 1000:
            raise ValueError(f"import: fps must be in (0, 1000], got {self.fps}")
        if not self.tolerance > 0 or not self.max_pose_gap > 0:
            raise ValueError("import: tolerance and max_pose_gap must be positive")
        if self.split_gap is not None and not self.split_gap > 0:
            raise ValueError(f"import: split_gap must be positive, got {self.split_gap}")
        if self.robot is not None:
            if self.extent is not None:
                raise ValueError(
                    "import: give the robot (--robot) or its extent (--extent), not both"
                )
            self.extent = get_robot(self.robot).extent  # recorded in meta.json with the robot
        if self.extent is not None:
            parse_extent(self.extent)
        if len(self.pointing_axis) != 3 or not np.any(self.pointing_axis):
            raise ValueError(
                f"import: pointing_axis must be a non-zero 3-vector, got {self.pointing_axis}"
            )
        if self.min_frames < 1:
            raise ValueError(f"import: min_frames must be >= 1, got {self.min_frames}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
