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

from sanet.data.format import RecordingSet
from sanet.model.config import ARCHS, PlusConfig
from sanet.training.config import (
    ABLATIONS,
    CLASS_WEIGHTS,
    DEFAULT_ARCH,
    SANET_PLUS_EMA_DECAY,
    SIZES,
    RunConfig,
    TrainConfig,
)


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


def head_list(text: str) -> tuple[str, ...]:
    """``"X,Y,theta"`` -> ``("X", "Y", "theta")``; ``""`` -> ``()``."""
    heads = tuple(h.strip() for h in text.split(",") if h.strip())
    if len(set(heads)) != len(heads):
        raise argparse.ArgumentTypeError(f"a head is named twice in {text!r}")
    return heads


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


DEFAULTS = TrainConfig()  # the CLI's defaults are the library's


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("model and training")
    g.add_argument(
        "--arch",
        choices=ARCHS,
        default=DEFAULT_ARCH,
        help="sanet+ (default): the paper's streams with calibrated geometry, foreground and "
        "motion inputs; paper: the network exactly as the paper describes it",
    )
    g.add_argument(
        "--plus",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a sanet+ setting (e.g. motion=false); repeatable",
    )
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
    d = DEFAULTS
    g.add_argument(
        "--epochs",
        type=int_at_least(1),
        default=d.epochs,
        help=f"maximum epochs (default {d.epochs})",
    )
    g.add_argument(
        "--budget-min",
        type=positive_number,
        default=d.budget_min,
        help="wall-clock budget per training in minutes: plans the epochs after the first one",
    )
    g.add_argument("--batch-size", type=int_at_least(1), default=d.batch_size)
    g.add_argument("--lr", type=positive_number, default=d.lr)
    g.add_argument("--class-weights", choices=CLASS_WEIGHTS, default=d.class_weights)
    g.add_argument(
        "--logit-adjust",
        type=head_list,
        default=",".join(d.logit_adjust),
        metavar="HEADS",
        help="comma-separated heads trained with the logit-adjusted loss (their class prior "
        "offsets the logits inside the loss; the decoder then divides none out); '' for none",
    )
    g.add_argument(
        "--patience",
        type=int_at_least(0),
        default=d.patience,
        help=f"early-stopping patience in epochs (0: off; default {d.patience})",
    )
    g.add_argument("--val-fraction", type=number_in(0.0, 1.0, hi_open=True), default=d.val_fraction)
    g.add_argument(
        "--ema-decay",
        type=number_in(0.0, 1.0, hi_open=True),
        default=None,
        help="per-step decay of a moving average of the weights, kept as the model "
        f"(0: off; default {SANET_PLUS_EMA_DECAY:g} for sanet+, 0 for the paper's network)",
    )
    g.add_argument("--no-augment", action="store_true")
    g.add_argument(
        "--memory-mapped",
        action="store_true",
        help="read the sample cache from disk while training instead of loading it into RAM "
        "(a cache larger than memory, or several trainings at once)",
    )
    g.add_argument("--seed", type=int_at_least(0), default=d.seed)
    g.add_argument(
        "--threads", type=int_at_least(0), default=d.threads, help="torch threads (0: one per core)"
    )
    g.add_argument(
        "--precision",
        default=d.precision,
        help="auto (bf16 where the CPU/GPU has it, else fp32), 32-true, bf16-mixed, ...",
    )
    g.add_argument("--accelerator", default=d.accelerator, help="Lightning accelerator: cpu, gpu")
    g.add_argument("--devices", default=d.devices, help="Lightning devices, e.g. 4")
    g.add_argument("--strategy", default=d.strategy, help="Lightning strategy, e.g. ddp")
    g.add_argument("--num-nodes", type=int_at_least(1), default=d.num_nodes)
    g.add_argument("--no-progress", action="store_true")


def key_value(item: str, flag: str) -> tuple[str, str]:
    """``KEY=VALUE`` -> ``(KEY, VALUE)``; a clear error naming ``flag`` otherwise."""
    key, sep, value = item.partition("=")
    if not sep or not key:
        raise ValueError(f"{flag} {item!r}: expected KEY=VALUE")
    return key, value


def plus_settings(items: list[str]) -> dict[str, object]:
    """``KEY=VALUE`` strings -> PlusConfig overrides, typed like the field's default."""
    defaults = PlusConfig()
    out: dict[str, object] = {}
    for item in items:
        key, value = key_value(item, "--plus")
        if not hasattr(defaults, key):
            known = ", ".join(PlusConfig.__dataclass_fields__)
            raise ValueError(f"--plus {item!r}: expected KEY=VALUE with KEY one of {known}")
        kind = type(getattr(defaults, key))
        if kind is bool:
            if value.lower() not in ("true", "false", "1", "0"):
                raise ValueError(f"--plus {key}: expected true or false, got {value!r}")
            out[key] = value.lower() in ("true", "1")
        else:
            try:
                out[key] = kind(value)
            except ValueError:
                raise ValueError(
                    f"--plus {key}: expected a {kind.__name__}, got {value!r}"
                ) from None
    return out


def run_config_from_args(a: argparse.Namespace) -> RunConfig:
    """The run config of ``sanet train``/``cv``'s flags, sized for the data set's robot."""
    devices = int(a.devices) if str(a.devices).isdigit() else a.devices
    robot = None
    if (Path(a.data) / "meta.json").is_file():  # else the training's own check says why
        robot = RecordingSet(a.data).robot
    return RunConfig.make(
        size=a.size,
        arch=a.arch,
        plus=plus_settings(a.plus) if a.plus else None,
        robot=robot,
        ablation=a.ablation,
        boxes=a.boxes,
        epochs=a.epochs,
        budget_min=a.budget_min,
        batch_size=a.batch_size,
        lr=a.lr,
        class_weights=a.class_weights,
        logit_adjust=a.logit_adjust,
        patience=a.patience,
        val_fraction=a.val_fraction,
        ema_decay=a.ema_decay,
        augment=not a.no_augment,
        in_memory=not a.memory_mapped,
        seed=a.seed,
        threads=a.threads,
        precision=a.precision,
        accelerator=a.accelerator,
        devices=devices,
        strategy=a.strategy,
        num_nodes=a.num_nodes,
    )
