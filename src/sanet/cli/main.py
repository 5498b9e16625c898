"""The ``sanet`` command: thin subcommands over library functions.

Each subcommand lives in its own module with ``add_arguments(parser)`` and
``run(args) -> int``; this table is the one place that lists them.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# subcommand -> (module, one-line help); modules are imported only when used
COMMANDS: dict[str, tuple[str, str]] = {
    "generate": ("sanet.cli.generate", "generate a simulated RGB-D data set"),
    "inspect": ("sanet.cli.inspect", "summarise a data set and draw a contact sheet"),
    "train": ("sanet.cli.train", "train SA-Net on a data set"),
    "cv": ("sanet.cli.cv", "stratified k-fold cross-validation, split by episode"),
    "evaluate": ("sanet.cli.evaluate", "accuracy of a trained model on a data set"),
    "predict": ("sanet.cli.predict", "per-frame predictions with class probabilities"),
    "reproduce": ("sanet.cli.reproduce", "the paper's evaluation (Tables 2-5) on simulated data"),
    "detector": ("sanet.cli.detector", "train and evaluate expert detectors"),
    "lfo": ("sanet.cli.lfo", "inverse RL on recognised trajectories; penetrating the patrol"),
}


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sanet", description="SA-Net state-action recognition from RGB-D"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    wanted = None
    if argv:
        wanted = next((a for a in argv if not a.startswith("-")), None)
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if wanted is None or wanted == name:  # import only the module that runs
            importlib.import_module(module).add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(argv).parse_args(argv)
    module = importlib.import_module(COMMANDS[args.command][0])
    try:
        return int(module.run(args) or 0)
    except (ValueError, FileExistsError, FileNotFoundError) as e:
        print(f"sanet {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
