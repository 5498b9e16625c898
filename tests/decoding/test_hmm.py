"""The HMM decoder: counted transitions, Viterbi, forward-backward, fixed-lag online decoding."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from sanet.decoding import (
    DecoderConfig,
    HMMDecoder,
    OnlineDecoder,
    TransitionModel,
    decode_samples,
    label_sequences,
)
from sanet.decoding.hmm import place_turn_flips, turn_direction_runs, turn_runs, turn_steps
from sanet.tasks import MANIPULATION, PATROL

E = PATROL.orientations.index("E")
FWD, STOP, LEFT = (PATROL.actions.index(a) for a in ("forward", "stop", "turn_left"))


def patrol_track(n: int = 40, seed: int = 0) -> dict[str, np.ndarray]:
    """An expert driving east along y = 2, one cell every 4 frames, with stops and a turn."""
    rng = np.random.default_rng(seed)
    x, theta, rows = 2, E, []
    for t in range(n):
        if t in (18, 19):  # a left turn on the spot: E -> N half-way
            action, theta = LEFT, (PATROL.orientations.index("N") if t == 19 else theta)
        elif t in (20, 21, 22):
            action = STOP
        else:
            action = FWD if theta == E else STOP
            if action == FWD and t % 4 == 0 and t > 0:
                x += 1
        rows.append((x, 2, theta, action))
    a = np.array(rows)
    del rng
    return {"frame": np.arange(n), "X": a[:, 0], "Y": a[:, 1], "theta": a[:, 2], "action": a[:, 3]}


def noisy_probs(track: dict[str, np.ndarray], flip: float, seed: int) -> dict[str, np.ndarray]:
    """Per-head probabilities that put most mass on the truth, but on a wrong class for a
    ``flip`` share of frames (a per-frame classifier's independent mistakes)."""
    rng = np.random.default_rng(seed)
    sizes = PATROL.head_sizes()
    out = {}
    for h in ("X", "Y", "theta", "action"):
        n = len(track[h])
        p = np.full((n, sizes[h]), 0.02 / sizes[h])
        wrong = rng.random(n) < flip
        cls = np.where(wrong, rng.integers(0, sizes[h], n), track[h])
        p[np.arange(n), cls] += 0.6
        p[np.arange(n), track[h]] += 0.3
        out[h] = p / p.sum(1, keepdims=True)
    return out


def fitted(seeds=range(6), config: DecoderConfig | None = None) -> TransitionModel:
    seqs = [patrol_track(seed=s) for s in seeds]
    return TransitionModel.fit(PATROL, seqs, fps=3.0, config=config)


def test_counted_transitions_encode_the_task_structure():
    m = fitted()
    assert m.transitions_counted == 6 * 39
    moves = [tuple(d) for d in m.moves]
    east = moves.index((1, 0))
    # going forward while facing east moves the cell east (or keeps it) far more than west
    assert m.log_move[E, FWD, east] > m.log_move[E, FWD, moves.index((-1, 0))] + 2
    # stopping never changes the heading in the data: staying is the most likely outcome
    north = PATROL.orientations.index("N")
    assert np.argmax(m.log_heading[north, STOP]) == north
    probs = np.exp(m.log_action)
    assert np.allclose(probs.sum(-1), 1.0)


def test_action_transitions_are_counted_per_dwell_and_a_pooled_table_still_decodes():
    m = fitted()
    na = len(PATROL.actions)
    assert m.log_action.shape == (m.min_dwell, 1, na, na)
    p = np.exp(m.log_action)[:, 0]  # (dwell, a, a')
    assert np.allclose(p.sum(-1), 1.0)
    # the fixture's left turn goes on while the heading is old and stops the frame after
    # its heading changed (dwell 0): the pooled table cannot tell these apart
    assert p[-1, LEFT, LEFT] > p[-1, LEFT, STOP] + 0.2
    assert p[0, LEFT, STOP] > p[0, LEFT, LEFT] + 0.2
    pooled = fitted(config=DecoderConfig(dwell_actions=False))
    assert pooled.log_action.shape == (na, na)  # what decoder files written before hold
    back = TransitionModel.from_dict(json.loads(json.dumps(m.to_dict())))
    assert np.allclose(back.log_action, m.log_action)
    track = patrol_track(seed=9)
    probs = noisy_probs(track, flip=0.3, seed=1)
    for model in (m, pooled):
        path = HMMDecoder(model).viterbi(probs, track["frame"])
        assert np.mean(path["action"] == track["action"]) > 0.8
        marg = HMMDecoder(model).marginals(probs, track["frame"])
        assert np.allclose(marg["action"].sum(1), 1.0)


def test_viterbi_beats_per_frame_argmax_on_noisy_evidence():
    m = fitted()
    dec = HMMDecoder(m)
    track = patrol_track(seed=9)
    probs = noisy_probs(track, flip=0.3, seed=1)
    raw = {h: p.argmax(1) for h, p in probs.items()}
    path = dec.viterbi(probs, track["frame"])
    for h in ("X", "theta", "action"):
        assert np.mean(path[h] == track[h]) > np.mean(raw[h] == track[h]), h
    assert np.mean(path["X"] == track["X"]) > 0.95
    # a consistent trajectory: the cell moves at most one step between frames
    assert np.all(np.abs(np.diff(path["X"])) <= 1)


def test_marginals_are_distributions_and_online_with_full_lag_equals_offline():
    m = fitted()
    dec = HMMDecoder(m)
    track = patrol_track(n=12, seed=3)
    probs = noisy_probs(track, flip=0.2, seed=2)
    marg = dec.marginals(probs, track["frame"])
    for h, p in marg.items():
        assert np.allclose(p.sum(1), 1.0), h
    online = OnlineDecoder(m, lag=len(track["frame"]))
    got = []
    for i, f in enumerate(track["frame"]):
        got += online.push(int(f), {h: p[i] for h, p in probs.items()})
    got += online.flush()
    assert [f for f, _ in got] == list(track["frame"])
    for (_, lab), i in zip(got, range(12), strict=True):
        assert all(lab[h] == int(marg[h][i].argmax()) for h in lab)


def test_posterior_decoding_takes_each_heads_most_probable_class_over_the_whole_track():
    m = fitted(config=DecoderConfig(evidence_power=1.0))  # these probabilities are calibrated
    dec = HMMDecoder(m)
    track = patrol_track(seed=9)
    probs = noisy_probs(track, flip=0.3, seed=1)
    marg = dec.marginals(probs, track["frame"])
    lab = decode_samples(m, probs, np.zeros(len(track["frame"])), track["frame"], "posterior")
    for h in ("X", "Y", "action"):
        assert np.array_equal(lab[h], marg[h].argmax(1)), h
    # the headings too, with each decoded turn's change placed as Viterbi places it
    theta = place_turn_flips(m, lab["action"], marg["theta"].argmax(1), track["frame"], dec.turns)
    assert np.array_equal(lab["theta"], theta)
    # it beats the frames' own argmax as Viterbi does, and per head it scores at least as
    # well on average (each frame's most probable class, not the most probable path)
    raw = {h: p.argmax(1) for h, p in probs.items()}
    right = {h: np.mean(lab[h] == track[h]) for h in ("X", "theta", "action")}
    assert all(right[h] > np.mean(raw[h] == track[h]) for h in right), right
    seeds = range(20, 30)
    vit = post = 0.0
    for s in seeds:
        t = patrol_track(seed=s)
        p = noisy_probs(t, flip=0.4, seed=s)
        v = dec.viterbi(p, t["frame"])
        q = decode_samples(m, p, np.zeros(len(t["frame"])), t["frame"], "posterior")
        vit += sum(np.mean(v[h] == t[h]) for h in ("X", "theta", "action"))
        post += sum(np.mean(q[h] == t[h]) for h in ("X", "theta", "action"))
    assert post >= vit


def test_online_lag_releases_frames_late_and_gaps_split_tracks():
    m = fitted()
    online = OnlineDecoder(m, lag=2)
    track = patrol_track(n=6)
    probs = noisy_probs(track, flip=0.0, seed=0)
    released = [online.push(t, {h: p[t] for h, p in probs.items()}) for t in range(6)]
    assert [len(r) for r in released] == [0, 0, 1, 1, 1, 1]
    assert released[2][0][0] == 0  # frame 0 comes out when frame 2 arrives
    with pytest.raises(ValueError, match="increase"):
        online.push(5, {h: p[0] for h, p in probs.items()})
    dec = HMMDecoder(m)
    assert [len(s) for s in dec.segments(np.array([0, 1, 2, 20, 21]))] == [3, 2]


def test_decode_samples_groups_tracks_in_any_order_and_round_trips():
    m = TransitionModel.from_dict(json.loads(json.dumps(fitted().to_dict())))
    a, b = patrol_track(n=10, seed=1), patrol_track(n=10, seed=2)
    order = np.random.default_rng(0).permutation(20)
    tracks = np.repeat([0, 1], 10)[order]
    frames = np.concatenate([a["frame"], b["frame"]])[order]
    pa, pb = noisy_probs(a, 0.0, 0), noisy_probs(b, 0.0, 1)
    probs = {h: np.concatenate([pa[h], pb[h]])[order] for h in pa}
    for mode in ("viterbi", "posterior", "online"):
        lab = decode_samples(m, probs, tracks, frames, mode)
        truth = np.concatenate([a["X"], b["X"]])[order]
        assert np.array_equal(lab["X"], truth), mode
    seqs = label_sequences({"X": np.arange(20)[order]}, tracks, frames)
    assert len(seqs) == 2 and all(np.all(np.diff(s["frame"]) > 0) for s in seqs)
    with pytest.raises(ValueError, match="decode mode"):
        decode_samples(m, probs, tracks, frames, "beam")


def test_heading_changes_are_at_least_the_training_dwell_apart():
    assert fitted().min_dwell == 4  # one flip per synthetic track: the cap
    m = fitted(config=DecoderConfig(max_dwell=3))
    assert m.min_dwell == 3
    dec = HMMDecoder(m)
    track = patrol_track(n=20, seed=0)
    probs = noisy_probs(track, flip=0.0, seed=0)
    theta = np.zeros_like(probs["theta"])
    theta[:, E] = 0.5  # the heading evidence flickers between E and N every frame
    theta[::2, E], theta[1::2, PATROL.orientations.index("N")] = 0.4, 0.6
    probs["theta"] = theta / theta.sum(1, keepdims=True)
    path = dec.viterbi(probs, track["frame"])
    flips = np.flatnonzero(np.diff(path["theta"]) != 0)
    assert np.all(np.diff(flips) >= 3)
    marg = dec.marginals(probs, track["frame"])
    assert np.allclose(marg["theta"].sum(1), 1.0)


def test_turn_runs_find_one_turn_action_between_seen_frames():
    N, W = (PATROL.orientations.index(o) for o in ("N", "W"))
    RIGHT = PATROL.actions.index("turn_right")
    action = np.array([LEFT, FWD, LEFT, LEFT, LEFT, FWD, RIGHT, RIGHT, FWD, LEFT, LEFT])
    theta = np.array([E, E, E, N, N, N, N, N, N, N, W])
    frames = np.arange(11)
    frames[7:] += 1  # a gap inside the right turn
    turns = (LEFT, RIGHT)
    # the first run starts the track and the last ends it: neither is a turn between seen
    # frames; the right turn has a gap
    assert turn_runs(action, theta, frames, turns) == [(2, 5, 1)]
    theta[3] = E  # the heading now changes at the run's last frame and again after it
    theta[4] = W
    assert turn_runs(action, theta, frames, turns) == [(2, 5, None)]


def turn_track() -> dict[str, np.ndarray]:
    """East along y = 1 for 10 frames, a 4-frame left turn (north from its third frame),
    north for 10 frames."""
    north = PATROL.orientations.index("N")
    rows = [(2 + t // 4, 1, E, FWD) for t in range(10)]
    rows += [(4, 1, E, LEFT)] * 2 + [(4, 1, north, LEFT)] * 2
    rows += [(4, 1 + (t + 1) // 4, north, FWD) for t in range(10)]
    a = np.array(rows)
    return {
        "frame": np.arange(len(a)),
        "X": a[:, 0],
        "Y": a[:, 1],
        "theta": a[:, 2],
        "action": a[:, 3],
    }


def test_viterbi_puts_a_turns_heading_change_where_the_labels_do():
    track = turn_track()
    m = TransitionModel.fit(PATROL, [track] * 3, fps=3.0)
    assert m.turn_flips == {4: [0, 0, 3, 0]}
    assert m.flip_offset(4) == 2 and m.flip_offset(5) == 2  # unseen lengths: the middle
    probs = noisy_probs(track, flip=0.0, seed=0)
    theta = probs["theta"].copy()
    theta[12] = np.eye(4)[E] * 0.9 + 0.025  # the evidence says the turn flips a frame late
    probs["theta"] = theta / theta.sum(1, keepdims=True)
    raw = HMMDecoder(dataclasses.replace(m, config=DecoderConfig(place_flips=False)))
    late = raw.viterbi(probs, track["frame"])
    assert late["theta"][12] == E and np.array_equal(late["theta"][13:], track["theta"][13:])
    placed = HMMDecoder(m).viterbi(probs, track["frame"])
    assert np.array_equal(placed["theta"], track["theta"])
    assert np.array_equal(placed["action"], late["action"])  # only the headings move
    # the posterior decoding places it the same way
    assert raw.posterior(probs, track["frame"])["theta"][12] == E
    assert np.array_equal(HMMDecoder(m).posterior(probs, track["frame"])["theta"], track["theta"])
    # the counts travel with the decoder; files written before them read back without
    back = TransitionModel.from_dict(json.loads(json.dumps(m.to_dict())))
    assert back.turn_flips == m.turn_flips
    old = {k: v for k, v in m.to_dict().items() if k != "turn_flips"}
    assert TransitionModel.from_dict(old).turn_flips == {}


def arm_track(seed: int, n: int = 42) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """An arm's tool moving two cells along a signed axis (a cell every 2 frames), then
    holding still for 3 frames, labelled as the task does: a still frame keeps the last
    motion's action. Returns the labels and the moving flag per frame."""
    rng = np.random.default_rng(seed)
    cell, rows, moving = np.array([2, 2, 1]), [], []
    down = MANIPULATION.orientations.index("point-z")
    while len(rows) < n:
        ok = []
        for a in range(len(MANIPULATION.actions)):
            axis, sign = divmod(a, 2)
            end = cell[axis] + (2 if sign == 0 else -2)
            ok += [a] if 0 <= end < MANIPULATION.grid_shape[axis] else []
        a = int(rng.choice(ok))
        axis, sign = divmod(a, 2)
        for k in range(4):
            if k % 2 == 1:
                cell[axis] += 1 if sign == 0 else -1
            rows.append((*cell, down, a))
            moving.append(1)
        for _ in range(3):
            rows.append((*cell, down, a))
            moving.append(0)
    r = np.array(rows[:n])
    labels = {"frame": np.arange(n), **{h: r[:, i] for i, h in enumerate(("X", "Y", "Z"))}}
    labels.update(theta=r[:, 3], action=r[:, 4])
    return labels, np.array(moving[:n])


def test_a_still_frame_s_action_evidence_is_none_and_the_chain_carries_the_last_motion():
    m = TransitionModel.fit(MANIPULATION, [arm_track(s)[0] for s in range(8)], fps=3.0)
    dec = HMMDecoder(m)
    track, moving = arm_track(seed=11)
    sizes, n = MANIPULATION.head_sizes(), len(moving)
    rng = np.random.default_rng(0)
    probs = {}
    for h in ("X", "Y", "Z", "theta", "action"):
        p = np.full((n, sizes[h]), 0.05 / sizes[h])
        p[np.arange(n), track[h]] += 0.9
        probs[h] = p
    # on still frames the network cannot see the last motion: it names another action
    still = np.flatnonzero(moving == 0)
    wrong = (track["action"][still] + rng.integers(1, sizes["action"], len(still))) % 6
    probs["action"][still] = 0.05 / sizes["action"]
    probs["action"][still, wrong] += 0.9
    told = {**probs, "moving": np.stack([1.0 - moving, moving], 1) * 0.9 + 0.05}
    blind = dec.viterbi(probs, track["frame"])["action"]
    seeing = dec.viterbi(told, track["frame"])["action"]
    assert np.mean(seeing[still] == track["action"][still]) > 0.9
    assert (
        np.mean(seeing[still] == track["action"][still])
        > np.mean(blind[still] == track["action"][still]) + 0.3
    )
    online = decode_samples(m, told, np.zeros(n), track["frame"], "online", lag=3)["action"]
    assert np.mean(online == track["action"]) > np.mean(blind == track["action"])
    # a frame surely moving keeps its evidence whole; a task with a stop action ignores it
    sure = {**probs, "moving": np.tile([0.0, 1.0], (n, 1))}
    assert np.array_equal(dec.emissions(sure), dec.emissions(probs))
    pm = fitted()
    p_track = patrol_track(seed=3)
    p_probs = noisy_probs(p_track, flip=0.3, seed=2)
    with_flag = {**p_probs, "moving": np.tile([1.0, 0.0], (len(p_track["frame"]), 1))}
    assert np.array_equal(HMMDecoder(pm).emissions(with_flag), HMMDecoder(pm).emissions(p_probs))


def test_unprior_heads_keep_their_posteriors_and_round_trip():
    """A head trained with the logit-adjusted loss already has no prior in its posterior:
    the decoder divides none out of it, and the others' stay as prior_weight says."""
    probs = noisy_probs(patrol_track(n=12, seed=3), 0.2, 0)
    plain = fitted(config=DecoderConfig(still_theta=1.0))  # theta's evidence untempered
    cfg = dataclasses.replace(plain.config, unprior_heads=("theta",))
    adjusted = dataclasses.replace(plain, config=cfg)
    diff = HMMDecoder(adjusted).emissions(probs) - HMMDecoder(plain).emissions(probs)
    # the difference is + evidence_power * prior_weight * log prior(theta), broadcast over
    # the other axes
    axis = 2 + len(PATROL.grid_shape)  # (T, *cells, dwell, theta, action)
    lp = plain.config.evidence_power * plain.config.prior_weight * plain.log_prior["theta"]
    view = [1] * diff.ndim
    view[axis] = len(lp)
    assert np.allclose(diff, np.broadcast_to(lp.reshape(view), diff.shape))
    back = TransitionModel.from_dict(json.loads(json.dumps(adjusted.to_dict())))
    assert back.config.unprior_heads == ("theta",)
    assert np.array_equal(HMMDecoder(back).emissions(probs), HMMDecoder(adjusted).emissions(probs))


def test_a_heads_own_prior_weight_divides_its_prior_and_round_trips():
    """head_prior_weight gives one head its own prior_weight: only that head's emission term
    changes, by evidence_power * (its weight - prior_weight) * log prior; unprior_heads still
    win; a decoder file written without the setting reads back with none."""
    probs = noisy_probs(patrol_track(n=12, seed=3), 0.2, 0)
    plain = fitted(config=DecoderConfig(still_theta=1.0))
    cfg = dataclasses.replace(plain.config, head_prior_weight={"Y": 1.0})
    full = dataclasses.replace(plain, config=cfg)
    assert (cfg.weight("Y"), cfg.weight("X"), cfg.weight("action")) == (1.0, 0.5, 0.5)
    assert dataclasses.replace(cfg, unprior_heads=("Y",)).weight("Y") == 0.0
    diff = HMMDecoder(full).emissions(probs) - HMMDecoder(plain).emissions(probs)
    lp = -plain.config.evidence_power * (1.0 - plain.config.prior_weight) * plain.log_prior["Y"]
    view = [1] * diff.ndim
    view[1 + HMMDecoder(plain).axes["Y"]] = len(lp)  # (T, *cells, dwell, theta, action)
    assert np.allclose(diff, np.broadcast_to(lp.reshape(view), diff.shape))
    back = TransitionModel.from_dict(json.loads(json.dumps(full.to_dict())))
    assert back.config.head_prior_weight == {"Y": 1.0}
    assert np.array_equal(HMMDecoder(back).emissions(probs), HMMDecoder(full).emissions(probs))
    old = full.to_dict()
    del old["config"]["head_prior_weight"]
    assert TransitionModel.from_dict(old).config.head_prior_weight == {}
    for bad in ({"Y": 1.5}, {"Y": "1"}, [("Y", 1.0)]):
        with pytest.raises(ValueError, match="head_prior_weight must map head names"):
            DecoderConfig(head_prior_weight=bad)


def test_a_tracks_first_frame_is_not_pulled_to_the_common_classes():
    """start_prior 0 (the default): a track's first state is flat, so a one-frame track
    decodes to the evidence's class, where the full class prior (start_prior 1, and the
    decoder files written before the switch) turns a rare cell into the common one."""
    m = fitted()
    lp = m.log_prior["X"]
    seen = np.flatnonzero(lp > lp.min() + 1e-9)  # cells of the fitted tracks
    rare, common = seen[np.argmin(lp[seen])], int(np.argmax(lp))
    assert lp[common] - lp[rare] > 1.5
    probs = {h: np.full((1, n), 1e-3) for h, n in PATROL.head_sizes().items()}
    probs["X"][0, [rare, common]] = [0.55, 0.45]
    for h in ("Y", "theta", "action"):
        probs[h][0, 0] = 1.0
    probs = {h: p / p.sum(1, keepdims=True) for h, p in probs.items()}
    frames, tracks = np.array([0]), np.array([0])
    assert decode_samples(m, probs, tracks, frames, "viterbi")["X"][0] == rare
    full = dataclasses.replace(m, config=dataclasses.replace(m.config, start_prior=1.0))
    assert decode_samples(full, probs, tracks, frames, "viterbi")["X"][0] == common
    old = m.to_dict()
    del old["config"]["start_prior"]
    assert TransitionModel.from_dict(old).config.start_prior == 1.0
    with pytest.raises(ValueError, match="start_prior"):
        DecoderConfig(start_prior=2.0)


def test_a_turn_run_takes_the_direction_of_its_heading_change():
    m = fitted()
    turns = tuple(i for i, a in enumerate(PATROL.actions) if a in ("turn_left", "turn_right"))
    steps = turn_steps(m, turns)
    left, right = PATROL.actions.index("turn_left"), PATROL.actions.index("turn_right")
    assert sorted(steps.values()) == sorted(turns) and steps[1] != steps[3]
    fwd = PATROL.actions.index("forward")
    frames = np.arange(8)
    up = [k for k, a in steps.items() if a == right][0]  # the heading step a right turn makes
    theta = np.array([0, 0, 0, up, up, up, up, up]) % 4
    action = np.array([fwd, left, right, left, fwd, fwd, right, left])
    got = turn_direction_runs(m, action, theta, frames, turns)
    assert list(got[1:4]) == [right] * 3  # one step apart: the run turns right throughout
    assert list(got[6:]) == [right, left]  # at the track's end: left alone
    gap = np.array([0, 1, 2, 4, 5, 6, 7, 8])  # a gap before the heading after: left alone
    assert list(turn_direction_runs(m, action, theta, gap, turns)[1:4]) == [left, right, left]
    same = np.zeros(8, int)  # no heading change: left alone
    assert list(turn_direction_runs(m, action, same, frames, turns)[1:4]) == [left, right, left]


def test_a_stops_repeated_heading_evidence_counts_as_one_look():
    """still_theta 0.25 (the default): the heading evidence of a frame the network reads as
    a stop is tempered, so a stop whose every frame reads the heading a step off keeps the
    heading the robot stopped with; at 1 (and in decoder files written before the switch)
    each of those frames counts in full and the decoded heading changes during the stop.
    The evidence of frames the network reads as moving is untouched."""
    m = fitted()
    track = patrol_track(seed=3)
    n = len(track["frame"])
    probs = noisy_probs(track, flip=0.0, seed=0)
    north, west = PATROL.orientations.index("N"), PATROL.orientations.index("W")
    stop = np.arange(26, 34)  # facing north, standing still since frame 20
    assert set(track["action"][stop]) == {STOP} and set(track["theta"][stop]) == {north}
    probs["theta"][stop] = 0.01
    probs["theta"][stop, west], probs["theta"][stop, north] = 0.85, 0.12
    probs["theta"] = probs["theta"] / probs["theta"].sum(1, keepdims=True)
    frames, tracks = track["frame"], np.zeros(n)
    every = dataclasses.replace(m, config=dataclasses.replace(m.config, still_theta=1.0))
    full = decode_samples(every, probs, tracks, frames, "posterior")["theta"]
    assert np.all(full[stop] == west)  # eight looks of 0.85 outweigh the chain's memory
    assert m.config.still_theta == 0.25  # the default
    kept = decode_samples(m, probs, tracks, frames, "posterior")["theta"]
    assert np.all(kept[stop] == north) and np.all(kept[34:] == north)
    assert np.array_equal(kept[:26], full[:26])
    moving = {**probs, "action": np.eye(len(PATROL.actions))[np.full(n, FWD)]}
    assert np.array_equal(HMMDecoder(m).emissions(moving), HMMDecoder(every).emissions(moving))
    old = m.to_dict()
    del old["config"]["still_theta"]
    assert TransitionModel.from_dict(old).config.still_theta == 1.0
    with pytest.raises(ValueError, match="still_theta"):
        DecoderConfig(still_theta=1.5)


def overconfident_probs(track: dict[str, np.ndarray], flip: float, seed: int) -> dict:
    """Per-head probabilities of a network that is sure of itself when it is wrong: a
    ``flip`` share of frames put 0.95 on a wrong class."""
    rng = np.random.default_rng(seed)
    out = {}
    for h in ("X", "Y", "theta", "action"):
        n, k = len(track[h]), PATROL.head_sizes()[h]
        p = np.full((n, k), 0.02 / k)
        cls = np.where(rng.random(n) < flip, (track[h] + rng.integers(1, k, n)) % k, track[h])
        p[np.arange(n), cls] += 0.95
        p[np.arange(n), track[h]] += 0.03
        out[h] = p / p.sum(1, keepdims=True)
    return out


def test_tempered_evidence_lets_the_chain_overrule_confident_mistakes():
    """evidence_power 0.7 (the default) scales every head's log evidence; against evidence
    that is confidently wrong on a quarter of the frames it decodes more frames right than
    the evidence at full weight (1, as decoder files written before it read back)."""
    m = fitted()
    assert m.config.evidence_power == 0.7
    full = dataclasses.replace(m, config=dataclasses.replace(m.config, evidence_power=1.0))
    track = patrol_track(seed=3)
    probs = noisy_probs(track, flip=0.3, seed=0)
    assert np.allclose(HMMDecoder(m).emissions(probs), 0.7 * HMMDecoder(full).emissions(probs))
    right = {0.7: 0.0, 1.0: 0.0}
    for s in range(20, 30):
        t = patrol_track(seed=s)
        p = overconfident_probs(t, flip=0.25, seed=s)
        for w, model in ((0.7, m), (1.0, full)):
            q = decode_samples(model, p, np.zeros(len(t["frame"])), t["frame"], "posterior")
            right[w] += sum(np.mean(q[h] == t[h]) for h in ("X", "Y", "theta", "action"))
    assert right[0.7] > right[1.0] + 0.3, right  # 10 tracks x 4 heads: 39.7 against 38.8
    old = m.to_dict()
    del old["config"]["evidence_power"]
    assert TransitionModel.from_dict(old).config.evidence_power == 1.0
    with pytest.raises(ValueError, match="evidence_power"):
        DecoderConfig(evidence_power=0.0)


def prev_action_probs(track, flip: float, seed: int, noise=noisy_probs) -> np.ndarray:
    """A ``prev_action`` output: row ``t`` reads the action of frame ``t-1`` (row 0 has none,
    any guess), wrong on a ``flip`` share of frames, independently of the action head."""
    shifted = {"action": np.r_[track["action"][:1], track["action"][:-1]]}
    for h in ("X", "Y", "theta"):
        shifted[h] = track[h]
    return noise(shifted, flip, seed)["action"]


def test_the_second_look_from_the_next_frame_is_added_where_that_frame_exists():
    m = fitted()
    dec = HMMDecoder(m)
    frames = np.array([0, 1, 2, 5, 6])
    prev = np.eye(len(PATROL.actions))[[0, 1, 2, 3, 0]] * 0.9 + 0.025
    got = dec.with_next_look({"prev_action": prev}, frames)["action_next"]
    assert np.allclose(got[[0, 1, 3]], prev[[1, 2, 4]])  # frames 1, 2 and 6 read 0, 1 and 5
    w = m.config.prior_weight
    flat = np.exp(w * m.log_prior["action"])
    assert np.allclose(got[[2, 4]], flat / flat.sum())  # no frame 3; nothing after 6
    term = dec.next_look_term(got)
    assert np.allclose(np.ptp(term[[2, 4]], axis=tuple(range(1, term.ndim))), 0)  # no effect
    off = dataclasses.replace(m, config=dataclasses.replace(m.config, next_look=0.0))
    assert "action_next" not in HMMDecoder(off).with_next_look({"prev_action": prev}, frames)
    old = m.to_dict()
    del old["config"]["next_look"]
    assert TransitionModel.from_dict(old).config.next_look == 1.0
    with pytest.raises(ValueError, match="next_look"):
        DecoderConfig(next_look=-0.5)


def test_two_independent_looks_at_each_action_decode_more_frames_right_than_one():
    m = fitted()
    off = dataclasses.replace(m, config=dataclasses.replace(m.config, next_look=0.0))
    right = {"one": 0, "two": 0}
    for s in range(20, 30):
        t = patrol_track(seed=s)
        p = overconfident_probs(t, flip=0.3, seed=s)
        p["prev_action"] = prev_action_probs(t, 0.3, 100 + s, overconfident_probs)
        for name, model in (("two", m), ("one", off)):
            q = decode_samples(model, p, np.zeros(len(t["frame"])), t["frame"], "posterior")
            right[name] += int(np.sum(q["action"] == t["action"]))
    assert right["two"] > right["one"] + 6, right  # of 400 frames: 399 against 388


def test_online_decoding_takes_the_second_look_and_with_full_lag_equals_offline():
    m = fitted()
    dec = HMMDecoder(m)
    track = patrol_track(n=12, seed=3)
    probs = noisy_probs(track, flip=0.3, seed=2)
    probs["prev_action"] = prev_action_probs(track, flip=0.3, seed=5)
    marg = dec.marginals(probs, track["frame"])
    without = dec.marginals({h: v for h, v in probs.items() if h != "prev_action"}, track["frame"])
    assert not np.allclose(marg["action"], without["action"])
    online = OnlineDecoder(m, lag=len(track["frame"]))
    got = []
    for i, f in enumerate(track["frame"]):
        got += online.push(int(f), {h: p[i] for h, p in probs.items()})
    got += online.flush()
    for (_, lab), i in zip(got, range(12), strict=True):
        assert all(lab[h] == int(marg[h][i].argmax()) for h in lab)


def mirrored(track: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The same track turning right where it turned left (N after E becomes S)."""
    out = dict(track)
    n, s = PATROL.orientations.index("N"), PATROL.orientations.index("S")
    out["theta"] = np.where(track["theta"] == n, s, track["theta"])
    out["action"] = np.where(
        track["action"] == LEFT, PATROL.actions.index("turn_right"), track["action"]
    )
    return out


def test_turn_senses_are_counted_per_track_and_round_trip():
    seqs = [patrol_track(seed=s) for s in range(3)] + [mirrored(patrol_track(seed=3))]
    both = patrol_track(seed=4)
    both["action"] = both["action"].copy()
    both["action"][30] = PATROL.actions.index("turn_right")
    still = {k: (v if k == "frame" else np.full_like(v, v[0])) for k, v in patrol_track().items()}
    m = TransitionModel.fit(PATROL, [*seqs, both, still], fps=3.0)
    # both ways, then the turns in the task's order (left, right); no count for no turns
    assert m.turn_senses == [1, 3, 1]
    back = TransitionModel.from_dict(json.loads(json.dumps(m.to_dict())))
    assert back.turn_senses == [1, 3, 1] and len(HMMDecoder(back).chains) == 3
    old = m.to_dict()
    del old["turn_senses"]
    assert len(HMMDecoder(TransitionModel.from_dict(old)).chains) == 1
    assert len(HMMDecoder(m.with_settings(turn_sense=False)).chains) == 1
    assert TransitionModel.fit(MANIPULATION, [], fps=3.0).turn_senses == []


def loop_track(n: int, left: bool, start: int = 0) -> dict[str, np.ndarray]:
    """An expert going round a 3 x 3 cell loop (counter-clockwise if ``left``): 8 frames
    forward (a cell every 4), then a 4-frame turn on the spot whose heading flips at its
    third frame; ``start``: the first frame's offset into the 12-frame cycle."""
    turn, step = (LEFT, 3) if left else (PATROL.actions.index("turn_right"), 1)
    moves = {"N": (0, 1), "E": (1, 0), "S": (0, -1), "W": (-1, 0)}
    x, y, heading, rows = 3, (1 if left else 4), E, []
    for t in range(start + n):
        phase = t % 12
        if phase >= 8:
            action = turn
            if phase == 10:
                heading = (heading + step) % 4
        else:
            action = FWD
            if phase in (3, 7):
                dx, dy = moves[PATROL.orientations[heading]]
                x, y = x + dx, y + dy
        rows.append((x, y, heading, action))
    a = np.array(rows[start:])
    return {"frame": np.arange(n), "X": a[:, 0], "Y": a[:, 1], "theta": a[:, 2], "action": a[:, 3]}


def sense_model() -> TransitionModel:
    """Counted on loops of both senses, each track turning one way."""
    seqs = [loop_track(40, left, start) for left in (True, False) for start in range(0, 12, 2)]
    return TransitionModel.fit(PATROL, seqs, fps=3.0)


def sensed_track(left: bool = True) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """A loop track whose turns' heading changes it shows but the last one's (its last two
    frames turn before the flip), which the evidence reads as the other turn, a little more
    than as the true one."""
    track = loop_track(34, left)  # frames 0..33: the last turn's flip would be at 34
    probs = noisy_probs(track, flip=0.0, seed=0)
    other = PATROL.actions.index("turn_right") if left else LEFT
    probs["action"][-2:] = 0.05
    probs["action"][-2:, [int(track["action"][-1]), other]] = [0.42, 0.48]
    return track, probs


def test_a_turn_whose_heading_change_is_unseen_takes_the_sense_of_its_tracks_turns():
    """turn_sense (the default): training tracks turn one way each, so a track's turn at its
    end, whose evidence leans the wrong way, takes the way of the turns the track shows."""
    m = sense_model()
    assert m.turn_senses == [0, 6, 6]
    right = PATROL.actions.index("turn_right")
    for left, true, other in ((True, LEFT, right), (False, right, LEFT)):
        track, probs = sensed_track(left)
        frames, tracks = track["frame"], np.zeros(len(track["frame"]))
        for mode in ("viterbi", "posterior"):
            got = decode_samples(m, probs, tracks, frames, mode)["action"]
            assert list(got[-2:]) == [true, true], (left, mode)
            assert np.array_equal(got[:-2], track["action"][:-2]), (left, mode)
            one = decode_samples(m.with_settings(turn_sense=False), probs, tracks, frames, mode)
            assert list(one["action"][-2:]) == [other, other], (left, mode)


def test_online_decoding_mixes_the_senses_and_with_full_lag_equals_offline():
    m = sense_model()
    track, probs = sensed_track()
    marg = HMMDecoder(m).marginals(probs, track["frame"])
    n = len(track["frame"])
    online = OnlineDecoder(m, lag=n)
    got = []
    for i, f in enumerate(track["frame"]):
        got += online.push(int(f), {h: p[i] for h, p in probs.items()})
    got += online.flush()
    for (_, lab), i in zip(got, range(n), strict=True):
        assert all(lab[h] == int(marg[h][i].argmax()) for h in lab)
    assert got[-1][1]["action"] == LEFT
