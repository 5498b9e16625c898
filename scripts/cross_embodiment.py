"""The table of scripts/cross_embodiment.sh: live results per model and body.

    python scripts/cross_embodiment.py OUT

Reads ``OUT/live/*/live.json`` (``sanet evaluate --live``); the folds of the model trained
on both bodies are averaged (mean over the folds, each fold's held-out episodes of the body).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HEADS = ("X", "Y", "theta", "action")


def row(results: list[dict]) -> str:
    found = np.mean([r["recall"] for r in results]) * 100
    false = np.mean([r["false_per_100_frames"] for r in results])
    acc = [np.mean([r["decoded"][h]["accuracy"] for r in results]) * 100 for h in HEADS]
    bal = [np.mean([r["decoded"][h]["balanced"] for r in results]) * 100 for h in HEADS]
    frames = sum(r["robot_frames"] for r in results)
    return (
        f"{frames} | {found:.2f} | {false:.2f} | "
        + " / ".join(f"{a:.2f}" for a in acc)
        + " | "
        + " / ".join(f"{b:.1f}" for b in bal)
    )


def main(out: Path) -> None:
    live = out / "live"
    print(
        "| model | body | robot-frames | found % | false / 100 frames | decoded X / Y / θ / action | balanced |"
    )
    print("|---|---|---|---|---|---|---|")
    for body in ("turtlebot", "pioneer"):
        folds = [json.loads(p.read_text()) for p in sorted(live.glob(f"fold*-{body}/live.json"))]
        if folds:
            print(f"| both bodies ({len(folds)} folds) | {body} | {row(folds)} |")
        single = live / f"turtlebot_model-{body}" / "live.json"
        if single.exists():
            print(f"| TurtleBot only | {body} | {row([json.loads(single.read_text())])} |")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "runs/mixed"))
