"""World files: a simulated world's config in a TOML file, and the named ones built in.

A world file names a world (a key of :data:`sanet.sim.generator.WORLDS`) and holds
overrides of its config, the same values ``sanet generate --set KEY=VALUE`` would give::

    world = "patrol"
    description = "what it is for"      # optional
    [config]                            # the world config's fields
    camera_height = [0.7, 0.8]
    appearance_seed = 0
    [[config.vantage_points]]           # patrol: observer placements of your own
    name = "door"
    cell = [3, 0]
    position = [1.75, 0.3]
    yaw_deg = 60

``sanet generate WORLD --world FILE`` applies a file, ``--preset NAME`` a built-in one
(``worlds/NAME.toml`` beside this module, :data:`PRESETS`); any ``--set`` goes on top.
The data set's ``meta.json`` records the resolved world config, not the file's name, so a
world file is a shorthand, never a hidden input: the same values give the same bytes
however they were spelt.

This module imports nothing from MuJoCo, so configs and reports can read it cheaply;
``tests/sim/test_presets.py`` checks every built-in file against its world's config.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sanet.settings import read_toml

HERE = Path(__file__).resolve().parent / "worlds"
KEYS = ("world", "description", "config")
FILE_KEYS = ("task", "robot")  # config fields that may name a file (relative: to the world file)


@dataclass(frozen=True)
class WorldPreset:
    """A world (a key of :data:`sanet.sim.generator.WORLDS`) and overrides of its config."""

    world: str
    overrides: dict[str, Any] = field(default_factory=dict)
    description: str = ""

    def __post_init__(self) -> None:
        if not self.world or not isinstance(self.overrides, dict):
            raise ValueError("a preset needs a world name and a dict of config overrides")


def world_file(path: str | os.PathLike) -> WorldPreset:
    """The world file at ``path``; a bad file is one ValueError naming it and the key."""
    path = Path(path)
    values = read_toml(path, "world file")
    unknown = sorted(set(values) - set(KEYS))
    if unknown:
        raise ValueError(
            f"{path}: unknown key {unknown[0]!r} (a world file holds {', '.join(KEYS)}; the "
            "world config's fields go in its [config] table)"
        )
    world, config = values.get("world"), values.get("config", {})
    if not isinstance(world, str) or not world:
        raise ValueError(f'{path}: world: expected the name of a world, e.g. "patrol"')
    if not isinstance(config, dict):
        raise ValueError(f"{path}: config: expected a table of the world config's fields")
    for key in FILE_KEYS:  # files named in a world file are found beside it
        if key in config:
            config[key] = _beside(path, config[key])
    return WorldPreset(world, config, str(values.get("description", "")))


def _beside(path: Path, value: Any) -> Any:
    if isinstance(value, list):
        return [_beside(path, v) for v in value]
    if isinstance(value, str) and value.endswith(".toml"):
        return str((path.resolve().parent / value).resolve())
    return value


# name -> preset: the world files built in, the one table of named worlds
PRESETS: dict[str, WorldPreset] = {p.stem: world_file(p) for p in sorted(HERE.glob("*.toml"))}


def world_overrides(preset: WorldPreset, world: str, what: str) -> dict[str, Any]:
    """A copy of ``preset``'s overrides, checked to be for ``world`` (``what`` names it)."""
    if preset.world != world:
        raise ValueError(f"{what} is a {preset.world} world, not {world}")
    return copy.deepcopy(preset.overrides)


def preset_overrides(name: str, world: str) -> dict[str, Any]:
    """A copy of preset ``name``'s overrides, checked to be for ``world``."""
    try:
        preset = PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; known presets: {', '.join(PRESETS)}") from None
    return world_overrides(preset, world, f"preset {name!r}")
