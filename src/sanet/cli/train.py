"""``sanet train DATA --out DIR``: train SA-Net on a whole data set."""

from __future__ import annotations

import argparse

from sanet.cli.common import add_run_arguments, out_dir, run_config_from_args


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", help="data set directory (as written by sanet generate)")
    p.add_argument(
        "--out", type=out_dir, required=True, help="run directory: checkpoints/, logs/, model/"
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in OUT from checkpoints/last.ckpt (same data and settings)",
    )
    p.add_argument(
        "--force", action="store_true", help="replace an earlier run in OUT (its files are deleted)"
    )
    add_run_arguments(p)


def run(a: argparse.Namespace) -> int:
    from sanet.training.api import train_dataset
    from sanet.training.outdir import run_dir, run_identity

    cfg = run_config_from_args(a)
    with run_dir(a.out, run_identity("train", a.data, cfg), resume=a.resume, force=a.force):
        res = train_dataset(a.data, cfg, a.out, resume=a.resume, progress=not a.no_progress)
    if not res.primary:  # another process of a data-parallel training: rank 0 reports
        return 0
    score = f"{100 * res.best_score:.2f}%" if res.best_score is not None else "n/a"
    print(
        f"trained {res.epochs_run} epochs; best validation mean accuracy {score}; model: {res.model_dir}"
    )
    return 0
