"""Rigid transforms of a recording: quaternions, timed pose tracks and a small tf buffer.

Conventions: quaternions are ``(x, y, z, w)`` as in ROS messages; a pose is a 4x4
homogeneous matrix ``T_parent_child`` (it maps child coordinates to parent ones). A
:class:`PoseTrack` is one frame's pose over time, interpolated linearly in position and
by slerp in rotation. :class:`TfBuffer` holds the ``/tf`` and ``/tf_static`` edges of a
bag and looks a frame up in another by composing the chain through their common
ancestor, each edge interpolated at the requested stamp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of quaternions ``(..., 4)`` (x, y, z, w; normalised here)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Quaternion ``(x, y, z, w)`` of a rotation matrix (Shepperd's method, w >= 0)."""
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0, 0.0, 0.0, (R[k, j] - R[j, k]) / s]
        q[i], q[j], q[k] = s / 4, (R[j, i] + R[i, j]) / s, (R[k, i] + R[i, k]) / s
    q = np.asarray(q)
    return q if q[3] >= 0 else -q


def yaw_to_quat(yaw: np.ndarray | float) -> np.ndarray:
    """Quaternions ``(..., 4)`` of rotations about +z by ``yaw`` radians."""
    yaw = np.asarray(yaw, dtype=np.float64)
    z = np.zeros_like(yaw)
    return np.stack([z, z, np.sin(yaw / 2), np.cos(yaw / 2)], -1)


def yaw_of(R: np.ndarray) -> np.ndarray:
    """Heading (radians, counter-clockwise from world +x) of the x axis of rotations ``(..., 3, 3)``."""
    R = np.asarray(R)
    return np.arctan2(R[..., 1, 0], R[..., 0, 0])


def pose_matrix(position: np.ndarray, quat: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(quat)
    T[:3, 3] = position
    return T


def slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Spherical interpolation between quaternion rows ``q0``, ``q1`` ``(N, 4)`` at fractions ``u``."""
    q0 = q0 / np.linalg.norm(q0, axis=-1, keepdims=True)
    q1 = q1 / np.linalg.norm(q1, axis=-1, keepdims=True)
    dot = np.sum(q0 * q1, axis=-1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)  # the short way round
    dot = np.abs(dot)
    u = np.asarray(u, dtype=np.float64)[:, None]
    theta = np.arccos(np.clip(dot, -1.0, 1.0))[:, None]
    small = theta < 1e-9
    sin = np.where(small, 1.0, np.sin(theta))
    a = np.where(small, 1 - u, np.sin((1 - u) * theta) / sin)
    b = np.where(small, u, np.sin(u * theta) / sin)
    q = a * q0 + b * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


@dataclass
class PoseTrack:
    """One frame's poses over time: stamps ``(N,)`` seconds, positions ``(N, 3)``, quats ``(N, 4)``.

    ``source`` names where the track came from (a topic, or ``tf:FRAME``), for messages.
    """

    stamps: np.ndarray
    positions: np.ndarray
    quats: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        self.stamps = np.asarray(self.stamps, dtype=np.float64)
        self.positions = np.asarray(self.positions, dtype=np.float64).reshape(-1, 3)
        self.quats = np.asarray(self.quats, dtype=np.float64).reshape(-1, 4)
        if not len(self.stamps) == len(self.positions) == len(self.quats):
            raise ValueError(f"{self.source}: stamps, positions and quaternions differ in length")
        if len(self.stamps) and np.any(np.diff(self.stamps) <= 0):
            raise ValueError(f"{self.source}: pose stamps must be strictly increasing")

    def __len__(self) -> int:
        return len(self.stamps)

    def at(self, t: np.ndarray, max_gap: float, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
        """Poses ``(M, 4, 4)`` at stamps ``t`` and a mask of the stamps that have one.

        A stamp between two samples at most ``max_gap`` apart is interpolated; a stamp
        within ``tolerance`` of a sample (at either end of the track, say) takes it as is;
        any other stamp has no pose (identity, mask False).
        """
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        out = np.tile(np.eye(4), (len(t), 1, 1))
        ok = np.zeros(len(t), dtype=bool)
        if len(self.stamps) == 0:
            return out, ok
        s = self.stamps
        hi = np.clip(np.searchsorted(s, t, side="left"), 0, len(s) - 1)
        lo = np.clip(hi - 1, 0, len(s) - 1)
        near = np.where(np.abs(s[lo] - t) <= np.abs(s[hi] - t), lo, hi)
        exact = np.abs(s[near] - t) <= tolerance
        between = (s[lo] <= t) & (t <= s[hi]) & (hi > lo) & (s[hi] - s[lo] <= max_gap)
        u = np.where(between, (t - s[lo]) / np.where(hi > lo, s[hi] - s[lo], 1.0), 0.0)
        pos = self.positions[lo] + u[:, None] * (self.positions[hi] - self.positions[lo])
        quat = slerp(self.quats[lo], self.quats[hi], u)
        take = ~between | (np.abs(s[near] - t) <= 1e-9)  # a sample at the stamp is used as is
        pos = np.where(take[:, None], self.positions[near], pos)
        quat = np.where(take[:, None], self.quats[near], quat)
        ok = between | exact
        out[:, :3, :3] = quat_to_matrix(quat)
        out[:, :3, 3] = pos
        out[~ok] = np.eye(4)
        return out, ok


class TfBuffer:
    """The transform tree of a recording, from its ``/tf`` and ``/tf_static`` messages."""

    def __init__(self) -> None:
        self._samples: dict[str, list[tuple[float, str, np.ndarray, np.ndarray]]] = {}
        self._static: dict[str, tuple[str, np.ndarray]] = {}
        self._tracks: dict[str, PoseTrack] = {}
        self.parent: dict[str, str] = {}

    def add(self, parent: str, child: str, stamp: float, pos, quat, static: bool) -> None:
        parent, child = parent.lstrip("/"), child.lstrip("/")
        old = self.parent.get(child)
        if old is not None and old != parent:
            raise ValueError(
                f"tf: frame {child!r} has two parents, {old!r} and {parent!r} (tf must be a tree)"
            )
        self.parent[child] = parent
        if static:
            self._static[child] = (parent, pose_matrix(pos, quat))
        else:
            self._samples.setdefault(child, []).append((stamp, parent, pos, quat))
        self._tracks.pop(child, None)

    def frames(self) -> set[str]:
        return set(self.parent) | set(self.parent.values())

    def root_of(self, frame: str) -> str:
        frame = frame.lstrip("/")
        seen = {frame}
        while frame in self.parent:
            frame = self.parent[frame]
            if frame in seen:
                raise ValueError(f"tf: frames form a cycle through {frame!r}")
            seen.add(frame)
        return frame

    def _track(self, child: str) -> PoseTrack:
        if child not in self._tracks:
            rows = sorted(self._samples[child], key=lambda r: r[0])
            stamps = np.array([r[0] for r in rows])
            keep = np.concatenate([[True], np.diff(stamps) > 0])  # drop repeated stamps
            self._tracks[child] = PoseTrack(
                stamps[keep],
                np.array([r[2] for r in rows])[keep],
                np.array([r[3] for r in rows])[keep],
                source=f"tf:{child}",
            )
        return self._tracks[child]

    def _edge(self, child: str, t: np.ndarray, max_gap: float, tol: float):
        if child in self._static:
            return np.broadcast_to(self._static[child][1], (len(t), 4, 4)), np.ones(len(t), bool)
        return self._track(child).at(t, max_gap, tol)

    def lookup(
        self, target: str, source: str, t: np.ndarray, max_gap: float, tolerance: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """``T_target_source`` ``(M, 4, 4)`` at stamps ``t`` and a mask of where it is known."""
        target, source = target.lstrip("/"), source.lstrip("/")
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))

        def chain(frame: str) -> list[str]:
            out = [frame]
            while out[-1] in self.parent:
                out.append(self.parent[out[-1]])
            return out

        up_s, up_t = chain(source), chain(target)
        common = next((f for f in up_s if f in up_t), None)
        if common is None:
            raise ValueError(
                f"tf: no transform chain between {target!r} and {source!r} "
                f"(their roots are {up_t[-1]!r} and {up_s[-1]!r})"
            )
        ok = np.ones(len(t), bool)

        def to_common(path: list[str]) -> np.ndarray:
            nonlocal ok
            T = np.tile(np.eye(4), (len(t), 1, 1))
            for child in path[: path.index(common)]:
                E, known = self._edge(child, t, max_gap, tolerance)
                T = E @ T
                ok &= known
            return T

        T_common_source = to_common(up_s)
        T_common_target = to_common(up_t)
        return np.linalg.inv(T_common_target) @ T_common_source, ok
