"""``sanet reproduce [--quick] --out DIR``: the paper's Tables 2-5 on simulated data, one report."""

from __future__ import annotations

import argparse
import dataclasses

from sanet.cli.common import int_at_least, out_dir


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out",
        type=out_dir,
        required=True,
        help="output directory (resumable: finished steps are kept)",
    )
    p.add_argument(
        "--quick", action="store_true", help="tiny sizes (minutes; for CI and smoke tests)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, help="typical patrol episodes (default 40; quick 6)")
    p.add_argument("--frames", type=int, help="frames per episode (default 50; quick 40)")
    p.add_argument("--fps", type=float, help="frame rate of the generated sets (default 3 Hz)")
    p.add_argument("--folds", type=int, help="cross-validation folds (default 5; quick 3)")
    p.add_argument(
        "--ablation-folds",
        type=int,
        help="run the ablations on the first N folds only (default 2; quick 2)",
    )
    p.add_argument(
        "--epochs",
        type=int_at_least(1),
        help="the paper's network: most epochs per training, early stopping may end it sooner "
        "(default 40; quick 1)",
    )
    p.add_argument(
        "--plus-epochs",
        type=int_at_least(1),
        help="sanet+: epochs per training, the last one kept (default 14, the main job's; quick 1)",
    )
    p.add_argument(
        "--budget-min",
        type=float,
        help="wall-clock minutes per training (default 3.5: the epochs are planned to fit)",
    )
    p.add_argument("--manipulation-episodes", type=int, help="0 skips the manipulation task")
    p.add_argument("--workers", type=int_at_least(1), default=2, help="generator worker processes")
    p.add_argument(
        "--jobs",
        type=int_at_least(1),
        default=1,
        help="steps run at once in separate processes, one thread each (e.g. 2 on 2 cores)",
    )
    p.add_argument("--progress", action="store_true", help="show progress bars")


def run(a: argparse.Namespace) -> int:
    from sanet.experiments.reproduce import ReproduceConfig, Reproduction

    cfg = ReproduceConfig.quick(a.seed) if a.quick else ReproduceConfig(seed=a.seed)
    over = {
        "patrol_episodes": a.episodes,
        "frames": a.frames,
        "folds": a.folds,
        "epochs": a.epochs,
        "plus_epochs": a.plus_epochs,
        "budget_min": a.budget_min,
        "fps": a.fps,
        "ablation_folds": a.ablation_folds,
        "manipulation_episodes": a.manipulation_episodes,
        "workers": a.workers,
    }
    cfg = dataclasses.replace(cfg, **{k: v for k, v in over.items() if v is not None})
    if a.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {a.jobs}")
    report = Reproduction(a.out, cfg, progress=a.progress).run_all(jobs=a.jobs)
    print(report.read_text())
    print(f"report: {report}")
    return 0
