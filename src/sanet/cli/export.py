"""``sanet export PREDICTIONS|DATA --format jsonl|lerobot|npz --out OUT``: state-action
trajectories for LfO / IRL tools (see :mod:`sanet.lfo.export` for the three layouts).

SOURCE is a data set (its ground-truth labels) or a ``sanet predict`` output (CSV or
JSONL); predictions take their timestamps from ``--data`` (the data set, episode or frame
folder they were made on) or ``--fps``. OUT must not exist: an export never overwrites.
"""

from __future__ import annotations

import argparse
import os
import shutil
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", help="a data set directory, or predictions (.csv / .jsonl)")
    p.add_argument("--format", required=True, choices=["jsonl", "lerobot", "npz"])
    p.add_argument("--out", required=True, help="output file (jsonl, npz) or folder (lerobot)")
    p.add_argument(
        "--task", help="task of the predictions, a name or a TOML task file (default: from --data)"
    )
    p.add_argument("--data", help="for predictions: the data set / folder they were made on")
    p.add_argument("--fps", type=float, help="for predictions without --data: frame rate")
    p.add_argument("--episode", help="for frame-folder predictions: the episode name")
    p.add_argument("--min-visible", type=float, default=0.0, help="ground truth: skip rows below")


def run(a: argparse.Namespace) -> int:
    from sanet.data.format import atomic_write_bytes
    from sanet.lfo.export import export_files
    from sanet.lfo.trajectories import load_trajectories

    out = Path(a.out)
    if out.exists():
        raise FileExistsError(f"{out}: exists; an export never overwrites, choose another path")
    task, trajs, source = load_trajectories(
        a.source, a.task, a.data, a.fps, a.episode, a.min_visible
    )
    files = export_files(trajs, task, a.format, source)
    if "" in files:
        atomic_write_bytes(out, files[""])
    else:  # a folder: built beside the output, renamed into place when complete
        tmp = out.with_name(f".{out.name}.partial-{os.getpid()}")
        try:
            for rel, data in files.items():
                atomic_write_bytes(tmp / rel, data)
            os.replace(tmp, out)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    steps = sum(len(t) for t in trajs)
    what = f"{steps} state-action steps, task {task.name}, {source}"
    print(f"wrote {len(trajs)} trajectories ({what}) to {out}")
    return 0
