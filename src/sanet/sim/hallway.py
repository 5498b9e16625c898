"""The static hallway of the patrol world, built from a TaskSpec's cell map.

Walls stand on every edge between a free cell and a wall cell (or the outside of the
grid), merged into long runs; the floor, the ceiling with its lamp panels and spot
lights, doors, posters and a fire extinguisher give the coordinate stream the kind of
context a real hallway has. Fixtures keep their places (it is one building), while
colours, textures and lights are randomised per episode (domain randomisation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sanet.sim.scene import (
    SceneBuilder,
    el,
    grain_texture,
    jitter,
    plaster_texture,
    poster_texture,
    rgba,
    tile_texture,
)
from sanet.tasks import PATROL, TaskSpec

WALL_THICKNESS = 0.1
WALL_PALETTE = (
    (0.92, 0.9, 0.84),
    (0.85, 0.85, 0.86),
    (0.82, 0.87, 0.8),
    (0.8, 0.85, 0.9),
    (0.9, 0.84, 0.72),
)
FLOOR_PALETTE = (
    (0.55, 0.55, 0.55),
    (0.62, 0.55, 0.45),
    (0.45, 0.33, 0.22),
    (0.42, 0.47, 0.52),
    (0.7, 0.68, 0.62),
)
DOOR_PALETTE = (
    (0.55, 0.38, 0.22),
    (0.7, 0.52, 0.32),
    (0.3, 0.35, 0.45),
    (0.6, 0.15, 0.12),
    (0.85, 0.85, 0.82),
)
POSTER_SEED = 2718  # poster artwork is part of the building, the same in every episode


@dataclass(frozen=True)
class Wall:
    """A wall run: its inner face lies on a cell edge; ``normal`` points into the free cells."""

    start: tuple[float, float]
    end: tuple[float, float]
    normal: tuple[int, int]

    @property
    def length(self) -> float:
        return math.dist(self.start, self.end)


def wall_runs(task: TaskSpec) -> list[Wall]:
    """Merged wall runs around the free cells of a 2D task's cell map."""
    free = set(task.free_cells())
    (ox, oy), (cx, cy) = task.origin[:2], task.cell_size[:2]
    edges: dict[tuple[str, int, int], list[int]] = {}  # (axis, line, normal sign) -> cell indices
    for ix, iy in free:
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            if (ix + dx, iy + dy) in free:
                continue
            if dy:  # horizontal edge at y line iy (+1 if above)
                edges.setdefault(("h", iy + max(dy, 0), -dy), []).append(ix)
            else:
                edges.setdefault(("v", ix + max(dx, 0), -dx), []).append(iy)
    walls = []
    for (axis, line, sign), idx in sorted(edges.items()):
        idx.sort()
        runs, first = [], idx[0]
        for a, b in zip(idx, idx[1:] + [None], strict=True):
            if b != a + 1:
                runs.append((first, a + 1))
                first = b
        for lo, hi in runs:
            if axis == "h":
                y = oy + line * cy
                walls.append(Wall((ox + lo * cx, y), (ox + hi * cx, y), (0, sign)))
            else:
                x = ox + line * cx
                walls.append(Wall((x, oy + lo * cy), (x, oy + hi * cy), (sign, 0)))
    return walls


def _find_wall(walls: list[Wall], normal: tuple[int, int], at: tuple[float, float]) -> Wall:
    """The wall run with ``normal`` whose line passes through ``at`` within its extent."""
    for w in walls:
        if w.normal != normal:
            continue
        if normal[1] and abs(w.start[1] - at[1]) < 1e-6 and w.start[0] <= at[0] <= w.end[0]:
            return w
        if normal[0] and abs(w.start[0] - at[0]) < 1e-6 and w.start[1] <= at[1] <= w.end[1]:
            return w
    raise ValueError(
        f"no wall with normal {normal} at {at}: the fixture table does not fit the map"
    )


def _on_wall(w: Wall, along: float, z: float, depth: float) -> tuple[tuple[float, ...], float]:
    """World position ``along`` metres on a wall's inner face (``depth`` in front of it) and
    the yaw that turns a fixture's local x onto the wall's direction."""
    (x0, y0), (x1, y1) = w.start, w.end
    u = along / w.length
    p = (x0 + (x1 - x0) * u + w.normal[0] * depth, y0 + (y1 - y0) * u + w.normal[1] * depth, z)
    return p, math.atan2(y1 - y0, x1 - x0)


# fixtures of the PATROL hallway: (kind, wall normal, point on the wall line, width)
FIXTURES = (
    ("door", (0, 1), (1.0, 0.5), 0.9),
    ("door", (0, 1), (4.5, 0.5), 0.9),
    ("door", (0, -1), (5.2, 2.0), 0.9),
    ("door", (0, -1), (8.0, 2.0), 0.9),
    ("door", (1, 0), (0.0, 1.25), 0.9),
    ("double_door", (-1, 0), (9.0, 1.25), 1.3),
    ("poster", (0, 1), (3.4, 0.5), 0.5),
    ("poster", (0, 1), (5.5, 0.5), 0.5),
    ("poster", (0, 1), (8.0, 0.5), 0.5),
    ("poster", (0, -1), (1.0, 2.0), 0.5),
    ("poster", (0, -1), (3.6, 2.0), 0.5),
    ("poster", (-1, 0), (3.0, 2.5), 0.4),
    ("extinguisher", (0, 1), (7.3, 0.5), 0.0),
    ("extinguisher", (0, -1), (0.4, 2.0), 0.0),
)


def room_fixtures(
    walls: list[Wall],
) -> tuple[tuple[str, tuple[int, int], tuple[float, float], float], ...]:
    """Fixtures of a cell map other than the lab hallway's, by a rule of the map alone (the
    same building in every episode): the middle of each wall run of 1 m or more, longest
    first, takes a door, a poster, a poster, an extinguisher, in turn."""
    out = []
    runs = sorted((w for w in walls if w.length >= 1.0), key=lambda w: (-w.length, w.start))
    for i, w in enumerate(runs):
        kind = ("door", "poster", "poster", "extinguisher")[i % 4]
        width = {"door": 0.9, "poster": 0.5, "extinguisher": 0.0}[kind]
        width = min(width, w.length - 0.3)
        mid = ((w.start[0] + w.end[0]) / 2, (w.start[1] + w.end[1]) / 2)
        out.append((kind, w.normal, mid, width))
    return tuple(out)


def build_hallway(
    sb: SceneBuilder,
    task: TaskSpec,
    rng: np.random.Generator,
    height: float,
    light_scale: float,
    shadows: bool,
) -> list[Wall]:
    """Add floor, walls, ceiling, lamps and fixtures of ``task``'s building (the lab hallway's
    fixtures on its map, :func:`room_fixtures` on another); returns the walls."""
    walls = wall_runs(task)
    nx, ny = task.grid_shape[:2]
    (ox, oy), (cx, cy) = task.origin[:2], task.cell_size[:2]
    size_x, size_y = nx * cx, ny * cy
    centre = (ox + size_x / 2, oy + size_y / 2)

    floor_rgb = jitter(rng, FLOOR_PALETTE[rng.integers(len(FLOOR_PALETTE))], 0.06)
    floor_img = (
        tile_texture(rng, floor_rgb) if rng.random() < 0.5 else grain_texture(rng, floor_rgb)
    )
    sb.png_texture(
        "floor", floor_img, repeat=(size_x, size_y), specular=float(rng.uniform(0.05, 0.4))
    )
    wall_rgb = jitter(rng, WALL_PALETTE[rng.integers(len(WALL_PALETTE))], 0.04)
    sb.png_texture("wall", plaster_texture(rng, wall_rgb), specular=0.05)
    sb.material("skirting", rgba=rgba(jitter(rng, (0.25, 0.22, 0.2), 0.08)))
    sb.material("ceiling", rgba=rgba(jitter(rng, (0.9, 0.9, 0.88), 0.03)))
    sb.material("lamp", rgba=(1, 1, 0.97, 1), emission=1.0)
    door_rgb = DOOR_PALETTE[rng.integers(len(DOOR_PALETTE))]
    sb.material("door", rgba=rgba(jitter(rng, door_rgb, 0.05)), specular=0.2)
    sb.material("frame", rgba=rgba(jitter(rng, (0.5, 0.5, 0.52), 0.1)), specular=0.3)
    sb.material("metal", rgba=(0.75, 0.75, 0.78, 1), specular=0.8, shininess=0.8)
    sb.material("red", rgba=(0.8, 0.05, 0.05, 1), specular=0.5)
    poster_rng = np.random.default_rng(POSTER_SEED)

    sb.add(
        el(
            "geom",
            name="floor",
            type="plane",
            size=(size_x / 2, size_y / 2, 0.1),
            pos=(*centre, 0),
            material="floor",
        )
    )
    sb.add(
        el(
            "geom",
            name="ceiling",
            type="box",
            size=(size_x / 2, size_y / 2, 0.02),
            pos=(*centre, height + 0.02),
            material="ceiling",
        )
    )
    t = WALL_THICKNESS
    for i, w in enumerate(walls):
        mid = (
            (w.start[0] + w.end[0]) / 2 - w.normal[0] * t / 2,
            (w.start[1] + w.end[1]) / 2 - w.normal[1] * t / 2,
        )
        half = (w.length / 2, t / 2) if w.normal[1] else (t / 2, w.length / 2)
        sb.add(
            el(
                "geom",
                name=f"wall{i}",
                type="box",
                size=(*half, height / 2),
                pos=(*mid, height / 2),
                material="wall",
            ),
            el(
                "geom",
                type="box",
                size=(half[0] + 0.01 * abs(w.normal[0]), half[1] + 0.01 * abs(w.normal[1]), 0.04),
                pos=(*mid, 0.04),
                material="skirting",
            ),
        )

    hallway = task.grid_shape == PATROL.grid_shape and task.cell_map == PATROL.cell_map
    fixtures = FIXTURES if hallway else room_fixtures(walls)
    for n, (kind, normal, at, width) in enumerate(fixtures):
        w = _find_wall(walls, normal, at)
        along = math.dist(w.start, at)
        if kind in ("door", "double_door"):
            p, yaw = _on_wall(w, along, 1.03, 0.015)
            sb.add(
                el(
                    "geom",
                    type="box",
                    size=(width / 2 + 0.06, 0.015, 1.06),
                    pos=p,
                    euler=(0, 0, yaw),
                    material="frame",
                )
            )
            p, _ = _on_wall(w, along, 1.0, 0.035)
            sb.add(
                el(
                    "geom",
                    type="box",
                    size=(width / 2, 0.01, 1.0),
                    pos=p,
                    euler=(0, 0, yaw),
                    material="door",
                )
            )
            for s in (1, -1) if kind == "double_door" else (1,):
                hp, _ = _on_wall(
                    w, along + s * (width / 2 - 0.1 if kind == "door" else 0.08), 1.0, 0.055
                )
                sb.add(
                    el(
                        "geom",
                        type="box",
                        size=(0.06, 0.012, 0.012),
                        pos=hp,
                        euler=(0, 0, yaw),
                        material="metal",
                    )
                )
        elif kind == "poster":
            p, yaw = _on_wall(w, along, 1.45, 0.006)
            sb.png_texture(f"poster{n}", poster_texture(poster_rng), specular=0.05)
            sb.add(
                el(
                    "geom",
                    type="box",
                    size=(width / 2, 0.004, width * 0.7),
                    pos=p,
                    euler=(0, 0, yaw),
                    material=f"poster{n}",
                )
            )
        else:  # extinguisher on a bracket
            p, _ = _on_wall(w, along, 0.6, 0.09)
            sb.add(
                el("geom", type="cylinder", size=(0.07, 0.22), pos=p, material="red"),
                el(
                    "geom",
                    type="cylinder",
                    size=(0.02, 0.04),
                    pos=(*p[:2], p[2] + 0.26),
                    material="metal",
                ),
            )

    lamp_scale = light_scale * float(rng.uniform(0.75, 1.2))
    for k, (x, y) in enumerate(lamp_positions(task)):
        sb.add(
            el(
                "geom",
                type="box",
                size=(0.15, 0.3, 0.01),
                pos=(x, y, height - 0.01),
                material="lamp",
            )
        )
        tilt = rng.normal(0.0, 0.15, 2)
        d = (float(tilt[0]), float(tilt[1]), -1.0)
        sb.light(
            (x, y, height - 0.05),
            d,
            diffuse=0.32 * lamp_scale * float(rng.uniform(0.85, 1.15)),
            specular=0.1 * lamp_scale,
            shadow=shadows and k == 0,
            attenuation=(1, 0.05, 0.02),
            cutoff=75.0,
        )
    return walls


def lamp_positions(task: TaskSpec) -> list[tuple[float, float]]:
    """Ceiling lamps: every third cell along the middle of each free row of three or more cells,
    one per side corridor; the same rule works for any cell map."""
    free = set(task.free_cells())
    (ox, oy), (cx, cy) = task.origin[:2], task.cell_size[:2]
    nx, ny = task.grid_shape[:2]
    full_rows = [iy for iy in range(ny) if all((ix, iy) in free for ix in range(nx))]
    out: list[tuple[float, float]] = []
    if full_rows:
        y = oy + (min(full_rows) + max(full_rows) + 1) / 2 * cy
        out += [(ox + (ix + 0.5) * cx, y) for ix in range(1, nx, 3)]
    for iy in (0, ny - 1):
        row = [ix for ix in range(nx) if (ix, iy) in free]
        for ix in row:
            if ix + 1 in row and ix - 1 not in row:
                out.append((ox + (ix + 1) * cx, oy + (iy + 0.5) * cy))
    return out
