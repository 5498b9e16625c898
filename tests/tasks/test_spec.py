import pytest

from sanet.tasks import PATROL, TaskSpec, get_task


def test_patrol_heads_and_map():
    assert PATROL.head_sizes() == {"X": 18, "Y": 6, "theta": 4, "action": 4, "dX": 35, "dY": 11}
    free = PATROL.free_cells()
    assert len(free) == 66 and (0, 2) in free and (0, 0) not in free and (4, 5) in free


def test_round_trip_dict():
    assert TaskSpec.from_dict(PATROL.to_dict()) == PATROL


def test_invalid_specs_raise():
    d = PATROL.to_dict()
    with pytest.raises(ValueError, match="cell_size"):
        TaskSpec.from_dict({**d, "cell_size": (0.5,)})
    with pytest.raises(ValueError, match="stop_action"):
        TaskSpec.from_dict({**d, "stop_action": "halt"})
    with pytest.raises(ValueError, match="cartesian tasks need actions"):
        TaskSpec(
            name="c",
            grid_shape=(2, 2, 2),
            cell_size=(1, 1, 1),
            origin=(0, 0, 0),
            orientations=("a",),
            actions=("+x", "-x"),
            motion="cartesian",
        )
    with pytest.raises(ValueError, match="unknown task"):
        get_task("nope")
