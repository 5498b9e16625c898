"""``sanet cv DATA --folds 5 --out DIR``: stratified k-fold cross-validation (split by episode,
by frame as in the paper, leave one vantage point or hallway appearance out)."""

from __future__ import annotations

import argparse

from sanet.cli.common import add_run_arguments, run_config_from_args
from sanet.decoding import DECODE_MODES
from sanet.training.cv import SPLITS


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", help="data set directory")
    p.add_argument("--folds", type=int, default=5, help="folds of the episode and frame splits")
    p.add_argument(
        "--split",
        choices=SPLITS,
        default="episode",
        help="episode (default), frame (the paper's protocol), vantage or appearance "
        "(leave one out: one fold per value)",
    )
    p.add_argument(
        "--out", required=True, help="output directory: fold*/, cv.json, report.md, confusion.png"
    )
    p.add_argument(
        "--only-folds",
        type=int,
        nargs="+",
        help="run only these folds of the same split (results accumulate in --out)",
    )
    p.add_argument(
        "--decode",
        nargs="+",
        choices=DECODE_MODES,
        default=["viterbi", "online"],
        help="sequence-decoded rows to report besides the raw one (default viterbi online)",
    )
    add_run_arguments(p)


def run(a: argparse.Namespace) -> int:
    import json

    from sanet.data.format import RecordingSet
    from sanet.training.cv import cross_validate
    from sanet.training.report import write_cv_outputs

    run_cfg = run_config_from_args(a)
    decode = [m for m in a.decode if m != "none"]
    res = cross_validate(a.data, run_cfg, a.out, a.folds, progress=not a.no_progress,
                         only_folds=a.only_folds, split=a.split, decode=decode)  # fmt: skip
    cv = json.loads(res.path.read_text())
    report = write_cv_outputs(cv, RecordingSet(a.data).task, a.out)
    print(report.read_text())
    return 0
