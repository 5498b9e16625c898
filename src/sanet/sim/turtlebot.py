"""TurtleBot-2-like robots and occluding covers, built from primitives.

MuJoCo ships no robot models, and none are needed: a Kobuki base (a 0.354 m disc with
a bumper over its front half), three black plates on aluminium posts, a Kinect on the
middle plate facing forward and a coloured marker box on top make a robot that is as
nearly rotationally symmetric as the real one. The orientation cues are the few a real
TurtleBot has: the Kinect (and its lenses) sits toward the front, the bumper and the
status LEDs are at the front, the netbook on the bottom plate sits toward the back.

Body frames: origin on the floor under the robot's centre, x forward, z up.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sanet.sim.scene import ATTACHMENT_GROUP, contact_shadow, el, rgba

BASE_RADIUS = 0.177
TOP_PLATE_Z = 0.40
MARKER_SIZE = 0.12
HEIGHT = TOP_PLATE_Z + 0.006 + MARKER_SIZE  # top of the marker
CENTER_Z = 0.25  # a point well inside the robot, used by geometry checks

_PLATE_Z = (0.135, 0.27, TOP_PLATE_Z)
_POSTS = tuple(
    (0.145 * math.cos(math.radians(a)), 0.145 * math.sin(math.radians(a)))
    for a in (50, 130, 230, 310)
)


def turtlebot(
    name: str,
    group: int,
    marker_rgb: Sequence[float],
    rng: np.random.Generator,
    attachments: Sequence[str] = (),
) -> str:
    """A mocap body called ``name`` with all robot geoms in ``group``.

    ``attachments`` are extra geoms (e.g. :func:`cover`) placed on the same body; they
    keep their own group. Small colour variations make each robot a little different.
    """
    dark = rng.uniform(0.08, 0.14)
    base_rgb = (dark, dark, dark + 0.01)
    bumper_rgb = (dark * 0.6,) * 3
    plate_rgb = (0.05, 0.05, 0.05)
    metal = (0.72, 0.72, 0.75)

    def geom(**a: object) -> str:
        return el("geom", group=group, contype=0, conaffinity=0, **a)

    g = [
        geom(type="cylinder", size=(BASE_RADIUS, 0.039), pos=(0, 0, 0.051), rgba=rgba(base_rgb)),
        geom(
            type="cylinder", size=(0.165, 0.003), pos=(0, 0, 0.092), rgba=rgba((0.18, 0.18, 0.19))
        ),
    ]
    # bumper: seven flat segments around the front half of the base
    for i in range(7):
        a = math.radians(-75 + 25 * i)
        r = BASE_RADIUS + 0.004
        g.append(
            geom(
                type="box",
                size=(0.004, 0.024, 0.02),
                pos=(r * math.cos(a), r * math.sin(a), 0.045),
                euler=(0, 0, a),
                rgba=rgba(bumper_rgb),
            )
        )
    # status LEDs and power button on the front of the base top
    for dy, col in ((-0.03, (0.1, 0.9, 0.2)), (0.0, (0.95, 0.6, 0.1)), (0.03, (0.1, 0.9, 0.2))):
        g.append(geom(type="sphere", size=(0.007,), pos=(0.12, dy, 0.095), rgba=rgba(col)))
    for z0, z1 in zip((0.095, *_PLATE_Z[:-1]), _PLATE_Z, strict=True):
        for x, y in _POSTS:
            g.append(
                geom(
                    type="cylinder",
                    size=(0.006, (z1 - z0) / 2),
                    pos=(x, y, (z0 + z1) / 2),
                    rgba=rgba(metal),
                )
            )
    for z in _PLATE_Z:
        g.append(geom(type="cylinder", size=(0.16, 0.003), pos=(0, 0, z), rgba=rgba(plate_rgb)))
    # netbook on the bottom plate, toward the back
    g.append(
        geom(
            type="box",
            size=(0.1, 0.13, 0.012),
            pos=(-0.035, 0, _PLATE_Z[0] + 0.015),
            rgba=rgba((0.2, 0.2, 0.22)),
        )
    )
    # Kinect on the middle plate, toward the front: stand, bar, lenses on its front face
    kz = _PLATE_Z[1] + 0.003
    g += [
        geom(
            type="box",
            size=(0.02, 0.03, 0.012),
            pos=(0.07, 0, kz + 0.012),
            rgba=rgba((0.1, 0.1, 0.1)),
        ),
        geom(
            type="box",
            size=(0.032, 0.14, 0.02),
            pos=(0.075, 0, kz + 0.044),
            rgba=rgba((0.03, 0.03, 0.03)),
        ),
    ]
    for dy in (-0.07, -0.01, 0.03):
        g.append(
            geom(
                type="cylinder",
                size=(0.008, 0.002),
                pos=(0.108, dy, kz + 0.044),
                euler=(0, math.pi / 2, 0),
                rgba=rgba((0.25, 0.25, 0.3)),
            )
        )
    g.append(
        geom(
            type="box",
            size=(MARKER_SIZE / 2,) * 3,
            pos=(0, 0, TOP_PLATE_Z + 0.003 + MARKER_SIZE / 2),
            rgba=rgba(marker_rgb),
        )
    )
    return el(
        "body",
        [*g, contact_shadow(BASE_RADIUS), *attachments],
        name=name,
        mocap=True,
        pos=(0, 0, 0),
    )


# measured hidden fraction -> height (m) of the cover's lower edge
_COVER_HIDDEN = (0.0, 0.38, 0.45, 0.51, 0.67, 0.9)
_COVER_BOTTOM = (HEIGHT, 0.3, 0.25, 0.2, 0.13, 0.02)


def cover(
    kind: str,
    rng: np.random.Generator,
    fraction: float = 0.5,
    height: float = HEIGHT,
    radius: float = 0.2,
) -> str:
    """A cover that hides about ``fraction`` of a robot's silhouette, from the top down.

    ``height`` and ``radius`` (m) are the robot's: the cover reaches 2 cm above its top and
    its lower edge scales with the height (the table below is the TurtleBot's).

    ``kind`` is ``"box"`` (a cardboard box put over the robot) or ``"cloth"`` (a white
    sheet draped over it). The cover's lower edge comes from a table measured with the
    generator (6 episodes of the ``occlusion`` scenario over all vantage points: a lower
    edge at 0.2 m leaves a median visible fraction of 0.50); the generator records the
    exact visible fraction of every frame.
    """
    bottom = float(np.interp(fraction, _COVER_HIDDEN, _COVER_BOTTOM)) * (height / HEIGHT)
    half_h = (height + 0.02 - bottom) / 2
    zc = bottom + half_h
    common = {"group": ATTACHMENT_GROUP, "contype": 0, "conaffinity": 0}
    if kind == "box":
        shade = rng.uniform(0.85, 1.0)
        col = rgba((0.62 * shade, 0.46 * shade, 0.28 * shade))
        tilt = rng.uniform(-0.05, 0.05)
        return el(
            "geom",
            type="box",
            size=(radius, radius, half_h),
            pos=(0, 0, zc),
            euler=(0, 0, tilt),
            rgba=col,
            **common,
        )
    if kind == "cloth":
        col = rgba((0.93, 0.93, 0.9))
        return el(
            "geom", type="cylinder", size=(radius, half_h), pos=(0, 0, zc), rgba=col, **common
        )
    raise ValueError(f"unknown cover kind {kind!r}; known: box, cloth")
