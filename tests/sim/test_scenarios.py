"""Scenario presets and their validation."""

import pytest

from sanet.sim.scenarios import SCENARIOS, ScenarioConfig, get_scenario


def test_presets():
    assert list(SCENARIOS) == ["typical", "boxes", "human", "dim", "occlusion"]
    assert get_scenario("typical") == ScenarioConfig()
    assert get_scenario("boxes").distractor_boxes[0] >= 1
    assert get_scenario("human").human
    assert get_scenario("dim").light_scale < 0.5
    assert get_scenario("occlusion").occlusion == pytest.approx(0.5)


def test_unknown_scenario_lists_the_known_ones():
    with pytest.raises(
        ValueError, match="unknown scenario 'fog'.*typical, boxes, human, dim, occlusion"
    ):
        get_scenario("fog")


@pytest.mark.parametrize(
    "kwargs", [{"distractor_boxes": (4, 2)}, {"light_scale": 0.0}, {"occlusion": 1.0}]
)
def test_bad_scenario_values(kwargs):
    with pytest.raises(ValueError):
        ScenarioConfig(**kwargs)
