"""MCE IRL: exact gradient, recovery of a known reward's policy, noise, online updates."""

import numpy as np
import pytest

from sanet.lfo.features import patrol_features
from sanet.lfo.irl import (
    IRLConfig,
    OnlineIRL,
    _Objective,
    fit_irl,
    pair_counts,
    policy_agreement,
    soft_policy,
    soft_values,
)
from sanet.lfo.mdp import MDPConfig, PatrolMDP, route_policy
from sanet.sim.patrol_motion import loop_route, shuttle_route
from sanet.tasks import PATROL


@pytest.fixture(scope="module")
def mdp():
    return PatrolMDP(PATROL)


@pytest.fixture(scope="module")
def lanes(mdp):
    return patrol_features(mdp, "lanes")


def patrol_reward(f, lanes_on: dict[str, float], keep_x: tuple[int, int]) -> np.ndarray:
    """A known patrol reward on the lane features: drive these lanes, turn left, never stop
    or bump, and stay between the columns ``keep_x``."""
    theta = np.zeros(f.dim)
    for name, v in {
        **lanes_on,
        "turn_left": -0.5,
        "turn_right": -2.0,
        "stop": -3.0,
        "bump": -5.0,
    }.items():
        theta[f.names.index(name)] += v
    for i, n in enumerate(f.names):
        if n.startswith("col") and not keep_x[0] <= int(n[3:].split("_")[0]) <= keep_x[1]:
            theta[i] -= 4.0
    return theta


def sample(mdp, policy, starts, steps, rng):
    """Trajectories of the stochastic ``policy`` from ``starts`` (in the MDP's dynamics)."""
    S, A = [], []
    for s in starts:
        for _ in range(steps):
            a = rng.choice(mdp.num_actions, p=policy[s])
            S.append(s)
            A.append(a)
            s = mdp.sample_next(np.array([s]), np.array([a]), rng)[0]
    return np.array(S), np.array(A)


def test_gradient_matches_finite_differences(lanes):
    for slip in (0.0, 0.2):
        mdp = PatrolMDP(PATROL, MDPConfig(slip=slip))
        rng = np.random.default_rng(0)
        counts = rng.poisson(0.3, (mdp.num_states, mdp.num_actions)).astype(float)
        obj = _Objective(mdp, lanes, counts, IRLConfig(vi_tol=1e-12))
        theta = rng.normal(0, 0.5, lanes.dim)
        _, grad = obj(theta)
        for i in rng.choice(lanes.dim, 8, replace=False):
            e = np.zeros(lanes.dim)
            e[i] = 1e-5
            obj.v = None
            hi, _ = obj(theta + e)
            obj.v = None
            lo, _ = obj(theta - e)
            assert abs((hi - lo) / 2e-5 - grad[i]) < 1e-4 * max(1.0, abs(grad[i]))


def test_soft_values_satisfy_the_soft_bellman_equation(mdp, lanes):
    reward = lanes.reward(np.random.default_rng(1).normal(size=lanes.dim))
    q, v, pi = soft_values(mdp, reward, 0.9, tol=1e-12)
    assert np.allclose(q, reward + 0.9 * mdp.expected_next(v), atol=1e-8)
    assert np.allclose(v, np.log(np.exp(q).sum(1)), atol=1e-8)
    assert np.allclose(pi.sum(1), 1.0)


CASES = [
    (
        "loop",
        {"row1_E": 3, "col15_N": 3, "row3_W": 3, "col2_S": 3},
        (2, 15),
        loop_route("r", 2, 15, 1, 3, left=True),
    ),
    (
        "west loop",
        {"row1_E": 3, "col9_N": 3, "row3_W": 3, "col1_S": 3},
        (1, 9),
        loop_route("r", 1, 9, 1, 3, left=True),
    ),
    (
        "shuttle",
        {"row2_E": 3, "row2_W": 3, "col13_N": 1, "col4_S": 1},
        (4, 13),
        shuttle_route("r", 4, 13, 2, left=True),
    ),
]


@pytest.mark.parametrize("name,lanes_on,keep,route", CASES, ids=[c[0] for c in CASES])
def test_irl_recovers_the_experts_action_in_visited_states(mdp, lanes, name, lanes_on, keep, route):
    """10 trajectories of 5 pairs (the paper's observation), sampled from the soft-optimal
    policy of a known patrol reward, starting where the patroller drives."""
    expert = soft_policy(mdp, lanes, patrol_reward(lanes, lanes_on, keep), 0.9)
    on_route = list(route_policy(mdp, list(route.cells), route.turn_sign))
    rng = np.random.default_rng(0)
    S, A = sample(mdp, expert, rng.choice(on_route, 10), 5, rng)
    learnt = fit_irl(mdp, lanes, pair_counts(mdp, S, A))
    visited = np.unique(S)
    agree = np.mean(learnt.policy[visited].argmax(1) == expert[visited].argmax(1))
    assert agree >= 0.95, (name, agree)
    assert learnt.num_pairs == 50 and np.isfinite(learnt.log_likelihood)


def test_irl_learns_the_patrol_controller_despite_recognition_errors(mdp, lanes):
    """The route's own policy as the expert; 10% of the pairs get a random wrong action and
    the west third of the route is never seen (occluded)."""
    route = loop_route("r", 2, 15, 1, 3, left=True)
    truth = route_policy(mdp, list(route.cells), route.turn_sign)
    seen = [s for s in truth if mdp.cell_of_state(s)[0] >= 6]
    rng = np.random.default_rng(3)
    S = np.repeat(seen, 3)
    A = np.array([truth[s] for s in S])
    wrong = rng.random(len(A)) < 0.1
    A[wrong] = (A[wrong] + rng.integers(1, 4, wrong.sum())) % 4
    learnt = fit_irl(mdp, lanes, pair_counts(mdp, S, A))
    assert policy_agreement(learnt.policy, {s: truth[s] for s in seen}) >= 0.95
    assert policy_agreement(learnt.policy, truth) >= 0.85  # incl. the unseen states


def test_pairs_with_missing_states_or_actions_are_skipped(mdp):
    n = pair_counts(mdp, np.array([0, -1, 5, 3]), np.array([1, 2, -1, 0]))
    assert n.sum() == 2 and n[0, 1] == 1 and n[3, 0] == 1
    with pytest.raises(ValueError, match="differ in length"):
        pair_counts(mdp, np.array([0, 1]), np.array([0]))
    empty = fit_irl(mdp, patrol_features(mdp), np.zeros((mdp.num_states, 4)))
    assert empty.iterations == 0 and np.allclose(empty.theta, 0)


def test_online_updates_reach_the_batch_solution(mdp, lanes):
    expert = soft_policy(mdp, lanes, patrol_reward(lanes, *CASES[0][1:3]), 0.9)
    route = CASES[0][3]
    rng = np.random.default_rng(5)
    S, A = sample(
        mdp, expert, rng.choice(list(route_policy(mdp, list(route.cells), 1)), 10), 5, rng
    )
    online = OnlineIRL(mdp, lanes, IRLConfig(online_iter=40))
    before = online.policy.copy()
    for k in range(10):  # one update per trajectory, as the paper's learner
        online.update(S[5 * k : 5 * k + 5], A[5 * k : 5 * k + 5])
        if k == 0:
            assert not np.allclose(online.policy, before)  # it learns from the first one
    batch = fit_irl(mdp, lanes, pair_counts(mdp, S, A))
    visited = np.unique(S)
    assert online.updates == 10 and [h["pairs"] for h in online.history] == list(range(5, 55, 5))
    assert np.mean(online.policy[visited].argmax(1) == batch.policy[visited].argmax(1)) >= 0.95
    assert np.mean(online.policy[visited].argmax(1) == expert[visited].argmax(1)) >= 0.95
    assert np.allclose(online.counts, pair_counts(mdp, S, A))  # it keeps counts, not trajectories


def test_irl_config_is_validated():
    with pytest.raises(ValueError, match="discount"):
        IRLConfig(discount=1.0)
    with pytest.raises(ValueError, match="l2"):
        IRLConfig(l2=-1)
