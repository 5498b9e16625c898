"""``sanet evaluate MODEL DATA``: per-head accuracy and confusion matrices of a trained model."""

from __future__ import annotations

import argparse

from sanet.cli.common import out_dir


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model directory (RUN/model from sanet train)")
    p.add_argument("data", help="data set directory")
    p.add_argument("--out", type=out_dir, help="write evaluation.json and confusion.png here")


def run(a: argparse.Namespace) -> int:
    from sanet.training.api import evaluate_model

    res = evaluate_model(a.model, a.data, a.out)
    print(f"{res['samples']} samples")
    for h, acc in res["accuracy"].items():
        print(f"  {h:>7}: {100 * acc:6.2f}%")
    return 0
