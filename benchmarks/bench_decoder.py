"""What the sequence decoder costs per track: offline posterior and live (fixed-lag) decoding.

Run: ``python benchmarks/bench_decoder.py`` (about a minute on 2 cores). The transition model
is counted on patrol label tracks from the simulator's own route planner (no rendering:
``patrol_routes``, ``plan_route``, ``label_track``, 3 Hz), and the decoders read per-head
probabilities that put most mass on each frame's label. The cost depends on the state
space (the hallway's 18 x 6 cells, the dwell counter, 4 headings, 4 actions) and on how many
chains a track is decoded with, not on the values: one chain (``turn_sense`` off) is the
baseline, measured in the same run, against the turn-sense mixture (a chain that turns both
ways and one per turn direction, the default).
"""

from __future__ import annotations

import argparse

import numpy as np
from timing import median_seconds

from sanet.decoding import HMMDecoder, OnlineDecoder, TransitionModel
from sanet.labeling.discretize import label_track
from sanet.sim.patrol import patrol_routes
from sanet.sim.patrol_motion import MotionConfig, plan_route, sample_segments
from sanet.tasks import PATROL

FPS = 3.0


def label_tracks(n_episodes: int, frames: int, seed: int) -> list[dict[str, np.ndarray]]:
    """Label sequences of both patrollers of ``n_episodes`` planned episodes."""
    rng = np.random.default_rng(seed)
    times = np.arange(frames) / FPS
    out = []
    for _ in range(n_episodes):
        _, routes = patrol_routes(rng, ("nested", "tandem", "side_loop"))
        for route in routes:
            segs = plan_route(PATROL, route, rng, MotionConfig(), float(times[-1]) + 1.0)
            xyyaw = sample_segments(segs, times, MotionConfig().accel_time)
            poses = np.column_stack([xyyaw[:, :2], np.zeros(frames), xyyaw[:, 2]])
            labels = label_track(PATROL, times, poses, (0, 0))
            out.append({"frame": np.arange(frames), **labels})
    return out


def evidence(track: dict[str, np.ndarray], rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Per-head probabilities: 0.7 on the label, the rest spread at random."""
    out = {}
    for h, n in PATROL.head_sizes().items():
        if h not in ("X", "Y", "theta", "action"):
            continue
        p = rng.random((len(track[h]), n)) * 0.3 / n
        p[np.arange(len(p)), track[h]] += 0.7
        out[h] = p / p.sum(1, keepdims=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=50, help="frames per track (3 Hz)")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per figure")
    parser.add_argument("--lag", type=int, default=2, help="online decoder's lag (frames)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    model = TransitionModel.fit(PATROL, label_tracks(40, args.frames, args.seed), FPS)
    test = label_tracks(1, args.frames, args.seed + 1)[0]
    probs = evidence(test, np.random.default_rng(args.seed))
    frames = test["frame"]
    print(
        f"patrol decoder: state {HMMDecoder(model).shape} (cells, dwell, heading, action), "
        f"track of {len(frames)} frames, training tracks' senses (both, left, right) "
        f"{model.turn_senses}, seed {args.seed}"
    )

    def online(m: TransitionModel) -> None:
        dec = OnlineDecoder(m, args.lag)
        for i, f in enumerate(frames):
            dec.push(int(f), {h: v[i] for h, v in probs.items()})
        dec.flush()

    rows = []
    for label, on in (("one chain (turn_sense off)", False), ("turn-sense mixture", True)):
        m = model.with_settings(turn_sense=on)
        dec = HMMDecoder(m)
        offline = median_seconds(
            lambda dec=dec: dec.posterior(probs, frames), args.repeats, warmup=1
        )
        live = median_seconds(lambda m=m: online(m), args.repeats, warmup=1)
        rows.append((label, len(dec.chains), offline, live))
    base = rows[0]
    print(
        f"| decoder | chains | offline posterior, ms/track | ratio | live (lag {args.lag}), ms/frame | ratio |"
    )
    print("|---|---|---|---|---|---|")
    for label, chains, offline, live in rows:
        print(
            f"| {label} | {chains} | {offline * 1e3:.0f} | {offline / base[2]:.2f} | "
            f"{live / len(frames) * 1e3:.1f} | {live / base[3]:.2f} |"
        )


if __name__ == "__main__":
    main()
