"""ModelConfig: validation, derived sizes and JSON round trip."""

from __future__ import annotations

import json

import pytest

from sanet.model import ModelConfig

from .helpers import TINY, tiny


def test_default_feature_shapes_follow_the_documented_arithmetic():
    # 240x320 -> pool 4/3: 79x106 -> pool 2/3: 26x35 -> pool 2/2: 13x17;
    # crop 100x150 -> s2: 50x75 -> s2: 25x38 -> pool 4/3: 8x12 -> s2: 4x6 -> s2: 2x3
    shapes = ModelConfig().feature_shapes()
    assert shapes == {
        "coordinate": (32, 13, 17),
        "crop_encoder": (32, 8, 12),
        "orientation": (32, 4, 6),
        "action": (32, 2, 3),
    }


def test_switches_change_derived_sizes():
    assert TINY.net_in_chans == 5  # RGB-D + depth-validity mask
    assert tiny(depth_mask=False).net_in_chans == 4
    assert tiny(use_depth=False).net_in_chans == 3
    assert tiny(in_chans=3, use_depth=False).net_in_chans == 3
    assert TINY.time_steps == 3
    assert tiny(use_temporal=False).time_steps == 1


@pytest.mark.parametrize(
    "changes",
    [
        {"frame_size": (0, 80)},
        {"frame_size": (60,)},
        {"crop_size": (50.0, 75)},
        {"filters": 0},
        {"fc_dim": True},
        {"seq_len": 0},
        {"dropout": 1.0},
        {"dropout": -0.1},
        {"in_chans": 5},
        {"in_chans": 3},  # use_depth=True needs a depth channel
        {"coord_kernel": (3, 8)},
        {"crop_kernel": 4},
        {"coord_pools": ((4, 3), (2, 3))},
        {"coord_pools": ((4, 3), (2, 0), (2, 2))},
        {"use_relative": 1},
    ],
)
def test_invalid_values_raise(changes):
    with pytest.raises(ValueError):
        tiny(**changes)


@pytest.mark.parametrize(
    ("changes", "layer"),
    [
        ({"frame_size": (3, 80)}, "coordinate pool 1"),
        ({"frame_size": (4, 80)}, "coordinate pool 2"),
        ({"frame_size": (10, 80)}, "coordinate pool 3"),
        ({"crop_size": (12, 75)}, "crop TD max-pool"),
        ({"crop_size": (50, 12)}, "crop TD max-pool"),
    ],
)
def test_too_small_inputs_name_the_layer(changes, layer):
    with pytest.raises(ValueError, match=layer):
        tiny(**changes)


def test_smallest_surviving_crop_maps_to_one_cell():
    # 16 -> 8 -> 4 -> pool 4/3: 1 -> 1 -> 1 -> 1
    assert tiny(crop_size=(16, 16)).feature_shapes()["action"] == (8, 1, 1)


def test_dict_round_trip_through_json():
    cfg = tiny(use_relative=False, use_depth=False, dropout=0.3)
    back = ModelConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert back == cfg
    assert isinstance(back.coord_pools[0], tuple)


def test_from_dict_rejects_unknown_keys():
    with pytest.raises(ValueError, match="unknown"):
        ModelConfig.from_dict({**TINY.to_dict(), "bogus": 1})
