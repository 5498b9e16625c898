"""Building MuJoCo scenes (MJCF) from primitives, procedural textures and lights.

Worlds describe their scene with :class:`SceneBuilder`; it produces an MJCF string plus
an in-memory asset table (PNG textures drawn with numpy), so a scene needs no files on
disk and every texture is a pure function of the episode's random generator (MuJoCo's
own ``random`` texture marks are not seeded by us, so they are not used).

Geom groups carry meaning for the generator core: it hides groups to render the
background and each expert alone. Worlds must put their geoms in these groups:

* ``STATIC_GROUP`` (0): the static scene, including static distractors;
* ``expert_group(k)`` (1..3): every geom of expert ``k`` (at most ``MAX_EXPERTS``);
* ``ATTACHMENT_GROUP`` (4): things that move with an expert but are not the expert
  (an occluding cover); hidden in the background and the unoccluded renders;
* ``DISTRACTOR_GROUP`` (5): moving distractors (a walking human); hidden in the
  background, which shows the static scene only.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import cv2
import mujoco
import numpy as np

STATIC_GROUP = 0
MAX_EXPERTS = 3
ATTACHMENT_GROUP = 4
DISTRACTOR_GROUP = 5


def expert_group(k: int) -> int:
    """Geom group of expert ``k`` (0-based)."""
    if not 0 <= k < MAX_EXPERTS:
        raise ValueError(
            f"expert index {k} out of range: a scene holds at most {MAX_EXPERTS} experts"
        )
    return 1 + k


# -- MJCF text ----------------------------------------------------------------------------
def fmt(value: object) -> str:
    """An MJCF attribute value: numbers with 5 decimals at most, sequences space-separated."""
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        s = f"{float(value):.5f}".rstrip("0").rstrip(".")
        return "0" if s in ("-0", "") else s
    if isinstance(value, Iterable):
        return " ".join(fmt(v) for v in value)
    raise TypeError(f"cannot write {type(value).__name__} as an MJCF attribute")


def el(tag: str, children: Sequence[str] = (), **attrs: object) -> str:
    """One XML element; ``None`` attributes are left out, ``class_`` writes ``class``."""
    parts = [tag] + [f'{k.rstrip("_")}="{fmt(v)}"' for k, v in attrs.items() if v is not None]
    head = " ".join(parts)
    if not children:
        return f"<{head}/>"
    return f"<{head}>" + "".join(children) + f"</{tag}>"


def yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of a rotation by ``yaw`` radians about world z."""
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


# -- colours and procedural textures --------------------------------------------------------
def jitter(rng: np.random.Generator, rgb: Sequence[float], amount: float) -> tuple[float, ...]:
    """``rgb`` (0..1) with each channel moved by up to ``amount``, clipped to 0..1."""
    c = np.clip(np.asarray(rgb, dtype=np.float64) + rng.uniform(-amount, amount, 3), 0.0, 1.0)
    return tuple(float(v) for v in c)


def rgba(rgb: Sequence[float], alpha: float = 1.0) -> tuple[float, ...]:
    return (*(float(v) for v in rgb), float(alpha))


def _to_u8(img: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)


def tile_texture(rng: np.random.Generator, base: Sequence[float], size: int = 128) -> np.ndarray:
    """Floor tiles: 2 x 2 slightly different tiles with grout lines and fine grain."""
    half = size // 2
    img = np.empty((size, size, 3))
    for i in range(2):
        for j in range(2):
            img[i * half : (i + 1) * half, j * half : (j + 1) * half] = jitter(rng, base, 0.04)
    img *= 1.0 + rng.normal(0.0, 0.03, (size, size, 1))
    grout = np.asarray(base) * 0.6
    img[:2], img[:, :2], img[half : half + 2], img[:, half : half + 2] = grout, grout, grout, grout
    return _to_u8(img)


def grain_texture(rng: np.random.Generator, base: Sequence[float], size: int = 128) -> np.ndarray:
    """A wood- or linoleum-like floor: streaks along one axis with low-frequency blotches."""
    streak = rng.normal(0.0, 0.06, (1, size, 1))
    streak = cv2.GaussianBlur(np.repeat(streak, size, 0), (0, 0), sigmaX=1.5, sigmaY=8.0)
    blotch = cv2.resize(rng.normal(0.0, 0.05, (4, 4)), (size, size))[..., None]
    return _to_u8(np.asarray(base) * (1.0 + streak.reshape(size, size, 1) + blotch))


def plaster_texture(rng: np.random.Generator, base: Sequence[float], size: int = 64) -> np.ndarray:
    """A wall: nearly flat paint with faint blotches (walls of real hallways are not uniform)."""
    blotch = cv2.resize(rng.normal(0.0, 0.04, (3, 3)), (size, size))[..., None]
    return _to_u8(np.asarray(base) * (1.0 + blotch + rng.normal(0.0, 0.01, (size, size, 1))))


def poster_texture(rng: np.random.Generator, width: int = 96, height: int = 128) -> np.ndarray:
    """A poster: a coloured background with blocks, a circle and text-like lines."""
    bg = rng.uniform(0.5, 1.0, 3)
    img = np.ones((height, width, 3)) * bg
    for _ in range(int(rng.integers(2, 5))):
        x0, y0 = int(rng.integers(0, width - 16)), int(rng.integers(0, height - 16))
        x1, y1 = x0 + int(rng.integers(12, width // 2)), y0 + int(rng.integers(8, height // 3))
        img[y0:y1, x0:x1] = rng.uniform(0.0, 1.0, 3)
    centre = (int(rng.integers(20, width - 20)), int(rng.integers(20, height - 20)))
    cv2.circle(img, centre, int(rng.integers(8, 20)), tuple(rng.uniform(0, 1, 3).tolist()), -1)
    for k in range(int(rng.integers(3, 7))):
        y = height - 10 - 8 * k
        cv2.line(img, (8, y), (int(rng.integers(30, width - 8)), y), (0.1, 0.1, 0.1), 2)
    return _to_u8(img)


def contact_shadow(radius: float) -> str:
    """A soft contact shadow under a robot of ``radius`` metres (real shadows are too slow to
    render on a CPU): it moves with the robot but is not the robot, so it goes with the
    attachments."""
    return el(
        "geom",
        type="cylinder",
        size=(radius + 0.03, 0.0005),
        pos=(0, 0, 0.0015),
        rgba=(0, 0, 0, 0.35),
        group=ATTACHMENT_GROUP,
        contype=0,
        conaffinity=0,
    )


# -- the scene builder -----------------------------------------------------------------------
class SceneBuilder:
    """Accumulates assets, lights, geoms and bodies, then writes MJCF and compiles it."""

    def __init__(self, name: str):
        self.name = name
        self.assets: list[str] = []
        self.files: dict[str, bytes] = {}
        self.world: list[str] = []
        self._materials: set[str] = set()

    def png_texture(
        self,
        name: str,
        image: np.ndarray,
        repeat: Sequence[float] = (1, 1),
        specular: float = 0.1,
        shininess: float = 0.1,
    ) -> str:
        """Add an RGB image as a 2D texture with a material of the same name; returns the name."""
        ok, buf = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        if not ok:
            raise ValueError(f"texture {name!r} could not be encoded")
        self.files[f"{name}.png"] = buf.tobytes()
        self.assets.append(el("texture", name=name, type="2d", file=f"{name}.png"))
        return self.material(
            name, texture=name, texrepeat=repeat, specular=specular, shininess=shininess
        )

    def material(self, name: str, **attrs: object) -> str:
        """Add a material (``rgba``, ``texture``, ``emission``, ...); returns its name."""
        if name in self._materials:
            raise ValueError(f"material {name!r} defined twice")
        self._materials.add(name)
        self.assets.append(el("material", name=name, **attrs))
        return name

    def light(
        self,
        pos: Sequence[float],
        direction: Sequence[float],
        diffuse: float,
        specular: float = 0.1,
        shadow: bool = False,
        directional: bool = False,
        attenuation: Sequence[float] = (1, 0, 0),
        cutoff: float = 80.0,
    ) -> None:
        """A white light of brightness ``diffuse`` (0..1 per channel)."""
        self.world.append(
            el(
                "light",
                pos=pos,
                dir=direction,
                diffuse=(diffuse,) * 3,
                specular=(specular,) * 3,
                castshadow=shadow,
                type="directional" if directional else "spot",
                attenuation=attenuation,
                cutoff=cutoff,
                exponent=1,
            )
        )

    def add(self, *xml: str) -> None:
        """Add elements (geoms, bodies, cameras) to the world body."""
        self.world.extend(xml)

    def to_xml(
        self,
        extent: float,
        center: Sequence[float],
        max_size: tuple[int, int],
        ambient: float = 0.3,
        headlight: float = 0.0,
    ) -> str:
        """The MJCF document.

        No multisampling (it would blend segmentation ids at edges, and costs time) and
        coarse tessellation (a 3x faster render on a CPU, hardly visible at 320 x 240).
        ``extent`` fixes the model extent, so ``znear``/``zfar`` (multiples of it) are
        known: near 0.05 m, far ``2 * extent``. ``max_size`` (width, height) sizes the
        offscreen buffer, which must cover every render.
        """
        w, h = max_size
        visual = el(
            "visual",
            [
                el("global", offwidth=w, offheight=h),
                el("map", znear=0.05 / extent, zfar=2.0),
                el("quality", shadowsize=2048, offsamples=0, numslices=16, numstacks=2, numquads=1),
                el(
                    "headlight",
                    ambient=(ambient,) * 3,
                    diffuse=(headlight,) * 3,
                    specular=(0, 0, 0),
                ),
            ],
        )
        return el(
            "mujoco",
            [
                el("compiler", angle="radian"),
                el("statistic", extent=extent, center=center),
                visual,
                el("asset", self.assets),
                el("worldbody", self.world),
            ],
            model=self.name,
        )

    def compile(self, xml: str) -> mujoco.MjModel:
        return compile_model(xml, self.files)


def compile_model(xml: str, files: dict[str, bytes]) -> mujoco.MjModel:
    """Compile MJCF with an in-memory asset table; a MuJoCo error becomes a ValueError."""
    try:
        return mujoco.MjModel.from_xml_string(xml, files)
    except ValueError as e:  # MuJoCo raises ValueError with the parser's message
        raise ValueError(f"scene does not compile: {e}") from None
