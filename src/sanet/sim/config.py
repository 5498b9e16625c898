"""What a generation makes: :class:`GeneratorConfig` and the worlds it names."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from sanet.settings import from_dict
from sanet.sim.scenarios import get_scenario
from sanet.sim.sensor import SensorConfig
from sanet.sim.world import World


def _patrol_world(options: dict[str, Any]) -> World:
    from sanet.sim.patrol import PatrolConfig, PatrolWorld

    return PatrolWorld(from_dict(PatrolConfig, options))


def _manipulation_world(options: dict[str, Any]) -> World:
    from sanet.sim.manipulation import ManipulationConfig, ManipulationWorld

    return ManipulationWorld(from_dict(ManipulationConfig, options))


# world name -> factory(options) ; the one table of worlds
WORLDS: dict[str, Callable[[dict[str, Any]], World]] = {
    "patrol": _patrol_world,
    "manipulation": _manipulation_world,
}


def make_world(name: str, options: dict[str, Any] | None = None) -> World:
    """The world called ``name`` with config overrides ``options``."""
    try:
        factory = WORLDS[name]
    except KeyError:
        raise ValueError(f"unknown world {name!r}; known worlds: {', '.join(WORLDS)}") from None
    return factory(dict(options or {}))


@dataclass
class GeneratorConfig:
    """What to generate. Everything here is recorded in meta.json and fixes the bytes."""

    world: str = "patrol"
    episodes: int = 8
    frames: int = 300
    fps: float = 10.0
    seed: int = 0
    scenario: str = "typical"
    sensor: SensorConfig = field(default_factory=SensorConfig)
    world_config: dict[str, Any] = field(default_factory=dict)  # overrides; stored resolved

    def __post_init__(self) -> None:
        if isinstance(self.sensor, dict):
            self.sensor = from_dict(SensorConfig, self.sensor)
        for name, lo, hi in (("episodes", 1, 99_999), ("frames", 2, 999_999)):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or not lo <= v <= hi:
                raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {v!r}")
        if (
            not isinstance(self.seed, (int, np.integer))
            or isinstance(self.seed, bool)
            or self.seed < 0
        ):
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if not 0.5 <= float(self.fps) <= 120.0:
            raise ValueError(f"fps must be in [0.5, 120], got {self.fps}")
        get_scenario(self.scenario)
        world = make_world(self.world, self.world_config)  # validates the overrides
        self.world_config = asdict(world.config)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @property
    def task(self):  # -> TaskSpec
        return make_world(self.world, self.world_config).task
