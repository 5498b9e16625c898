"""``sanet cv DATA --folds 5 --out DIR``: stratified k-fold cross-validation (split by episode,
by frame as in the paper, leave one vantage point or hallway appearance out)."""

from __future__ import annotations

import argparse

from sanet.cli.common import add_run_arguments, int_at_least, out_dir, run_config_from_args
from sanet.decoding import DECODE_MODES
from sanet.training.cv import SPLITS


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", help="data set directory")
    p.add_argument(
        "--folds", type=int_at_least(2), default=5, help="folds of the episode and frame splits"
    )
    p.add_argument(
        "--split",
        choices=SPLITS,
        default="episode",
        help="episode (default), frame (the paper's protocol), vantage or appearance "
        "(leave one out: one fold per value)",
    )
    p.add_argument(
        "--out",
        type=out_dir,
        required=True,
        help="output directory: fold*/, cv.json, report.md, confusion.png, curves.png",
    )
    p.add_argument(
        "--only-folds",
        type=int_at_least(0),
        nargs="+",
        help="run only these folds of the same split (into a new OUT or this CV's own OUT; "
        "results accumulate there)",
    )
    p.add_argument(
        "--decode",
        nargs="+",
        choices=DECODE_MODES,
        default=list(DECODE_MODES[1:]),
        help="sequence-decoded rows to report besides the raw one (default: "
        f"{' '.join(DECODE_MODES[1:])})",
    )
    p.add_argument(
        "--live-detector",
        default="mog2",
        help="the live rows' detector: each fold's held-out episodes streamed through the "
        "runtime as `sanet stream` runs them and scored end to end (default mog2; 'none': "
        "no live rows)",
    )
    p.add_argument(
        "--resume", action="store_true", help="run the folds of the CV in OUT that are not finished"
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an earlier CV in OUT, or redo folds it has finished",
    )
    add_run_arguments(p)


def run(a: argparse.Namespace) -> int:
    import functools
    import json

    from sanet.data.format import RecordingSet
    from sanet.experiments.baselines import centroid_reference
    from sanet.training.cv import cross_validate
    from sanet.training.live import LiveConfig
    from sanet.training.outdir import finished_folds, run_dir, run_identity
    from sanet.training.report import write_cv_outputs

    if a.split in ("episode", "frame"):
        bad = sorted(f for f in a.only_folds or [] if f >= a.folds)
        if bad:
            raise ValueError(
                f"--only-folds {bad[0]}: folds are numbered 0..{a.folds - 1} (--folds {a.folds})"
            )
    run_cfg = run_config_from_args(a)
    ident = run_identity("cv", a.data, run_cfg, folds=a.folds)
    ident["split"] = a.split
    only = sorted(set(a.only_folds)) if a.only_folds else None
    done = [] if a.force else finished_folds(a.out)
    redo = sorted(set(only or []) & set(done))
    if redo:  # checked first: a typo must not cost a finished fold (nor claim the folder)
        raise FileExistsError(
            f"{a.out}: fold(s) {', '.join(map(str, redo))} already finished; pass --force to redo "
            "them, or name other folds"
        )
    decode = [m for m in a.decode if m != "none"]
    with run_dir(a.out, ident, resume=a.resume or a.only_folds is not None, force=a.force):
        if a.resume and done:
            todo = [f for f in range(a.folds) if f not in done]
            print(f"resuming: folds {', '.join(map(str, done))} finished, running {todo or 'none'}")
        res = cross_validate(
            a.data,
            run_cfg,
            a.out,
            a.folds,
            progress=not a.no_progress,
            only_folds=only,
            split=a.split,
            decode=decode,
            live=None if a.live_detector == "none" else LiveConfig(detector=a.live_detector),
            live_reference=functools.partial(centroid_reference, a.data),
        )
    cv = json.loads(res.path.read_text())
    report = write_cv_outputs(cv, RecordingSet(a.data).task, a.out)
    print(report.read_text())
    return 0
