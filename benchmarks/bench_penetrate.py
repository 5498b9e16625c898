"""Benchmark the penetration experiment: cost of each phase and the projected 30-run time.

Run: ``python benchmarks/bench_penetrate.py [--runs 3] [--model RUN/model] [--out DIR]``
(a few minutes). It runs :func:`sanet.experiments.penetrate.run_penetration` for ``--runs``
runs in one set with ``gt``, ``centroid`` and, given a model, ``sanet``, with one torch
thread, and prints the measured time of every phase per run and per frame, and the
time the full experiment (``sanet lfo penetrate ... --runs 30 --sets 3``) would take:
rendering, recognition and play scale with the runs (recognition and play are spread over
``--workers`` processes), the centroid calibration does not.
It also times online IRL (one update per trajectory, the default) against one batch fit
on the same pairs, as a ratio. Every number comes from this one run; the target is the
issue's 30 minutes on the 2 cores.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from sanet.experiments.penetrate import Experiment, PenetrationConfig, run_penetration
from sanet.lfo.irl import fit_irl, pair_counts
from sanet.lfo.trajectories import observe
from sanet.tasks import PATROL

FULL_RUNS = 30


def bench_irl(out: Path, cfg: PenetrationConfig) -> None:
    """Online (10 updates) vs batch IRL on the ground truth's trajectories of run 0."""
    from sanet.data.format import read_json

    exp = Experiment(cfg, PATROL)
    rec = {
        k: np.asarray(v)
        for k, v in read_json(out / "recognitions/gt/ep_00000.json").items()
        if k in ("X", "Y", "theta", "action")
    }
    times = np.arange(rec["X"].shape[0]) / cfg.fps
    obs = [
        observe(
            exp.mdp,
            times,
            np.stack([rec["X"][:, k], rec["Y"][:, k]], 1),
            rec["theta"][:, k],
            rec["action"][:, k],
            cfg.observe,
        )
        for k in range(rec["X"].shape[1])
    ]
    t0 = time.perf_counter()
    for o in obs:
        exp.learn(o)
    online = (time.perf_counter() - t0) / len(obs)
    t0 = time.perf_counter()
    for o in obs:
        s = np.concatenate([t[0] for t in o.trajectories])
        a = np.concatenate([t[1] for t in o.trajectories])
        fit_irl(exp.mdp, exp.features, pair_counts(exp.mdp, s, a), cfg.irl)
    batch = (time.perf_counter() - t0) / len(obs)
    print(
        f"IRL per patroller: online {online:.2f} s, batch {batch:.2f} s "
        f"(online / batch = {online / batch:.1f}x)"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--model", help="a trained SA-Net model folder (adds the sanet recognizer)")
    p.add_argument("--out", help="folder to run in (default: a temporary one)")
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args()
    torch.set_num_threads(1)
    recognizers = [("gt", None), ("centroid", None)] + ([("sanet", a.model)] if a.model else [])
    cfg = PenetrationConfig(runs=a.runs, sets=1)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(a.out or tmp)
        t0 = time.perf_counter()
        res = run_penetration(out, recognizers, cfg, workers=a.workers)
        wall = time.perf_counter() - t0
        t = res["timings"]
        frames = cfg.observe_frames * a.runs
        scale = FULL_RUNS / a.runs
        print(
            f"== penetration, {a.runs} runs x {cfg.observe_frames} frames "
            f"({cfg.width}x{cfg.height}, {cfg.fps:g} Hz), {a.workers} processes, 1 torch thread each"
        )
        print(
            f"render                {t['render_s'] / frames * 1e3:8.1f} ms/frame "
            f"{t['render_s'] / a.runs:7.1f} s/run"
        )
        full = t["render_s"] * scale
        if "centroid_calibration_s" in t:
            print(f"centroid calibration  {t['centroid_calibration_s']:7.1f} s (once)")
            full += t["centroid_calibration_s"]
        for name, r in res["recognizers"].items():
            # per-run process time, spread over the worker processes (their start-up and the
            # model's loading are paid once per call, which 3 runs would overweight)
            play = sum(run["seconds"] for run in r["runs"])
            print(
                f"{name:<8} recognition {r['recognition_s'] / frames * 1e3:8.1f} ms/frame, "
                f"{r['recognition_s'] / a.runs:6.1f} s/run; IRL + plan {play / a.runs:5.1f} s/run "
                f"(process time; wall with start-up {r['recognition_wall_s'] + r['play_s']:.0f} s)"
            )
            full += (r["recognition_s"] + play) * scale / max(a.workers, 1)
        print(
            f"this run: {wall:.0f} s wall; projected {FULL_RUNS} runs with "
            f"{', '.join(res['recognizers'])}: {full / 60:.1f} min (target 30 min)"
        )
        bench_irl(out, cfg)


if __name__ == "__main__":
    main()
