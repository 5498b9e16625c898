"""Named world configs: the simulated worlds the main job and the reproduction record.

A preset is a world and overrides of its config, the same values ``sanet generate
--set KEY=VALUE`` would give; ``sanet generate WORLD --preset NAME`` applies them first
and any ``--set`` on top. The data set's ``meta.json`` records the resolved world config
(as it does for ``--set``), not the preset's name, so a preset is a shorthand, never a
hidden input: the same values give the same bytes however they were spelt.

This module imports nothing from MuJoCo, so configs and reports can read it cheaply;
``tests/sim/test_presets.py`` checks every preset against its world's config.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class WorldPreset:
    """A world (a key of :data:`sanet.sim.generator.WORLDS`) and overrides of its config."""

    world: str
    overrides: dict[str, Any] = field(default_factory=dict)
    description: str = ""

    def __post_init__(self) -> None:
        if not self.world or not isinstance(self.overrides, dict):
            raise ValueError("a preset needs a world name and a dict of config overrides")


# name -> preset; the one table of named worlds
PRESETS: dict[str, WorldPreset] = {
    "lab_hallway": WorldPreset(
        world="patrol",
        overrides={
            "vantages": ["west_end", "east_end", "west_corner", "east_corner"],
            "appearance_seed": 0,
            "camera_height": [0.7, 0.8],
            "yaw_jitter_deg": 2.0,
            "tilt_jitter_deg": 1.0,
            "camera_jitter": 0.02,
            "vantage_order": "cycle",
        },
        description=(
            "one hallway (appearance seed 0) watched from four vantage points dealt out in "
            "turn, with little camera jitter: an observer parked at marked spots, as in a lab "
            "that records in one building (the main job and the reproduction)"
        ),
    ),
}


def preset_overrides(name: str, world: str) -> dict[str, Any]:
    """A copy of preset ``name``'s overrides, checked to be for ``world``."""
    try:
        preset = PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; known presets: {', '.join(PRESETS)}") from None
    if preset.world != world:
        raise ValueError(f"preset {name!r} is a {preset.world} world, not {world}")
    return copy.deepcopy(preset.overrides)
