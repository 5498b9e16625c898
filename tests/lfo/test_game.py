"""The penetration game: sight lines, fields of view, the attacker's path, seen/unseen, plans."""

import math

import numpy as np
import pytest

from sanet.lfo.game import (
    Durations,
    GameConfig,
    attacker_path,
    interpolate_poses,
    line_of_sight,
    path_track,
    plan_success,
    predict_states,
    sees,
    true_safety,
    visibility_table,
)
from sanet.lfo.mdp import PatrolMDP
from sanet.tasks import PATROL

CFG = GameConfig(max_wait=20.0, rollouts=50)
N, E, S, W = range(4)


@pytest.fixture(scope="module")
def mdp():
    return PatrolMDP(PATROL)


@pytest.fixture(scope="module")
def track():
    return path_track(PATROL, attacker_path(PATROL, CFG.start, CFG.goal), CFG.speed, CFG.step)


def test_walls_block_the_line_of_sight():
    p = np.array([[0.25, 1.25], [2.25, 0.25], [0.25, 0.75]])
    q = np.array([[8.75, 1.25], [2.25, 2.75], [1.75, 2.75]])
    # along the corridor: clear; up through both side corridors: clear; diagonally past a wall: no
    assert line_of_sight(PATROL, p, q).tolist() == [True, True, False]


def test_field_of_view_range_angle_and_walls():
    pos = np.array([[3.0, 1.25]] * 5)
    yaw = np.array([0.0, 0.0, math.pi, 0.0, 0.0])
    tgt = np.array([[5.0, 1.25], [6.5, 1.25], [5.0, 1.25], [4.0, 2.25], [3.5, 1.4]])
    # ahead 2 m: seen; 3.5 m: out of range; behind; 45 degrees off; close ahead
    assert sees(PATROL, pos, yaw, tgt, CFG).tolist() == [True, False, False, False, True]
    blocked = sees(PATROL, np.array([[2.25, 0.25]]), np.array([0.0]), np.array([[3.2, 0.25]]), CFG)
    assert not blocked[0]  # the side corridor's wall is in between


def test_attacker_path_is_a_shortest_free_path(track):
    path = attacker_path(PATROL, (0, 2), (4, 5))
    assert path[0] == (0, 2) and path[-1] == (4, 5) and len(path) == 8
    assert all(
        abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 for a, b in zip(path, path[1:], strict=False)
    )
    assert set(path) <= set(PATROL.free_cells())
    steps = np.linalg.norm(np.diff(track, axis=0), axis=1)
    assert (
        np.allclose(steps[:-1], CFG.speed * CFG.step) and steps[-1] <= CFG.speed * CFG.step + 1e-9
    )
    assert np.allclose(track[-1], PATROL.cell_center((4, 5)))
    with pytest.raises(ValueError, match="not a free cell"):
        attacker_path(PATROL, (0, 0), (4, 5))


def standing(pose, steps):
    return np.tile(np.asarray(pose, float), (steps, 1, 1))


def test_seen_and_unseen(track):
    steps = (CFG.candidates - 1) * CFG.substeps + len(track)
    far = standing([[15.0, 0.75, 0.0]], steps)  # far east, facing away
    assert true_safety(PATROL, far, track, CFG).all()
    watch = standing([[4.25, 1.25, math.pi]], steps)  # at (8, 2) facing west down the path
    assert not true_safety(PATROL, watch, track, CFG).any()
    # a patroller that drives west along the attacker's row: safe only once it has turned off
    times = np.arange(steps) * CFG.step
    x = np.where(times < 10.0, 6.0 - 0.25 * times, 3.5)
    yaw = np.where(times < 10.0, math.pi, math.pi / 2)
    moving = np.stack([x, np.full(steps, 1.25), yaw], 1)[:, None, :]
    safe = true_safety(PATROL, moving, track, CFG)
    assert not safe[0] and safe[-1]


def test_planner_with_exact_predictions_agrees_with_the_truth(mdp, track):
    """Patrollers parked at cell centres, predicted exactly: plan == truth for every start."""
    vis = visibility_table(mdp, track, CFG)
    steps = (CFG.candidates - 1) * CFG.substeps + len(track)
    for cell, h in [((8, 2), W), ((2, 3), S), ((15, 1), E), ((4, 1), N)]:
        s = mdp.state(cell, h)
        pose = [[*mdp.position_of_state(s), float(mdp.yaw_of_state(s))]]
        p = plan_success(vis, [np.full((5, steps), s)], CFG)
        assert np.array_equal(p == 1.0, true_safety(PATROL, standing(pose, steps), track, CFG))


def test_predictions_follow_the_policy_in_time(mdp):
    """A patroller that always drives forward, 2 s per cell, from (2, 2) facing east."""
    policy = np.zeros((mdp.num_states, 4))
    policy[:, mdp.forward] = 1.0
    dur = Durations({mdp.forward: (2.0,)}, {a: 1.0 for a in range(4)})
    at = np.arange(0.0, 12.0, 0.5)
    start = mdp.state((2, 2), E)
    pred = predict_states(mdp, policy, dur, start, -1.0, at, 20, np.random.default_rng(0))
    x = mdp.cell_of_state(pred)[..., 0]
    # last seen 1 s before t = 0, part-way through a move: by t = 7 s it has crossed 4 or 5
    # cell boundaries (the first move's remaining share is unknown), so it is at x = 6 or 7
    assert pred.shape == (20, len(at)) and np.all(np.diff(x, axis=1) >= 0)
    assert set(x[:, at.tolist().index(7.0)]) == {6, 7}
    unseen = predict_states(mdp, policy, dur, -1, math.nan, at, 20, np.random.default_rng(0))
    assert len(np.unique(unseen[:, 0])) > 5  # never seen: anywhere


def test_interpolation_and_config_checks():
    times = np.array([0.0, 1.0])
    poses = np.array([[[0.0, 0.0, math.pi - 0.1]], [[1.0, 2.0, -math.pi + 0.1]]])
    mid = interpolate_poses(times, poses, np.array([0.5]))
    assert np.allclose(mid[0, 0, :2], (0.5, 1.0)) and math.isclose(abs(mid[0, 0, 2]), math.pi)
    with pytest.raises(ValueError, match="known for"):
        interpolate_poses(times, poses, np.array([2.0]))
    with pytest.raises(ValueError, match="start and goal"):
        GameConfig(start=(4, 5), goal=(4, 5))
    assert GameConfig(max_wait=60.0).candidates == 181
