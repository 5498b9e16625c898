"""The ``sanet`` command: thin subcommands over library functions.

Each subcommand lives in its own module with ``add_arguments(parser)`` and
``run(args) -> int``; this table is the one place that lists them.

One error path for all of them (:func:`main`):

* a bad argument is refused by argparse while parsing (the types in
  :mod:`sanet.cli.common`): usage, one line naming the flag, exit 2 (``main`` returns
  the code rather than raising ``SystemExit``, for scripts and tests);
* an expected failure (bad data, bad checkpoint, an output folder that may not be
  written: ``ValueError`` incl. ``DataFormatError``, ``OSError`` incl. missing files)
  prints one line ``sanet CMD: error: ...`` that names the file, field or flag, exit 2;
* an interruption (Ctrl-C, SIGTERM, SIGHUP) prints one line, exit ``128 + signal``;
  what was complete stays on disk, and commands with ``--resume`` continue from it;
* anything else is a bug: the traceback, a line saying so, exit 1.

``SANET_DEBUG=1`` shows the traceback of an expected failure too.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import os
import signal
import sys
import threading
import traceback
import warnings

# subcommand -> (module, one-line help); modules are imported only when used
COMMANDS: dict[str, tuple[str, str]] = {
    "generate": ("sanet.cli.generate", "generate a simulated RGB-D data set"),
    "merge": ("sanet.cli.merge", "generation shards in separate folders as one data set"),
    "inspect": ("sanet.cli.inspect", "summarise a data set and draw a contact sheet"),
    "train": ("sanet.cli.train", "train SA-Net on a data set"),
    "cv": ("sanet.cli.cv", "stratified k-fold cross-validation, split by episode"),
    "evaluate": ("sanet.cli.evaluate", "accuracy of a trained model on a data set"),
    "predict": ("sanet.cli.predict", "per-frame predictions with class probabilities"),
    "reproduce": ("sanet.cli.reproduce", "the paper's evaluation (Tables 2-5) on simulated data"),
    "detector": ("sanet.cli.detector", "train and evaluate expert detectors"),
    "import": ("sanet.cli.importer", "import a ROS 1/ROS 2 bag or MCAP recording as a data set"),
    "export": ("sanet.cli.export", "state-action trajectories as JSONL, LeRobot parquet or NumPy"),
    "stream": ("sanet.cli.stream", "the streaming runtime on a recorded source, to JSONL/video"),
    "ros2": ("sanet.cli.ros2", "the ROS 2 recognition node and an episode replayer"),
    "lfo": ("sanet.cli.lfo", "inverse RL on recognised trajectories; penetrating the patrol"),
}

# expected failures: the message is for the user, the traceback would only hide it
EXPECTED = (ValueError, OSError, MemoryError)
EXIT_ERROR, EXIT_BUG = 2, 1
MAX_MESSAGE = 800  # characters of an error line


class Interrupted(KeyboardInterrupt):
    """Raised in the main thread by a termination signal, so ``finally`` blocks clean up."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


_received: list[int] = []  # signals seen by this process (Lightning turns them into SystemExit)


def _on_signal(signum: int, frame: object) -> None:
    _received.append(signum)
    raise Interrupted(signum)


STOP_SIGNALS = tuple(
    s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)) if s is not None
)


def _install_signal_handlers() -> dict[int, object]:
    """SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted`; returns the handlers replaced.

    Only the main thread may set handlers (``main`` called from another thread keeps them).
    """
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {sig: signal.signal(sig, _on_signal) for sig in STOP_SIGNALS}


def _format_warning(message, category, filename, lineno, line=None) -> str:
    from sanet.data.format import DataWarning

    if issubclass(category, DataWarning):  # about the user's data: one line, no source line
        return f"sanet: warning: {message}\n"
    return _default_format(message, category, filename, lineno, line)


_default_format = warnings.formatwarning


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


def _interrupted(command: str, args: argparse.Namespace, signum: int) -> int:
    hint = (
        "; what was complete is kept: rerun with --resume to continue"
        if hasattr(args, "resume")
        else ""
    )
    print(f"sanet {command}: interrupted ({signal.Signals(signum).name}){hint}", file=sys.stderr)
    return 128 + signum


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        args = build_parser(argv).parse_args(argv)
    except SystemExit as e:  # a bad argument (usage and message printed), or --help
        return e.code if isinstance(e.code, int) else EXIT_ERROR
    cmd = args.command
    _received.clear()
    previous = _install_signal_handlers()
    warnings.formatwarning = _format_warning
    try:
        module = importlib.import_module(COMMANDS[cmd][0])
        return int(module.run(args) or 0)
    except KeyboardInterrupt as e:
        return _interrupted(cmd, args, getattr(e, "signum", signal.SIGINT))
    except SystemExit:
        if _received:  # Lightning stops on a signal with sys.exit / SIGTERMException
            return _interrupted(cmd, args, _received[0])
        raise
    except EXPECTED as e:
        if os.environ.get("SANET_DEBUG"):
            traceback.print_exc()
        message = str(e) if os.environ.get("SANET_DEBUG") else _describe(e)
    except Exception:
        traceback.print_exc()
        print(
            f"sanet {cmd}: internal error: this is a bug in sanet, not a problem with your input; "
            "please report it with the command line and the traceback above",
            file=sys.stderr,
        )
        return EXIT_BUG
    finally:
        warnings.formatwarning = _default_format
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    # printed once the failed call's frames are gone: a progress bar they held is closed (and
    # ends its line) when they are freed, so the message gets a line of its own
    gc.collect()
    print(f"sanet {cmd}: error: {message}", file=sys.stderr)
    return EXIT_ERROR


def _describe(e: BaseException) -> str:
    """One line for an expected failure."""
    if isinstance(e, MemoryError):
        return "out of memory" + (f" ({e})" if str(e) else "")
    text = str(e) or type(e).__name__
    if isinstance(e, OSError) and e.filename and str(e.filename) not in text:
        text = f"{e.filename}: {text}"
    text = " ".join(text.split())
    if len(text) > MAX_MESSAGE:  # e.g. torch's list of every mismatching tensor
        text = text[: MAX_MESSAGE - 50] + " ... (SANET_DEBUG=1 shows all of it)"
    return text


if __name__ == "__main__":
    raise SystemExit(main())
