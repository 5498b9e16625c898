"""``sanet cv DATA --folds 5 --out DIR``: stratified k-fold cross-validation split by episode."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sanet.cli.common import add_run_arguments, run_config_from_args


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", help="data set directory")
    p.add_argument("--folds", type=int, default=5)
    p.add_argument(
        "--out", required=True, help="output directory: fold*/, cv.json, report.md, confusion.png"
    )
    p.add_argument(
        "--only-folds", type=int, nargs="+", help="run only these folds of the same split"
    )
    add_run_arguments(p)


def run(a: argparse.Namespace) -> int:
    from sanet.data.format import RecordingSet
    from sanet.training.cv import cross_validate
    from sanet.training.report import write_cv_outputs

    run_cfg = run_config_from_args(a)
    progress = not a.no_progress
    cross_validate(a.data, run_cfg, a.out, a.folds, progress=progress, only_folds=a.only_folds)
    cv = json.loads((Path(a.out) / "cv.json").read_text())
    report = write_cv_outputs(cv, RecordingSet(a.data).task, a.out)
    print(report.read_text())
    return 0
