"""Recordings for the import tests (and benchmarks/bench_import.py), written with rosbags.

Two sources: a rendered simulated episode (exact labels, boxes and visible fractions to
compare an import with) and a synthetic scene whose robots move on known piecewise-linear
paths (for the synchronisation, interpolation and rate tests, and the benchmark).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sanet.data.format import CameraInfo
from sanet.data.recordings.bagwriter import BagLayout, RecordingWriter
from sanet.data.recordings.transforms import yaw_to_quat

BASE_NS = 1_700_000_000 * 1_000_000_000


def render_episode(root: Path, frames: int = 8, seed: int = 0, world: dict | None = None) -> Path:
    """One simulated patrol episode at 160 x 120 and 3 Hz (``world``: patrol config
    overrides, e.g. another robot and task); its folder."""
    from sanet.sim.generator import GeneratorConfig, RunOptions, generate
    from sanet.sim.sensor import SensorConfig

    cfg = GeneratorConfig(
        episodes=1,
        frames=frames,
        fps=3.0,
        seed=seed,
        sensor=SensorConfig(width=160, height=120),
        world_config=dict(world or {}),
    )
    generate(root, cfg, RunOptions(progress=False))
    return root / "episodes" / "ep_00000"


def bag_target(tmp: Path, storage: str, name: str = "rec") -> tuple[Path, Path]:
    """(path the writer gets, path the importer reads) for a storage: a ROS 2 MCAP bag is a
    directory holding ``NAME.mcap``; ``mcap-file`` reads that file alone."""
    if storage == "rosbag1":
        return tmp / f"{name}.bag", tmp / f"{name}.bag"
    if storage == "mcap-file":
        return tmp / name, tmp / name / f"{name}.mcap"
    return tmp / name, tmp / name


def layout_storage(storage: str) -> str:
    return "mcap" if storage.startswith("mcap") else storage


def iou(a, b) -> float:
    ix = max(0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


# -- a synthetic scene --------------------------------------------------------------------
def corridor_camera(width: int, height: int) -> CameraInfo:
    """A camera at (0, 1.5, 0.8) m looking down the corridor (+x), 60 degrees wide."""
    T = np.eye(4)
    T[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]  # optical z = world +x
    T[:3, 3] = [0.0, 1.5, 0.8]
    f = width / (2 * np.tan(np.radians(30)))
    cx, cy = (width - 1) / 2, (height - 1) / 2
    return CameraInfo(width, height, f, f, cx, cy, T_world_camera=T.tolist(), observer_cell=[0, 3])


def robot_pose(k: int, t: np.ndarray) -> np.ndarray:
    """``(len(t), 4)`` x, y, z, yaw of synthetic robot ``k``: forward at 0.4 m/s for 1 s, a
    left turn in place at 0.8 rad/s for 1 s, then standing still."""
    t = np.asarray(t, dtype=np.float64)
    drive = np.clip(t, 0, 1)
    turn = np.clip(t - 1, 0, 1)
    x = 1.5 + 0.5 * k + 0.4 * drive
    y = np.full_like(t, 1.0 + 0.6 * k)
    return np.stack([x, y, np.zeros_like(t), 0.8 * turn], 1)


def _draw(cam: CameraInfo, bg: np.ndarray, wall: np.ndarray, poses: np.ndarray, rng):
    rgb, depth = bg.copy(), wall.copy()
    if rng is not None:
        rgb = np.clip(rgb.astype(np.int16) + rng.integers(-3, 4, rgb.shape), 0, 255).astype(
            np.uint8
        )
    for k, (x, y, z, _) in enumerate(poses):
        uv, d = cam.project(np.array([[x, y, z + 0.25]]))
        u, v = np.round(uv[0]).astype(int)
        half = max(1, int(0.2 * cam.fx / d[0]))
        y0, y1, x0, x1 = max(v - half, 0), max(v + half, 0), max(u - half, 0), max(u + half, 0)
        rgb[y0:y1, x0:x1] = (200, 60 + 80 * k, 30)
        depth[y0:y1, x0:x1] = int(d[0] * 1000)
    return rgb, depth


def write_moving_recording(
    path: Path,
    layout: BagLayout,
    seconds: float = 2.5,
    fps: float = 30.0,
    size: tuple[int, int] = (64, 48),
    robots: int = 1,
    pose_rate: float = 50.0,
    pause: tuple[float, float] | None = None,
    noise: bool = False,
    seed: int = 0,
) -> CameraInfo:
    """Frames at ``fps`` and each robot's pose at ``pose_rate`` (as ``layout.pose_kinds``
    says); ``pause = (start, length)`` drops the frames in that stretch. The camera back."""
    w, h = size
    cam = corridor_camera(w, h)
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    bg = np.stack([40 + 120 * xx // w, 60 + 100 * yy // h, np.full_like(xx, 90)], -1).astype(
        np.uint8
    )
    wall = (3000 + 2000 * yy // h).astype(np.uint16)
    frame_t = np.arange(round(seconds * fps)) / fps
    if pause is not None:
        frame_t = frame_t[(frame_t < pause[0]) | (frame_t >= pause[0] + pause[1])]
    pose_t = np.arange(round(seconds * pose_rate) + 1) / pose_rate
    events = [(t, 0, i) for i, t in enumerate(frame_t)] + [(t, 1, i) for i, t in enumerate(pose_t)]
    with RecordingWriter(path, layout, cam) as wr:
        if layout.camera_tf:
            wr.camera_tf(BASE_NS)
        for t, kind, _ in sorted(events):
            t_ns = BASE_NS + round(t * 1e9)
            if kind == 0:
                poses = np.concatenate([robot_pose(k, [t]) for k in range(robots)])
                wr.frame(t_ns, *_draw(cam, bg, wall, poses, rng if noise else None))
            else:
                for k in range(robots):
                    x, y, z, yaw = robot_pose(k, [t])[0]
                    wr.pose(k, t_ns, [x, y, z], yaw_to_quat(yaw))
    return cam
