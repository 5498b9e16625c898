"""The static scene of the manipulation world: a lab room, the table, the two bins, clutter.

The arm stands at the centre of a table in a room with a door, shelves and posters;
the two bins lie left and right of the arm (``y = ±BIN_Y``), and a few everyday things
(a laptop, mugs, a cable spool, a notebook) sit on the table outside the arm's grid.
Positions of the fixed furniture stay (it is one lab), while materials, textures, the
clutter's placement and the lights are drawn per episode (domain randomisation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sanet.sim.scene import (
    STATIC_GROUP,
    SceneBuilder,
    el,
    grain_texture,
    jitter,
    plaster_texture,
    poster_texture,
    rgba,
    tile_texture,
)

ROOM_HALF = 2.6  # m, walls at x, y = ±ROOM_HALF around the arm
ROOM_HEIGHT = 2.7
TABLE_HALF = (0.55, 0.42)
BIN_Y = 0.165  # bin centre lines
BIN_HALF = (0.105, 0.0425, 0.0225)  # outer half extents of a bin
BIN_WALL = 0.004
POSTER_SEED = 31415  # the lab's posters are the same in every episode

TABLE_PALETTE = ((0.72, 0.56, 0.38), (0.85, 0.85, 0.82), (0.6, 0.62, 0.64), (0.78, 0.7, 0.55))
FLOOR_PALETTE = ((0.5, 0.5, 0.52), (0.62, 0.55, 0.45), (0.35, 0.38, 0.42), (0.7, 0.68, 0.62))
WALL_PALETTE = ((0.92, 0.9, 0.84), (0.85, 0.87, 0.9), (0.82, 0.87, 0.8), (0.9, 0.84, 0.74))
BIN_PALETTE = ((0.2, 0.3, 0.55), (0.25, 0.25, 0.27), (0.85, 0.85, 0.85), (0.3, 0.5, 0.3))


@dataclass(frozen=True)
class Bin:
    """A bin on the table: its centre (x, y) and the item type it collects."""

    x: float
    y: float
    kind: int

    def slot(self, n: int, half_height: float, table_z: float) -> np.ndarray:
        """Resting centre of the ``n``-th item dropped into the bin (3 x 2 slots, then stacked)."""
        layer, i = divmod(n, 6)
        sx = (i % 3 - 1) * 0.06
        sy = (i // 3 - 0.5) * 0.04
        return np.array(
            [self.x + sx, self.y + sy, table_z + BIN_WALL + half_height * (2 * layer + 1)]
        )


def build_workcell(
    sb: SceneBuilder,
    rng: np.random.Generator,
    table_z: float,
    bins: list[Bin],
    item_rgb: list[tuple[float, ...]],
    light_scale: float,
    shadows: bool,
) -> None:
    """Add the room, the table, the bins (with a label in their item's colour) and clutter."""
    floor_rgb = jitter(rng, FLOOR_PALETTE[rng.integers(len(FLOOR_PALETTE))], 0.05)
    floor = tile_texture(rng, floor_rgb) if rng.random() < 0.5 else grain_texture(rng, floor_rgb)
    sb.png_texture("floor", floor, repeat=(2 * ROOM_HALF, 2 * ROOM_HALF), specular=0.2)
    sb.png_texture("wall", plaster_texture(rng, jitter(rng, WALL_PALETTE[rng.integers(4)], 0.04)))
    table_rgb = jitter(rng, TABLE_PALETTE[rng.integers(len(TABLE_PALETTE))], 0.05)
    sb.png_texture(
        "table", grain_texture(rng, table_rgb), repeat=(2, 2), specular=float(rng.uniform(0.1, 0.4))
    )
    sb.material("metal", rgba=(0.7, 0.7, 0.72, 1), specular=0.7, shininess=0.7)
    sb.material("dark", rgba=rgba(jitter(rng, (0.15, 0.15, 0.16), 0.05)))
    sb.material("lamp", rgba=(1, 1, 0.97, 1), emission=1.0)
    sb.material(
        "bin",
        rgba=rgba(jitter(rng, BIN_PALETTE[rng.integers(len(BIN_PALETTE))], 0.05)),
        specular=0.3,
    )

    h = ROOM_HALF
    sb.add(el("geom", name="floor", type="plane", size=(h, h, 0.1), material="floor"))
    for i, (pos, size) in enumerate(
        (
            ((h, 0), (0.05, h, ROOM_HEIGHT / 2)),
            ((-h, 0), (0.05, h, ROOM_HEIGHT / 2)),
            ((0, h), (h, 0.05, ROOM_HEIGHT / 2)),
            ((0, -h), (h, 0.05, ROOM_HEIGHT / 2)),
        )
    ):
        sb.add(
            el(
                "geom",
                name=f"wall{i}",
                type="box",
                size=size,
                pos=(*pos, ROOM_HEIGHT / 2),
                material="wall",
            )
        )
    sb.add(
        el("geom", type="box", size=(0.45, 0.02, 1.0), pos=(0.8, h - 0.03, 1.0), material="dark")
    )  # door
    sb.add(
        el("geom", type="box", size=(0.02, 0.6, 0.9), pos=(-h + 0.2, -0.5, 0.9), material="metal")
    )  # shelf
    for z in (0.4, 0.9, 1.4):
        sb.add(
            el(
                "geom",
                type="box",
                size=(0.18, 0.6, 0.01),
                pos=(-h + 0.2, -0.5, z),
                material="metal",
            )
        )
        for _ in range(int(rng.integers(1, 4))):  # boxes on the shelf
            s = rng.uniform(0.06, 0.15, 3)
            sb.add(
                el(
                    "geom",
                    type="box",
                    size=s,
                    pos=(-h + 0.2, rng.uniform(-1.0, 0.0), z + 0.01 + s[2]),
                    rgba=rgba(rng.uniform(0.2, 0.9, 3)),
                )
            )
    poster_rng = np.random.default_rng(POSTER_SEED)
    for n, (x, y, yaw) in enumerate(
        ((-1.0, h - 0.06, 0.0), (h - 0.06, 0.7, math.pi / 2), (0.5, -h + 0.06, 0.0))
    ):
        sb.png_texture(f"poster{n}", poster_texture(poster_rng), specular=0.05)
        sb.add(
            el(
                "geom",
                type="box",
                size=(0.3, 0.004, 0.42),
                pos=(x, y, 1.5),
                euler=(0, 0, yaw),
                material=f"poster{n}",
            )
        )

    tx, ty = TABLE_HALF
    sb.add(
        el(
            "geom",
            name="table",
            type="box",
            size=(tx, ty, 0.015),
            pos=(0, 0, table_z - 0.015),
            material="table",
        )
    )
    for sx in (1, -1):
        for sy in (1, -1):
            sb.add(
                el(
                    "geom",
                    type="box",
                    size=(0.02, 0.02, (table_z - 0.03) / 2),
                    pos=(sx * (tx - 0.05), sy * (ty - 0.05), (table_z - 0.03) / 2),
                    material="metal",
                )
            )
    for b in bins:
        _bin(sb, b, table_z, item_rgb[b.kind])
    _clutter(sb, rng, table_z)

    lamp_scale = light_scale * float(rng.uniform(0.75, 1.2))
    for k, (x, y) in enumerate(((0.0, 0.0), (1.4, 1.2), (-1.4, -1.2), (1.4, -1.3), (-1.3, 1.3))):
        x, y = x + rng.uniform(-0.3, 0.3), y + rng.uniform(-0.3, 0.3)
        sb.add(
            el(
                "geom",
                type="box",
                size=(0.3, 0.15, 0.01),
                pos=(x, y, ROOM_HEIGHT - 0.01),
                material="lamp",
            )
        )
        d = (float(rng.normal(0, 0.15)), float(rng.normal(0, 0.15)), -1.0)
        sb.light(
            (x, y, ROOM_HEIGHT - 0.05),
            d,
            diffuse=(0.45 if k == 0 else 0.2) * lamp_scale * float(rng.uniform(0.85, 1.15)),
            specular=0.1 * lamp_scale,
            shadow=shadows and k == 0,
            attenuation=(1, 0.05, 0.02),
            cutoff=70.0,
        )


def _bin(sb: SceneBuilder, b: Bin, table_z: float, label_rgb: tuple[float, ...]) -> None:
    """An open tray: a floor, four walls and a label in its item's colour on the outer wall."""
    hx, hy, hz = BIN_HALF
    t = BIN_WALL
    z = table_z + hz

    def box(size: tuple[float, ...], pos: tuple[float, ...], **kw: object) -> str:
        return el("geom", type="box", size=size, pos=pos, group=STATIC_GROUP, **kw)

    sb.add(box((hx, hy, t / 2), (b.x, b.y, table_z + t / 2), material="bin"))
    for s in (1, -1):
        sb.add(
            box((hx, t / 2, hz), (b.x, b.y + s * (hy - t / 2), z), material="bin"),
            box((t / 2, hy, hz), (b.x + s * (hx - t / 2), b.y, z), material="bin"),
        )
    outer = math.copysign(hy + 0.001, b.y)
    sb.add(box((0.05, 0.001, 0.01), (b.x, b.y + outer, z + 0.004), rgba=rgba(label_rgb)))


def _clutter(sb: SceneBuilder, rng: np.random.Generator, table_z: float) -> None:
    """Everyday things on the table outside the arm's grid (|x| or |y| beyond 0.26 m)."""
    spots = [(x, y) for x in (-0.42, 0.0, 0.42) for y in (-0.33, 0.33)] + [
        (-0.42, 0.0),
        (0.42, 0.0),
    ]
    for n, i in enumerate(rng.permutation(len(spots))[: int(rng.integers(2, 5))]):
        x, y = np.asarray(spots[i]) + rng.uniform(-0.04, 0.04, 2)
        yaw = float(rng.uniform(0, math.pi))
        kind = n % 4
        if kind == 0:  # a laptop, closed
            sb.add(
                el(
                    "geom",
                    type="box",
                    size=(0.12, 0.09, 0.01),
                    pos=(x, y, table_z + 0.01),
                    euler=(0, 0, yaw),
                    rgba=rgba(jitter(rng, (0.3, 0.3, 0.32), 0.1)),
                )
            )
        elif kind == 1:  # a mug
            sb.add(
                el(
                    "geom",
                    type="cylinder",
                    size=(0.04, 0.05),
                    pos=(x, y, table_z + 0.05),
                    rgba=rgba(rng.uniform(0.1, 0.95, 3)),
                )
            )
        elif kind == 2:  # a cable spool
            sb.add(
                el(
                    "geom",
                    type="cylinder",
                    size=(0.06, 0.02),
                    pos=(x, y, table_z + 0.02),
                    rgba=rgba(jitter(rng, (0.1, 0.1, 0.1), 0.05)),
                )
            )
        else:  # a notebook
            sb.add(
                el(
                    "geom",
                    type="box",
                    size=(0.1, 0.075, 0.006),
                    pos=(x, y, table_z + 0.006),
                    euler=(0, 0, yaw),
                    rgba=rgba(rng.uniform(0.2, 0.95, 3)),
                )
            )
