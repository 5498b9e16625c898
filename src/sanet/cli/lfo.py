"""``sanet lfo penetrate``: learn the patrol by IRL from recognised frames, then penetrate it."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="lfo_command", metavar="ACTION", required=True)
    e = sub.add_parser(
        "penetrate",
        help="the paper's downstream experiment (Section 4.6): observe, learn by IRL, penetrate",
    )
    e.add_argument(
        "--recognizer",
        action="append",
        nargs="+",
        required=True,
        metavar="NAME [MODEL]",
        help="gt, centroid or 'sanet MODEL_DIR'; repeat to run several into the same --out",
    )
    e.add_argument("--out", required=True, help="output folder (reused by later calls)")
    e.add_argument("--runs", type=int, default=30, help="runs in all (default 30)")
    e.add_argument("--sets", type=int, default=3, help="sets the runs are split into (default 3)")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--observe-seconds", type=float, default=150.0, help="observation per run")
    e.add_argument("--vantage", default="west_end", help="the attacker's vantage point")
    e.add_argument("--detector", default="mog2", help="detector for the sanet recognizer")
    e.add_argument("--batch-irl", action="store_true", help="batch instead of online IRL")
    e.add_argument("--workers", type=int, default=2, help="rendering processes")
    e.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    e.add_argument("--progress", action="store_true")


def parse_recognizers(items: list[list[str]]) -> list[tuple[str, str | None]]:
    out: list[tuple[str, str | None]] = []
    for item in items:
        name, rest = item[0], item[1:]
        if name == "sanet" and len(rest) != 1:
            raise ValueError("--recognizer sanet needs exactly one MODEL folder")
        if name != "sanet" and rest:
            raise ValueError(f"--recognizer {name} takes no argument, got {rest}")
        out.append((name, rest[0] if rest else None))
    return out


def run(a: argparse.Namespace) -> int:
    import torch

    from sanet.experiments.penetrate import PenetrationConfig, run_penetration
    from sanet.lfo.game import GameConfig
    from sanet.sim.patrol import VANTAGES

    torch.set_num_threads(max(1, a.threads))
    recognizers = parse_recognizers(a.recognizer)
    if a.vantage not in VANTAGES:
        raise ValueError(f"unknown vantage {a.vantage!r}; known: {', '.join(VANTAGES)}")
    game = GameConfig(start=VANTAGES[a.vantage].cell)
    cfg = PenetrationConfig(
        runs=a.runs,
        sets=a.sets,
        seed=a.seed,
        vantage=a.vantage,
        observe_seconds=a.observe_seconds,
        detector=a.detector,
        online=not a.batch_irl,
        game=game,
    )
    res = run_penetration(a.out, recognizers, cfg, workers=a.workers, progress=a.progress)
    for name, r in res["recognizers"].items():
        s = r["success"]
        print(f"{name}: success {s['mean']:.1f} ± {s['std']:.1f} %")
    s = res["random"]["success"]
    print(f"random start: success {s['mean']:.1f} ± {s['std']:.1f} %")
    print(f"report: {a.out}/report.md")
    return 0
