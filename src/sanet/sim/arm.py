"""A PhantomX/WidowX-like 5-DOF arm built from primitives, with closed-form kinematics.

Joints (MuJoCo names): ``arm_yaw`` (base, about z), ``arm_shoulder``, ``arm_elbow``,
``arm_wrist_pitch`` (all three about the horizontal axis across the arm, positive =
raise), ``arm_wrist_roll`` (about the gripper's pointing axis) and the two parallel
fingers ``arm_finger_l`` / ``arm_finger_r`` (slides, opening = positive).

With all joints at 0 the arm stretches horizontally along world +x. The gripper frame
(body ``arm_hand``) has x = pointing direction (wrist to fingertips), y = the axis the
fingers close along. Because the three pitch joints are parallel, an end-effector pose
is ``(tcp, phi, roll)``: the tool centre point between the fingertips, the pointing
elevation ``phi`` (radians, -pi/2 = straight down) within the vertical plane through
the base axis, and the wrist roll. :func:`inverse` solves it in closed form (elbow up),
:func:`forward` checks it; both are plain numpy so motion can be planned and tested
without MuJoCo.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sanet.sim.scene import ATTACHMENT_GROUP, el, rgba

JOINTS = ("arm_yaw", "arm_shoulder", "arm_elbow", "arm_wrist_pitch", "arm_wrist_roll")
FINGERS = ("arm_finger_l", "arm_finger_r")


@dataclass(frozen=True)
class ArmGeometry:
    """Link lengths (m) and joint limits of the arm.

    ``shoulder_height``: shoulder axis above the mounting surface; ``upper``/``fore``:
    shoulder-elbow and elbow-wrist distances; ``hand``: wrist pitch axis to the roll
    joint; ``tcp``: roll joint to the tool centre point, ``tcp_inset`` inside the fingertips.
    ``max_fold`` bounds the elbow (and wrist) bend so links do not fold into each other.
    """

    shoulder_height: float = 0.07
    upper: float = 0.16
    fore: float = 0.16
    hand: float = 0.03
    tcp: float = 0.06
    finger_length: float = 0.044
    tcp_inset: float = 0.014  # the tool centre point lies this far inside the fingertips
    finger_open: float = 0.026  # m per finger from the centre line, fully open
    finger_thickness: float = 0.004  # half thickness: a finger touching an object sits this far out
    max_fold: float = math.radians(158.0)
    reach_margin: float = 0.97  # fraction of upper + fore the wrist may be away

    def __post_init__(self) -> None:
        lengths = (self.shoulder_height, self.upper, self.fore, self.hand, self.tcp)
        if min(lengths) <= 0 or min(self.finger_length, self.finger_open, self.tcp_inset) <= 0:
            raise ValueError(f"arm lengths must be positive, got {lengths}")
        if not math.radians(90) < self.max_fold < math.pi:
            raise ValueError("max_fold must be between 90 and 180 degrees")
        if not 0.5 < self.reach_margin <= 1.0:
            raise ValueError("reach_margin must be in (0.5, 1]")

    @property
    def wrist_to_tcp(self) -> float:
        return self.hand + self.tcp


class Unreachable(ValueError):
    """An end-effector pose the arm cannot take (too far, too folded, or on the base axis)."""


def pointing(yaw: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Unit pointing directions ``(..., 3)`` for base yaw and pointing elevation."""
    yaw, phi = np.asarray(yaw, float), np.asarray(phi, float)
    return np.stack([np.cos(yaw) * np.cos(phi), np.sin(yaw) * np.cos(phi), np.sin(phi)], -1)


def pointing_class(direction: np.ndarray) -> np.ndarray:
    """Index into ``point+x, point-x, point+y, point-y, point+z, point-z`` of each direction:
    the signed world axis nearest to it (ties go to the lower axis, x before y before z)."""
    d = np.asarray(direction, float)
    axis = np.argmax(np.round(np.abs(d), 9), axis=-1)
    negative = np.take_along_axis(d, axis[..., None], -1)[..., 0] < 0
    return (2 * axis + negative).astype(np.int64)


def hand_rotation(yaw: np.ndarray, phi: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """World-from-gripper rotations ``(..., 3, 3)``: ``Rz(yaw) Ry(-phi) Rx(roll)``."""
    yaw, phi, roll = (np.asarray(a, float) for a in (yaw, phi, roll))
    cy, sy, cp, sp, cr, sr = (
        np.cos(yaw),
        np.sin(yaw),
        np.cos(phi),
        np.sin(phi),
        np.cos(roll),
        np.sin(roll),
    )
    z, o = np.zeros_like(cy), np.ones_like(cy)
    rz = np.stack(
        [np.stack([cy, -sy, z], -1), np.stack([sy, cy, z], -1), np.stack([z, z, o], -1)], -2
    )
    ry = np.stack(
        [np.stack([cp, z, -sp], -1), np.stack([z, o, z], -1), np.stack([sp, z, cp], -1)], -2
    )
    rx = np.stack(
        [np.stack([o, z, z], -1), np.stack([z, cr, -sr], -1), np.stack([z, sr, cr], -1)], -2
    )
    return rz @ ry @ rx


def inverse(
    geo: ArmGeometry,
    tcp: np.ndarray,
    phi: np.ndarray,
    roll: np.ndarray,
    base: Sequence[float] = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Joint angles ``(N, 5)`` (yaw, shoulder, elbow, wrist pitch, roll) for TCP points
    ``(N, 3)`` (world, m) with pointing elevations and rolls ``(N,)``; elbow-up solution.

    Raises :class:`Unreachable` naming the first pose that cannot be taken.
    """
    p = np.atleast_2d(np.asarray(tcp, float)) - np.asarray(base, float)
    phi, roll = (
        np.broadcast_to(phi, len(p)).astype(float),
        np.broadcast_to(roll, len(p)).astype(float),
    )
    r = np.hypot(p[:, 0], p[:, 1])
    yaw = np.arctan2(p[:, 1], p[:, 0])
    rw = r - geo.wrist_to_tcp * np.cos(phi)
    zw = p[:, 2] - geo.shoulder_height - geo.wrist_to_tcp * np.sin(phi)
    d2 = rw**2 + zw**2
    l1, l2 = geo.upper, geo.fore
    c2 = (d2 - l1**2 - l2**2) / (2 * l1 * l2)
    elbow = -np.arccos(np.clip(c2, -1.0, 1.0))  # negative: the forearm bends down, elbow up
    shoulder = np.arctan2(zw, rw) + np.arctan2(l2 * np.sin(-elbow), l1 + l2 * np.cos(elbow))
    wrist = np.remainder(phi - shoulder - elbow + np.pi, 2 * np.pi) - np.pi
    d = np.sqrt(d2)
    bad = (r < 0.03) | (d > geo.reach_margin * (l1 + l2)) | (np.abs(elbow) > geo.max_fold)
    bad |= np.abs(wrist) > geo.max_fold
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise Unreachable(
            f"pose {i}: tcp {np.round(p[i], 3).tolist()} (base frame), "
            f"phi {math.degrees(phi[i]):.0f} deg: "
            f"r {r[i]:.3f} m, wrist distance {d[i]:.3f} m, elbow {math.degrees(elbow[i]):.0f} deg, "
            f"wrist {math.degrees(wrist[i]):.0f} deg"
        )
    return np.column_stack([yaw, shoulder, elbow, wrist, roll])


def forward(
    geo: ArmGeometry, q: np.ndarray, base: Sequence[float] = (0.0, 0.0, 0.0)
) -> tuple[np.ndarray, np.ndarray]:
    """TCP positions ``(N, 3)`` and gripper rotations ``(N, 3, 3)`` of joint angles ``(N, 5)``."""
    q = np.atleast_2d(np.asarray(q, float))
    yaw, a1, a12 = q[:, 0], q[:, 1], q[:, 1] + q[:, 2]
    phi = a12 + q[:, 3]
    r = geo.upper * np.cos(a1) + geo.fore * np.cos(a12) + geo.wrist_to_tcp * np.cos(phi)
    z = (
        geo.shoulder_height
        + geo.upper * np.sin(a1)
        + geo.fore * np.sin(a12)
        + geo.wrist_to_tcp * np.sin(phi)
    )
    tcp = np.column_stack([r * np.cos(yaw), r * np.sin(yaw), z]) + np.asarray(base, float)
    return tcp, hand_rotation(yaw, phi, q[:, 4])


def joint_points(
    geo: ArmGeometry, q: np.ndarray, base: Sequence[float] = (0.0, 0.0, 0.0)
) -> tuple[np.ndarray, np.ndarray]:
    """World positions ``(N, 3)`` of the elbow and the wrist pitch axis (for clearance checks)."""
    q = np.atleast_2d(np.asarray(q, float))
    yaw, a1, a12 = q[:, 0], q[:, 1], q[:, 1] + q[:, 2]
    radial = np.column_stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)])
    up = np.array([0.0, 0.0, 1.0])
    shoulder = np.asarray(base, float) + geo.shoulder_height * up
    elbow = shoulder + geo.upper * (np.cos(a1)[:, None] * radial + np.sin(a1)[:, None] * up)
    wrist = elbow + geo.fore * (np.cos(a12)[:, None] * radial + np.sin(a12)[:, None] * up)
    return elbow, wrist


# -- MJCF -----------------------------------------------------------------------------------
def arm_xml(
    geo: ArmGeometry,
    group: int,
    pos: Sequence[float],
    rng: np.random.Generator,
    sleeves: float = 0.0,
) -> str:
    """The arm as an MJCF body tree at ``pos`` (its mounting point), every geom in ``group``.

    Dynamixel-like servos (dark grey boxes) joined by black brackets, a round base plate
    and a parallel gripper with lighter finger pads. ``sleeves`` > 0 adds a cloth sleeve
    (in ``ATTACHMENT_GROUP``) over the upper arm and the forearm that hides about that
    fraction of the arm's silhouette (the occlusion scenario).
    """
    servo = rgba(np.full(3, rng.uniform(0.22, 0.38)))
    bracket = rgba(np.full(3, rng.uniform(0.02, 0.07)))
    pad = rgba(np.clip(np.array([0.55, 0.55, 0.58]) + rng.uniform(-0.1, 0.1), 0, 1))
    base_rgb = rgba(np.full(3, rng.uniform(0.15, 0.3)))

    def geom(**a: object) -> str:
        return el("geom", group=group, contype=0, conaffinity=0, **a)

    def servo_box(center: Sequence[float], axis_y: bool = True) -> str:
        # a 32 x 50 x 40 mm servo; its long side across the arm when axis_y
        size = (0.02, 0.025, 0.016) if axis_y else (0.016, 0.02, 0.025)
        return geom(type="box", size=size, pos=center, rgba=servo)

    def link(length: float) -> list[str]:
        side = [
            geom(
                type="box",
                size=(length / 2 - 0.012, 0.002, 0.012),
                pos=(length / 2, s * 0.023, 0),
                rgba=bracket,
            )
            for s in (1, -1)
        ]
        return [
            *side,
            geom(type="box", size=(0.008, 0.021, 0.01), pos=(length / 2, 0, 0), rgba=bracket),
        ]

    def sleeve(length: float) -> list[str]:
        if sleeves <= 0:
            return []
        cover = min(1.0, sleeves / 0.5) * 0.9 * length
        cloth = rgba(np.clip(np.array([0.92, 0.9, 0.84]) + rng.uniform(-0.06, 0.04), 0, 1))
        return [
            el(
                "geom",
                type="capsule",
                fromto=(length / 2 - cover / 2, 0, 0, length / 2 + cover / 2, 0, 0),
                size=(0.034,),
                rgba=cloth,
                group=ATTACHMENT_GROUP,
                contype=0,
                conaffinity=0,
            )
        ]

    fl, f0 = geo.finger_length, geo.tcp - geo.finger_length + geo.tcp_inset  # fingers start here
    finger = [
        geom(type="box", size=(fl / 2, 0.004, 0.011), pos=(fl / 2, 0, 0), rgba=bracket),
        geom(
            type="box", size=(fl / 2 - 0.006, 0.0015, 0.009), pos=(fl / 2 + 0.004, 0, 0), rgba=pad
        ),
    ]
    # closed fingers meet on the centre line; the animation slides them apart
    fingers = [
        el("body", [el("joint", name=n, type="slide", axis=(0, s, 0)), *finger], pos=(f0, 0, 0))
        for n, s in zip(FINGERS, (1, -1), strict=True)
    ]
    hand = el(
        "body",
        [
            el("joint", name="arm_wrist_roll", type="hinge", axis=(1, 0, 0)),
            geom(type="box", size=(0.012, 0.018, 0.016), pos=(0.0, 0, 0), rgba=servo),
            geom(type="box", size=(0.004, 0.034, 0.014), pos=(f0 - 0.004, 0, 0), rgba=bracket),
            geom(type="box", size=(0.012, 0.016, 0.018), pos=(f0 - 0.016, 0, -0.03), rgba=servo),
            *fingers,
            el("site", name="arm_tcp", pos=(geo.tcp, 0, 0), size=(0.004,)),
        ],
        name="arm_hand",
        pos=(geo.hand, 0, 0),
    )
    wrist = el(
        "body",
        [
            el("joint", name="arm_wrist_pitch", type="hinge", axis=(0, -1, 0)),
            servo_box((0.0, 0, 0)),
            *[
                geom(
                    type="box",
                    size=(geo.hand / 2, 0.002, 0.012),
                    pos=(geo.hand / 2, s * 0.02, 0),
                    rgba=bracket,
                )
                for s in (1, -1)
            ],
            hand,
        ],
        name="arm_wrist",
        pos=(geo.fore, 0, 0),
    )
    fore = el(
        "body",
        [
            el("joint", name="arm_elbow", type="hinge", axis=(0, -1, 0)),
            servo_box((0.0, 0, 0)),
            *link(geo.fore),
            *sleeve(geo.fore),
            wrist,
        ],
        name="arm_fore",
        pos=(geo.upper, 0, 0),
    )
    upper = el(
        "body",
        [
            el("joint", name="arm_shoulder", type="hinge", axis=(0, -1, 0)),
            servo_box((0.0, 0, 0)),
            *link(geo.upper),
            *sleeve(geo.upper),
            fore,
        ],
        name="arm_upper",
        pos=(0, 0, geo.shoulder_height - 0.03),
    )
    turret = el(
        "body",
        [
            el("joint", name="arm_yaw", type="hinge", axis=(0, 0, 1)),
            geom(type="cylinder", size=(0.03, 0.004), pos=(0, 0, 0.004), rgba=bracket),
            servo_box((0, 0, 0.018), axis_y=False),
            *[
                geom(
                    type="box",
                    size=(0.014, 0.002, 0.02),
                    pos=(0, s * 0.027, geo.shoulder_height - 0.05),
                    rgba=bracket,
                )
                for s in (1, -1)
            ],
            upper,
        ],
        name="arm_turret",
        pos=(0, 0, 0.03),
    )
    return el(
        "body",
        [
            geom(type="cylinder", size=(0.05, 0.004), pos=(0, 0, 0.004), rgba=bracket),
            geom(type="cylinder", size=(0.042, 0.013), pos=(0, 0, 0.017), rgba=base_rgb),
            turret,
        ],
        name="arm_base",
        pos=pos,
    )
