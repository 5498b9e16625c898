"""From per-frame labels to the MDP's primitives: clean, with missing frames, with errors."""

import numpy as np
import pytest

from sanet.labeling import label_track
from sanet.lfo.mdp import PatrolMDP
from sanet.lfo.primitives import ObserveConfig, mode_filter, observe
from sanet.sim.patrol_motion import MotionConfig, loop_route, plan_route, sample_segments
from sanet.tasks import PATROL

FPS = 3.0


@pytest.fixture(scope="module")
def mdp():
    return PatrolMDP(PATROL)


@pytest.fixture(scope="module")
def patrol():
    """A patroller of the patrol world on a loop, labelled at 3 Hz, and its true primitives."""
    route = loop_route("r", 2, 15, 1, 3, left=True)
    motion = MotionConfig(forward_speed=(0.2, 0.3), turn_time=(1.0, 2.0))
    segs = plan_route(PATROL, route, np.random.default_rng(4), motion, duration=130.0)
    times = np.arange(0.0, 120.0, 1 / FPS)
    xyyaw = sample_segments(segs, times, motion.accel_time)
    poses = np.column_stack([xyyaw[:, :2], np.zeros(len(times)), xyyaw[:, 2]])
    lab = label_track(PATROL, times, poses, (0, 2))
    return times, lab, [s for s in segs if s.t1 > times[0] and s.t0 < times[-1]]


def run(mdp, times, lab, cfg=None, **changes):
    cells = np.stack([lab["X"], lab["Y"]], 1).copy()
    theta, action = lab["theta"].copy(), lab["action"].copy()
    for key, (idx, value) in changes.items():
        {"X": cells[:, 0], "Y": cells[:, 1], "theta": theta, "action": action}[key][idx] = value
    return observe(mdp, times, cells, theta, action, cfg)


def true_pairs(mdp, segs, moving_only=True):
    out = []
    for s in segs:
        if moving_only and s.action == "stop":
            continue
        x, y, yaw = s.start
        h = int(np.argmin(np.abs(np.angle(np.exp(1j * (np.array(PATROL.orientation_yaws) - yaw))))))
        out.append((mdp.state((int(x // 0.5), int(y // 0.5)), h), PATROL.actions.index(s.action)))
    return out


def moving(obs, mdp):
    return [(int(s), int(a)) for s, a in zip(obs.states, obs.actions, strict=True) if a != mdp.stop]


def is_run_of(sub, full):
    return any(full[i : i + len(sub)] == sub for i in range(len(full) - len(sub) + 1))


def test_clean_labels_give_the_patrol_worlds_primitives(mdp, patrol):
    times, lab, segs = patrol
    obs = run(mdp, times, lab)
    truth = true_pairs(mdp, segs)
    got = moving(obs, mdp)
    assert is_run_of(got, truth) and len(got) >= len(truth) - 2  # partial ends
    stops = [s for s in segs if s.action == "stop"]
    assert 0 < int(np.sum(obs.actions == mdp.stop)) <= len(stops)
    assert len(obs.trajectories) == 10 and all(len(s) == 5 for s, _ in obs.trajectories)
    assert (
        obs.last_state
        == mdp.states_of(np.array([[lab["X"][-1], lab["Y"][-1]]]), lab["theta"][-1:])[0]
    )
    assert obs.last_time == pytest.approx(times[-1])
    # measured seconds per cell and per turn match the plan's
    fwd = np.median([s.t1 - s.t0 for s in segs if s.action == "forward"])
    turn = np.median([s.t1 - s.t0 for s in segs if s.action.startswith("turn")])
    assert np.median(obs.durations[mdp.forward]) == pytest.approx(fwd, rel=0.15)
    assert np.median(obs.durations[mdp.turn_left]) == pytest.approx(turn, rel=0.35)


def test_missing_frames_cut_stretches_and_short_gaps_are_bridged(mdp, patrol):
    times, lab, segs = patrol
    clean = run(mdp, times, lab)
    gap = np.arange(150, 190)  # the patroller out of view for 13 s
    obs = run(mdp, times, lab, X=(gap, -1))
    assert obs.info["stretches"] == 2 and obs.frames_seen == len(times) - len(gap)
    t_gap = (times[gap[0]], times[gap[-1]])
    assert not np.any((obs.times > t_gap[0]) & (obs.times < t_gap[1]))
    for s, _ in obs.trajectories:  # no trajectory spans the gap
        k = {int(obs.stretch[np.flatnonzero(obs.states == x)[0]]) for x in s}
        assert len(k) <= 2
    truth = true_pairs(mdp, segs)
    for k in range(2):
        sel = obs.stretch == k
        got = [
            (int(s), int(a))
            for s, a in zip(obs.states[sel], obs.actions[sel], strict=True)
            if a != mdp.stop
        ]
        assert is_run_of(got, truth)
    short = run(mdp, times, lab, theta=(np.array([100, 101]), -1))  # two missed detections
    assert short.info["stretches"] == 1 and moving(short, mdp) == moving(clean, mdp)
    none = run(mdp, times, lab, action=(np.arange(len(times)), -1))
    assert len(none.states) == 0 and none.last_state == -1 and np.isnan(none.last_time)
    assert none.trajectories == []


def test_single_frame_recognition_errors_are_filtered(mdp, patrol):
    times, lab, _ = patrol
    clean = run(mdp, times, lab)
    flips = np.arange(5, len(times) - 5, 9)
    noisy = run(mdp, times, lab, theta=(flips, (lab["theta"][flips] + 1) % 4), X=(flips + 4, 17))
    assert moving(noisy, mdp) == moving(clean, mdp)
    raw = run(
        mdp, times, lab, ObserveConfig(smooth=1), theta=(flips, (lab["theta"][flips] + 1) % 4)
    )
    assert len(moving(raw, mdp)) > len(moving(clean, mdp))  # unfiltered, every flip adds pairs
    wall = run(mdp, times, lab, Y=(np.array([60]), 5))  # a wall cell: the frame is missing
    assert wall.frames_seen == len(times) - 1


def test_mode_filter_and_config_validation():
    assert mode_filter(np.array([1, 1, 2, 1, 1, 3, 3, 3]), 3).tolist() == [1, 1, 1, 1, 1, 3, 3, 3]
    assert mode_filter(np.array([5, 5, 17, 5, 6, 6, 17, 6]), 3).tolist() == [5, 5, 5, 5, 6, 6, 6, 6]
    assert mode_filter(np.array([1, 2]), 3).tolist() == [1, 2]
    with pytest.raises(ValueError, match="odd"):
        ObserveConfig(smooth=2)
    with pytest.raises(ValueError, match="one entry per frame"):
        observe(PatrolMDP(PATROL), np.arange(3), np.zeros((2, 2)), np.zeros(3), np.zeros(3))
