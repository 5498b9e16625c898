"""Arguments shared by the training subcommands, mapped onto a RunConfig."""

from __future__ import annotations

import argparse

from sanet.training.config import ABLATIONS, RunConfig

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
    g.add_argument("--epochs", type=int, default=8)
    g.add_argument("--batch-size", type=int, default=32)
    g.add_argument("--lr", type=float, default=2e-3)
    g.add_argument("--class-weights", choices=["none", "inverse"], default="none")
    g.add_argument(
        "--patience", type=int, default=3, help="early-stopping patience in epochs (0: off)"
    )
    g.add_argument("--val-fraction", type=float, default=0.15)
    g.add_argument("--no-augment", action="store_true")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--threads", type=int, default=0, help="torch threads (0: torch default)")
    g.add_argument("--accelerator", default="auto", help="Lightning accelerator: cpu, gpu, auto")
    g.add_argument("--devices", default="auto", help="Lightning devices, e.g. 4")
    g.add_argument("--strategy", default="auto", help="Lightning strategy, e.g. ddp")
    g.add_argument("--num-nodes", type=int, default=1)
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
