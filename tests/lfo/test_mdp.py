"""The patrol MDP: states, walls, transitions, slip, features, and the true route policy."""

import math

import numpy as np
import pytest

from sanet.lfo.features import patrol_features
from sanet.lfo.mdp import MDPConfig, PatrolMDP, route_policy
from sanet.sim.patrol_motion import MotionConfig, loop_route, plan_route, shuttle_route
from sanet.tasks import MANIPULATION, PATROL

N, E, S, W = range(4)  # PATROL's orientation classes


@pytest.fixture(scope="module")
def mdp():
    return PatrolMDP(PATROL)


def test_states_are_free_cells_times_headings(mdp):
    assert mdp.num_states == 66 * 4 and mdp.num_actions == 4
    assert mdp.state((0, 2), E) >= 0
    with pytest.raises(ValueError, match="not a state"):
        mdp.state((0, 0), E)  # a wall cell of the hallway
    got = mdp.states_of(
        np.array([[0, 2], [0, 0], [-1, 2], [18, 2], [3, 3]]), np.array([E, E, E, E, 7])
    )
    assert got[0] == mdp.state((0, 2), E) and list(got[1:]) == [-1, -1, -1, -1]
    s = mdp.state((5, 4), S)
    assert tuple(mdp.cell_of_state(s)) == (5, 4) and mdp.heading_of_state(s) == S
    assert np.allclose(mdp.position_of_state(s), (2.75, 2.25))
    assert math.isclose(float(mdp.yaw_of_state(s)), -math.pi / 2)


def test_walls_block_forward_and_moves_follow_headings(mdp):
    fwd = mdp.forward
    assert mdp.successor[mdp.state((3, 2), E), fwd] == mdp.state((4, 2), E)
    assert mdp.successor[mdp.state((4, 4), N), fwd] == mdp.state((4, 5), N)  # side corridor
    for cell, h in [((0, 2), W), ((4, 5), N), ((3, 3), N), ((3, 1), S), ((17, 1), E)]:
        s = mdp.state(cell, h)
        assert mdp.blocked[s] and mdp.successor[s, fwd] == s, (cell, h)
    s = mdp.state((7, 2), N)
    assert mdp.successor[s, mdp.turn_left] == mdp.state((7, 2), W)
    assert mdp.successor[s, mdp.turn_right] == mdp.state((7, 2), E)
    assert mdp.successor[s, mdp.stop] == s
    assert not mdp.blocked[s]


def test_transition_matrix_and_slip():
    exact = PatrolMDP(PATROL).transition_matrix()
    assert np.allclose(exact.sum(2), 1.0) and set(np.unique(exact)) == {0.0, 1.0}
    noisy = PatrolMDP(PATROL, MDPConfig(slip=0.3))
    P = noisy.transition_matrix()
    assert np.allclose(P.sum(2), 1.0)
    s = noisy.state((7, 2), E)
    assert math.isclose(P[s, noisy.forward, noisy.state((8, 2), E)], 0.7)
    assert math.isclose(P[s, noisy.forward, s], 0.1)  # slipped into a stop
    v = np.random.default_rng(0).normal(size=noisy.num_states)
    assert np.allclose(noisy.expected_next(v), P @ v)
    rng = np.random.default_rng(1)
    nxt = noisy.sample_next(np.full(20000, s), np.full(20000, noisy.forward), rng)
    assert abs(np.mean(nxt == noisy.state((8, 2), E)) - 0.7) < 0.02
    with pytest.raises(ValueError, match="slip"):
        MDPConfig(slip=1.0)
    with pytest.raises(ValueError, match="planar"):
        PatrolMDP(MANIPULATION)


def test_features_lanes_and_cells(mdp):
    lanes = patrol_features(mdp, "lanes")
    cells = patrol_features(mdp, "cells")
    assert lanes.phi.shape == (mdp.num_states, 4, lanes.dim) and lanes.dim < 110
    assert cells.dim == int((~mdp.blocked).sum()) + 4  # one per (cell, heading) that can drive
    s = mdp.state((3, 1), E)
    on = {lanes.names[i] for i in np.flatnonzero(lanes.phi[s, mdp.forward])}
    assert on == {"row1_E", "col3_E"}
    blocked = mdp.state((3, 1), S)
    assert {lanes.names[i] for i in np.flatnonzero(lanes.phi[blocked, mdp.forward])} == {"bump"}
    assert lanes.phi[s, mdp.turn_left, lanes.names.index("turn_left")] == 1.0
    theta = np.zeros(lanes.dim)
    theta[lanes.names.index("row1_E")] = 2.0
    assert lanes.reward(theta)[s, mdp.forward] == 2.0
    with pytest.raises(ValueError, match="unknown feature set"):
        patrol_features(mdp, "pixels")


@pytest.mark.parametrize(
    "route",
    [
        loop_route("loop", 2, 15, 1, 3, left=True),
        loop_route("loop", 1, 9, 1, 3, left=False),
        shuttle_route("shuttle", 4, 12, 2, left=True),
        shuttle_route("shuttle", 3, 14, 2, left=False),
    ],
)
def test_route_policy_is_the_patrol_worlds_controller(mdp, route):
    """Every primitive the patrol world executes (stops aside) is the route policy's action."""
    policy = route_policy(mdp, list(route.cells), route.turn_sign)
    segs = plan_route(
        PATROL,
        route,
        np.random.default_rng(0),
        MotionConfig(forward_speed=(0.2, 0.3), turn_time=(1.0, 2.0)),
        duration=400.0,
    )
    checked = 0
    for seg in segs:
        if seg.action == "stop":
            continue
        x, y, yaw = seg.start
        cell = (int(x // 0.5), int(y // 0.5))
        heading = int(
            np.argmin(np.abs(np.angle(np.exp(1j * (np.array(PATROL.orientation_yaws) - yaw)))))
        )
        s = mdp.state(cell, heading)
        assert policy[s] == PATROL.actions.index(seg.action), (cell, heading, seg.action)
        nxt = mdp.successor[s, policy[s]]
        ex, ey, eyaw = seg.end
        assert tuple(mdp.cell_of_state(nxt)) == (int(ex // 0.5), int(ey // 0.5))
        checked += 1
    assert checked > 2 * len(route.cells)  # the route was driven round at least twice
    assert len(policy) >= len(route.cells)
