"""A walking human (a moving distractor of the patrol and manipulation worlds), built from
primitives: a mocap body whose limbs swing on hinge joints."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sanet.sim.scene import DISTRACTOR_GROUP, el, rgba

HUMAN_JOINTS = ("hip_l", "hip_r", "shoulder_l", "shoulder_r")


def human(name: str, shirt_rgb: Sequence[float], rng: np.random.Generator) -> str:
    """A ~1.7 m human figure as a mocap body; its limbs swing on hinge joints named
    ``{name}_hip_l`` etc. (see :data:`HUMAN_JOINTS`), facing the body's +x."""
    skin = rgba(rng.choice([(0.87, 0.72, 0.6), (0.6, 0.43, 0.32), (0.4, 0.28, 0.2)]))
    pants = rgba(rng.choice([(0.12, 0.14, 0.25), (0.2, 0.2, 0.2), (0.35, 0.3, 0.25)]))
    shirt = rgba(shirt_rgb)
    common = {"group": DISTRACTOR_GROUP, "contype": 0, "conaffinity": 0}

    def limb(side: str, y: float, z: float, length: float, radius: float, col: tuple) -> str:
        joint = f"{name}_{side}"
        return el(
            "body",
            [
                el("joint", name=joint, type="hinge", axis=(0, 1, 0)),
                el(
                    "geom",
                    type="capsule",
                    fromto=(0, 0, 0, 0, 0, -length),
                    size=(radius,),
                    rgba=col,
                    **common,
                ),
            ],
            pos=(0, y, z),
        )

    parts = [
        el("geom", type="box", size=(0.11, 0.19, 0.27), pos=(0, 0, 1.17), rgba=shirt, **common),
        el(
            "geom",
            type="capsule",
            fromto=(0, -0.1, 0.9, 0, 0.1, 0.9),
            size=(0.1,),
            rgba=pants,
            **common,
        ),
        el("geom", type="cylinder", size=(0.05, 0.04), pos=(0, 0, 1.47), rgba=skin, **common),
        el("geom", type="sphere", size=(0.1,), pos=(0.01, 0, 1.6), rgba=skin, **common),
        limb("hip_l", 0.1, 0.9, 0.82, 0.075, pants),
        limb("hip_r", -0.1, 0.9, 0.82, 0.075, pants),
        limb("shoulder_l", 0.24, 1.4, 0.62, 0.05, shirt),
        limb("shoulder_r", -0.24, 1.4, 0.62, 0.05, shirt),
    ]
    return el("body", parts, name=name, mocap=True, pos=(0, 0, 0))


def gait_angles(phase: np.ndarray, walking: np.ndarray) -> dict[str, np.ndarray]:
    """Joint angles of :func:`human` for a gait ``phase`` (rad); limbs hang still when not walking."""
    swing = np.where(walking, 0.45 * np.sin(phase), 0.0)
    return {"hip_l": swing, "hip_r": -swing, "shoulder_l": -0.7 * swing, "shoulder_r": 0.7 * swing}
