"""Scenario knobs: the test conditions of the paper's robustness study, as named presets.

A scenario says *what* disturbs the scene; each world decides *how* (where boxes go,
which path the human walks). Presets:

* ``typical``: the default conditions;
* ``boxes``: distractor boxes of the marker's colour on the floor;
* ``human``: a human-like figure in a shirt of the marker's colour walks by;
* ``dim``: dimmed ambient and ceiling light;
* ``occlusion``: about half of every patroller covered by a box or a cloth that moves
  with it (the marker included, which defeats the centroid baseline).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ScenarioConfig:
    """Disturbances of one scenario (all off in ``typical``)."""

    name: str = "typical"
    distractor_boxes: tuple[int, int] = (0, 0)  # min, max number of marker-coloured boxes
    human: bool = False
    light_scale: float = 1.0  # multiplies ambient and lamp brightness
    occlusion: float = 0.0  # target fraction of each expert hidden by a cover (0: no cover)

    def __post_init__(self) -> None:
        lo, hi = self.distractor_boxes
        if not 0 <= lo <= hi <= 20:
            raise ValueError(
                f"distractor_boxes must be 0 <= min <= max <= 20, got {self.distractor_boxes}"
            )
        if not 0.05 <= self.light_scale <= 2.0:
            raise ValueError(f"light_scale must be in [0.05, 2], got {self.light_scale}")
        if not 0.0 <= self.occlusion <= 0.9:
            raise ValueError(f"occlusion must be in [0, 0.9], got {self.occlusion}")


SCENARIOS: dict[str, ScenarioConfig] = {
    "typical": ScenarioConfig("typical"),
    "boxes": ScenarioConfig("boxes", distractor_boxes=(3, 6)),
    "human": ScenarioConfig("human", human=True),
    "dim": ScenarioConfig("dim", light_scale=0.35),
    "occlusion": ScenarioConfig("occlusion", occlusion=0.5),
}


def get_scenario(name: str) -> ScenarioConfig:
    """The preset called ``name``; an unknown name is an error that lists the known ones."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(
            f"unknown scenario {name!r}; known scenarios: {', '.join(SCENARIOS)}"
        ) from None
