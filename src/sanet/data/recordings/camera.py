"""The camera of an import: intrinsics, ``T_world_camera`` and the world frame.

Intrinsics come from the CameraInfo topic, else from the calibration file. The camera's
pose comes from the calibration file (a JSON with ``T_world_camera``, a 4x4 row-major
matrix in OpenCV camera axes: an episode's own camera.json is one), else from the bag's tf
chain world -> camera frame, which must not move during an episode (the data set format
holds one camera pose per episode). The world frame is the option's, the calibration's,
else the root of the tf tree the camera (or a ``tf:FRAME`` pose source) hangs from.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from sanet.data.format import DataFormatError, read_json
from sanet.data.recordings.scan import Scan

INTRINSICS = ("fx", "fy", "cx", "cy")


def load_calibration(path: str | os.PathLike) -> dict[str, Any]:
    """A calibration file: ``T_world_camera`` (checked to be a rigid 4x4) and optional extras."""
    cal = read_json(path)
    if not isinstance(cal, dict) or "T_world_camera" not in cal:
        raise DataFormatError(f"{path}: a calibration file needs the key T_world_camera (4x4)")
    T = np.asarray(cal["T_world_camera"], dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise DataFormatError(f"{path}: T_world_camera must be a 4x4 matrix of numbers")
    R = T[:3, :3]
    if not np.allclose(T[3], [0, 0, 0, 1]) or not np.allclose(R.T @ R, np.eye(3), atol=1e-3):
        raise DataFormatError(
            f"{path}: T_world_camera is not a rigid transform (rotation part not orthonormal "
            "or last row not 0 0 0 1)"
        )
    return cal


def intrinsics(cfg: Any, sc: Scan, info_topic: str | None, cal: dict, notes: list[str]) -> dict:
    w, h = sc.rgb_size
    if sc.depth_size != sc.rgb_size:
        dw, dh = sc.depth_size
        raise DataFormatError(
            f"depth topic {cfg.depth} is {dw}x{dh} but colour topic {cfg.rgb} is {w}x{h}: "
            "the depth must be registered to the colour camera (e.g. depth_registered / "
            "aligned_depth_to_color)"
        )
    if sc.camera_info is not None:
        k = sc.camera_info
        if (k["width"], k["height"]) != (w, h):
            raise DataFormatError(
                f"camera_info topic {info_topic} is for {k['width']}x{k['height']} images, "
                f"colour topic {cfg.rgb} is {w}x{h}"
            )
        if k["distorted"]:
            notes.append(
                f"camera_info topic {info_topic} has distortion coefficients: the images are "
                "used as they are (record the rectified image_rect topics for exact boxes)"
            )
        return {key: k[key] for key in (*INTRINSICS, "width", "height")}
    where = f"camera_info topic {info_topic!r} " if info_topic else "no camera_info topic "
    if all(key in cal for key in INTRINSICS):
        notes.append(f"{where}for {cfg.rgb}: intrinsics taken from {cfg.calibration}")
        if (int(cal.get("width", w)), int(cal.get("height", h))) != (w, h):
            raise DataFormatError(
                f"{cfg.calibration}: intrinsics are for another image size than {cfg.rgb}'s {w}x{h}"
            )
        return {**{key: float(cal[key]) for key in INTRINSICS}, "width": w, "height": h}
    raise DataFormatError(
        f"{where}for colour topic {cfg.rgb} in the bag: pass --camera-info TOPIC, or put the "
        "intrinsics (fx, fy, cx, cy) in the --calibration file"
    )


def camera_pose(
    cfg: Any, sc: Scan, cal: dict, world: str | None, stamps_rel: np.ndarray, notes: list[str]
) -> tuple[np.ndarray, str]:
    """T_world_camera for one episode and where it came from."""
    if cfg.calibration is not None:
        return np.asarray(cal["T_world_camera"], dtype=np.float64), f"calibration {cfg.calibration}"
    frame = cfg.camera_frame or sc.rgb_frame
    if sc.has_tf and frame in sc.tf.frames():
        try:
            T, ok = sc.tf.lookup(world, frame, stamps_rel, cfg.max_pose_gap, cfg.tolerance)
        except ValueError as e:
            raise DataFormatError(f"camera pose from tf: {e}") from None
        if not ok.all():
            raise DataFormatError(
                f"camera pose from tf: {world} -> {frame} is unknown at {int((~ok).sum())} of "
                f"{len(ok)} frames (publish it on /tf_static, or pass --calibration)"
            )
        move = np.linalg.norm(T[:, :3, 3] - T[0, :3, 3], axis=1).max()
        turn = np.arccos(
            np.clip((np.trace(T[0, :3, :3].T @ T[:, :3, :3], axis1=1, axis2=2) - 1) / 2, -1, 1)
        ).max()
        if move > 0.01 or turn > np.radians(0.5):
            raise DataFormatError(
                f"camera pose from tf: frame {frame} moves {move:.3f} m / {np.degrees(turn):.2f} "
                "deg during the episode; the data set format holds one camera pose per episode "
                "(split the recording with --split-gap, or record a parked observer)"
            )
        return T[0], f"tf {world} -> {frame}"
    if cfg.poses:
        raise DataFormatError(
            f"no camera pose: pass --calibration FILE (T_world_camera), or record tf from the "
            f"world to the camera frame {frame!r}"
        )
    notes.append("no camera pose (no --calibration, no tf): T_world_camera is the identity")
    return np.eye(4), "none (identity)"


def world_frame(cfg: Any, sc: Scan, cal: dict) -> str | None:
    world = cfg.world_frame or cal.get("world_frame")
    if world is not None or not sc.has_tf:
        return world
    frame = cfg.camera_frame or sc.rgb_frame
    if cfg.calibration is None and frame in sc.tf.frames():
        return sc.tf.root_of(frame)
    for p in cfg.poses:
        if p.startswith("tf:") and p[3:] in sc.tf.frames():
            return sc.tf.root_of(p[3:])
    return None
