"""From per-frame recognitions to the patrol MDP's state-action pairs and trajectories.

A recogniser labels each frame (3 Hz in the recorded sets) with a cell, a heading and the
action executed since the previous frame, or nothing (the patroller is out of view or not
detected). The MDP's step is a motion primitive that spans several frames (one
``forward`` ~7 frames, a turn 3-6, a dwell 2-9), so the frames are cut into primitives:

1. **frames to states**: ``(X, Y, theta)`` becomes an MDP state; a wall cell, an off-grid
   cell or a missing label makes the frame *missing*. Each label stream is mode-filtered
   over ``smooth`` frames within an observed stretch, which removes single-frame flips of
   a recogniser and leaves the ground truth's runs (all at least 2 frames) alone;
2. **stretches**: maximal runs of observed frames, bridging gaps of at most ``max_gap``
   missing frames (a detector that misses one frame does not cut a trajectory);
3. **runs**: within a stretch, maximal runs of frames with the same action. A ``forward``
   or turn run that passes through states ``s0, s1, ..., sk`` is ``k`` primitives
   ``(s0, a), ..., (s_{k-1}, a)`` (a primitive ends at a cell centre or a heading, so a
   run that never changes state has not been seen to complete one and gives no pair); a
   ``stop`` run of at least ``min_stop`` frames is one ``(s0, stop)``. The pair keeps the
   recogniser's action even where the state change says otherwise (a turn read as
   ``stop`` by the centroid method stays a ``stop``): the learner learns from what it
   recognised;
4. **trajectories**: consecutive pairs of one stretch, cut into non-overlapping pieces of
   ``length`` pairs (the paper's 5), the first ``count`` of them (the paper's 10).

Durations of the primitives (seconds) are measured on *interior* runs (not the first or
last of a stretch, whose start or end was not seen), for the attacker's predictions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sanet.lfo.mdp import PatrolMDP


@dataclass(frozen=True)
class ObserveConfig:
    """How frames become pairs and trajectories (see the module docstring)."""

    smooth: int = 3
    max_gap: int = 2
    min_stop: int = 2
    length: int = 5
    count: int = 10

    def __post_init__(self) -> None:
        if self.smooth < 1 or self.smooth % 2 == 0:
            raise ValueError(f"ObserveConfig.smooth must be an odd number >= 1, got {self.smooth}")
        if self.max_gap < 0 or self.min_stop < 1:
            raise ValueError("ObserveConfig.max_gap must be >= 0 and min_stop >= 1")
        if self.length < 1 or self.count < 1:
            raise ValueError("ObserveConfig.length and count must be >= 1")


@dataclass
class Observation:
    """What the observer extracted for one patroller from one stretch of frames."""

    states: np.ndarray  # (P,) pair states
    actions: np.ndarray  # (P,) pair actions
    times: np.ndarray  # (P,) start time (s) of each pair's first frame
    stretch: np.ndarray  # (P,) index of the observed stretch the pair comes from
    durations: dict[int, list[float]]  # action -> seconds per primitive (interior runs)
    trajectories: list[tuple[np.ndarray, np.ndarray]]  # (states, actions) of `length` pairs
    last_state: int  # -1 if never seen
    last_time: float  # s; NaN if never seen
    frames_seen: int
    info: dict = field(default_factory=dict)


def mode_filter(values: np.ndarray, window: int) -> np.ndarray:
    """Most frequent value over a centred ``window``. A value seen once in a window of
    distinct values (a flip at a change: ``E, S, N``) takes its filtered predecessor;
    other ties keep the centre value."""
    v = np.asarray(values, dtype=np.int64)
    if window <= 1 or len(v) < 3:
        return v.copy()
    r = window // 2
    out = v.copy()
    for i in range(len(v)):
        w = v[max(0, i - r) : i + r + 1]
        vals, counts = np.unique(w, return_counts=True)
        mine = counts[vals == v[i]][0]
        if mine < counts.max():
            out[i] = int(vals[counts.argmax()])
        elif mine == 1 and len(w) > 1:
            out[i] = out[i - 1] if i > 0 else v[i + 1]
    return out


def _stretches(valid: np.ndarray, max_gap: int) -> list[np.ndarray]:
    """Frame indices of each observed stretch, bridging gaps of up to ``max_gap`` frames."""
    idx = np.flatnonzero(valid)
    if not len(idx):
        return []
    cuts = np.flatnonzero(np.diff(idx) > max_gap + 1) + 1
    return np.split(idx, cuts)


def observe(
    mdp: PatrolMDP,
    times: np.ndarray,
    cells: np.ndarray,
    headings: np.ndarray,
    actions: np.ndarray,
    cfg: ObserveConfig | None = None,
) -> Observation:
    """Pairs, trajectories, durations and last sighting of one patroller.

    ``times (F,)`` seconds; ``cells (F, 2)``, ``headings (F,)`` and ``actions (F,)`` are the
    recognised classes, ``-1`` where the frame was not recognised.
    """
    cfg = cfg or ObserveConfig()
    times = np.asarray(times, dtype=np.float64)
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    headings = np.asarray(headings, dtype=np.int64).reshape(-1)
    actions = np.asarray(actions, dtype=np.int64).reshape(-1)
    if not (len(times) == len(cells) == len(headings) == len(actions)):
        raise ValueError(
            f"times, cells, headings and actions must have one entry per frame, got "
            f"{len(times)}, {len(cells)}, {len(headings)}, {len(actions)}"
        )
    state = mdp.states_of(cells, headings)
    valid = (state >= 0) & (actions >= 0) & (actions < mdp.num_actions)
    dt = float(np.median(np.diff(times))) if len(times) > 1 else 1.0
    pairs: list[tuple[int, int, float, int]] = []
    durations: dict[int, list[float]] = {a: [] for a in range(mdp.num_actions)}
    last_state, last_time = -1, float("nan")
    stretches = _stretches(valid, cfg.max_gap)
    for k, frames in enumerate(stretches):
        cx = mode_filter(cells[frames, 0], cfg.smooth)
        cy = mode_filter(cells[frames, 1], cfg.smooth)
        hd = mode_filter(headings[frames], cfg.smooth)
        ac = mode_filter(actions[frames], cfg.smooth)
        st = mdp.states_of(np.stack([cx, cy], 1), hd)
        ok = st >= 0  # filtering may mix a cell's axes into a wall cell
        frames, st, ac = frames[ok], st[ok], ac[ok]
        if not len(frames):
            continue
        last_state, last_time = int(st[-1]), float(times[frames[-1]])
        bounds = np.flatnonzero(np.diff(ac) != 0) + 1
        runs = np.split(np.arange(len(frames)), bounds)
        for r, run in enumerate(runs):
            a = int(ac[run[0]])
            seq = st[run]
            change = np.flatnonzero(np.diff(seq) != 0) + 1
            firsts = np.concatenate([[0], change])
            interior = 0 < r < len(runs) - 1
            span = (times[frames[run[-1]]] - times[frames[run[0]]]) + dt
            if a == mdp.stop:
                if len(run) >= cfg.min_stop:
                    pairs.append((int(seq[0]), a, float(times[frames[run[0]]]), k))
                    if interior:
                        durations[a].append(span)
                continue
            n = len(firsts) - 1  # primitives seen to complete
            for i in range(n):
                pairs.append((int(seq[firsts[i]]), a, float(times[frames[run[firsts[i]]]]), k))
            if interior and n > 0:
                durations[a].extend([span / n] * n)
    arr = np.array(pairs, dtype=np.float64).reshape(-1, 4)
    s, a = arr[:, 0].astype(np.int64), arr[:, 1].astype(np.int64)
    stretch = arr[:, 3].astype(np.int64)
    trajectories = []
    for k in np.unique(stretch):
        sel = np.flatnonzero(stretch == k)
        for j in range(0, len(sel) - cfg.length + 1, cfg.length):
            if len(trajectories) < cfg.count:
                piece = sel[j : j + cfg.length]
                trajectories.append((s[piece], a[piece]))
    return Observation(
        s,
        a,
        arr[:, 2],
        stretch,
        durations,
        trajectories,
        last_state,
        last_time,
        int(valid.sum()),
        {"stretches": len(stretches)},
    )
