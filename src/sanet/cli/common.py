"""Arguments shared by the subcommands: checked argument types, and the training arguments
mapped onto a RunConfig.

The types reject a bad value while the arguments are parsed, so the message names the flag
(``sanet train: error: argument --threads: expected an integer >= 0, got '-2'``, exit 2)
before any work is done.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path

from sanet.training.config import ABLATIONS, RunConfig


def int_at_least(lo: int) -> Callable[[str], int]:
    """An argparse type: an integer ``>= lo``."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {text!r}")
        return v

    parse.__name__ = f"integer >= {lo}"
    return parse


def number_in(lo: float, hi: float, hi_open: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite number in ``[lo, hi]`` (``[lo, hi)`` with ``hi_open``)."""
    interval = f"[{lo:g}, {hi:g}{')' if hi_open else ']'}"

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not (math.isfinite(v) and lo <= v and (v < hi if hi_open else v <= hi)):
            raise argparse.ArgumentTypeError(f"expected a number in {interval}, got {text!r}")
        return v

    parse.__name__ = f"number in {interval}"
    return parse


def positive_number(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


def out_dir(text: str) -> str:
    """An argparse type: a directory to write into (it may not exist yet, but is no file)."""
    p = Path(text)
    if p.exists() and not p.is_dir():
        raise argparse.ArgumentTypeError(f"{text} exists and is not a directory")
    return text


def out_file(text: str) -> str:
    """An argparse type: a file to write (it may exist and will be replaced, but is no folder)."""
    p = Path(text)
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a directory; expected a file name")
    if text.endswith(("/", "\\")):
        raise argparse.ArgumentTypeError(f"{text} names a directory; expected a file name")
    return text


# Input sizes: "paper" is the model's default (frame 240x320, crops 100x150 as H x W);
# "quick" halves both, about 4.5x faster to train on a 2-core CPU.
SIZES = {"paper": ((240, 320), (100, 150)), "quick": ((120, 160), (50, 75))}


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("model and training")
    g.add_argument(
        "--size", choices=sorted(SIZES), default="paper", help="input sizes preset (default: paper)"
    )
    g.add_argument(
        "--ablation", choices=sorted(ABLATIONS), help="one of the paper's four ablations"
    )
    g.add_argument(
        "--boxes",
        default="gt",
        help="crop boxes: gt, mog2 or a trained detector folder (default gt)",
    )
    g.add_argument("--epochs", type=int_at_least(1), default=8)
    g.add_argument("--batch-size", type=int_at_least(1), default=32)
    g.add_argument("--lr", type=positive_number, default=2e-3)
    g.add_argument("--class-weights", choices=["none", "inverse"], default="none")
    g.add_argument(
        "--patience",
        type=int_at_least(0),
        default=3,
        help="early-stopping patience in epochs (0: off)",
    )
    g.add_argument("--val-fraction", type=number_in(0.0, 1.0, hi_open=True), default=0.15)
    g.add_argument("--no-augment", action="store_true")
    g.add_argument("--seed", type=int_at_least(0), default=0)
    g.add_argument(
        "--threads", type=int_at_least(0), default=0, help="torch threads (0: torch default)"
    )
    g.add_argument("--accelerator", default="auto", help="Lightning accelerator: cpu, gpu, auto")
    g.add_argument("--devices", default="auto", help="Lightning devices, e.g. 4")
    g.add_argument("--strategy", default="auto", help="Lightning strategy, e.g. ddp")
    g.add_argument("--num-nodes", type=int_at_least(1), default=1)
    g.add_argument("--no-progress", action="store_true")


def run_config_from_args(a: argparse.Namespace) -> RunConfig:
    frame, crop = SIZES[a.size]
    devices = int(a.devices) if str(a.devices).isdigit() else a.devices
    return RunConfig.make(
        frame_size=frame, crop_size=crop, ablation=a.ablation, boxes=a.boxes, epochs=a.epochs, batch_size=a.batch_size,
        lr=a.lr, class_weights=a.class_weights, patience=a.patience, val_fraction=a.val_fraction,
        augment=not a.no_augment, seed=a.seed, threads=a.threads, accelerator=a.accelerator,
        devices=devices, strategy=a.strategy, num_nodes=a.num_nodes,
    )  # fmt: skip
