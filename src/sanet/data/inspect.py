"""A person's look at a data set: a text summary and a contact sheet of frames with labels."""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from sanet.data.format import RecordingSet, atomic_write_bytes, encode_png

COLOURS = ((255, 80, 40), (40, 200, 255), (120, 255, 60), (255, 220, 0))


def summarize(root: str | os.PathLike) -> dict[str, Any]:
    """Counts of a data set: episodes, frames, labelled rows, and a histogram per head."""
    rs = RecordingSet(root)
    task = rs.task
    names = {"theta": task.orientations, "action": task.actions}
    hist: dict[str, Counter] = {h: Counter() for h in task.heads}
    vantages: Counter = Counter()
    scenarios: Counter = Counter()
    frames = rows = visible = 0
    for ep in rs.episodes():
        frames += ep.num_frames
        vantages[ep.camera.vantage or "?"] += 1
        scenarios[ep.info.get("scenario", "?")] += 1
        lab = ep.labels
        rows += len(lab["frame"])
        seen = lab["visible"] > 0
        visible += int(seen.sum())
        for h in task.heads:
            for v in lab[h][seen]:
                key = names[h][v] if h in names and v >= 0 else int(v)
                if (
                    h.startswith("d") and v >= 0
                ):  # relative offsets: report the offset, not the class
                    key = int(v) - (task.head_sizes()[h] + 1) // 2 + 1
                hist[h][key] += 1
    return {
        "task": task.name,
        "episodes": len(rs),
        "frames": frames,
        "label_rows": rows,
        "visible_rows": visible,
        "vantages": dict(vantages),
        "scenarios": dict(scenarios),
        "histograms": {
            h: dict(sorted(c.items(), key=_class_order(task, h))) for h, c in hist.items()
        },
        "seed": rs.meta.get("seed"),
    }


def _class_order(task, head: str):
    """Sort key: named classes in class-index order, numbered ones numerically."""
    names = {"theta": task.orientations, "action": task.actions}.get(head)
    return (lambda kv: names.index(kv[0])) if names else (lambda kv: kv[0])


def format_summary(s: dict[str, Any]) -> str:
    lines = [
        f"task {s['task']}: {s['episodes']} episodes, {s['frames']} frames, {s['label_rows']} label rows "
        f"({s['visible_rows']} with the expert visible); seed {s['seed']}",
        "vantage points: " + ", ".join(f"{k} x{v}" for k, v in sorted(s["vantages"].items())),
        "scenarios: " + ", ".join(f"{k} x{v}" for k, v in sorted(s["scenarios"].items())),
        "class histograms (visible rows):",
    ]
    for h, c in s["histograms"].items():
        lines.append(f"  {h:>7}: " + "  ".join(f"{k}:{v}" for k, v in c.items()))
    return "\n".join(lines)


def contact_sheet(
    root: str | os.PathLike,
    path: str | os.PathLike,
    n: int = 12,
    cols: int = 4,
    seed: int = 0,
    tile_width: int = 320,
) -> Path:
    """A PNG grid of ``n`` frames drawn across episodes, with each expert's box and labels."""
    rs = RecordingSet(root)
    task = rs.task
    eps = rs.episodes()
    if not eps:
        raise ValueError(f"{root}: the data set has no complete episode to draw")
    rng = np.random.default_rng(seed)
    tiles = []
    for k in range(n):
        ep = eps[k % len(eps)]
        f = int(rng.integers(0, ep.num_frames))
        rgb = ep.rgb(f).copy()
        depth = ep.depth_mm(f)
        for e in range(ep.num_experts):
            r = ep.rows(e)
            j = int(np.searchsorted(r["frame"], f))
            if j >= len(r["frame"]) or r["x1"][j] < 0:
                continue
            c = COLOURS[e % len(COLOURS)]
            cv2.rectangle(
                rgb,
                (int(r["x1"][j]), int(r["y1"][j])),
                (int(r["x2"][j]) - 1, int(r["y2"][j]) - 1),
                c,
                1,
            )
            cell = ",".join(str(int(r[a.upper()][j])) for a in task.axes)
            text = f"{cell} {task.orientations[r['theta'][j]]} {task.actions[r['action'][j]]}"
            org = (int(r["x1"][j]), max(10, int(r["y1"][j]) - 3))
            cv2.putText(rgb, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.35, c, 1, cv2.LINE_AA)
        d = np.clip(
            depth.astype(np.float32) / (ep.camera.depth_range[1] * 1000) * 255, 0, 255
        ).astype(np.uint8)
        dcol = cv2.applyColorMap(d, cv2.COLORMAP_VIRIDIS)[..., ::-1].copy()
        dcol[depth == 0] = 0
        tile = np.concatenate([rgb, dcol], axis=0)
        label = f"{ep.name} f{f} {ep.camera.vantage}"
        white = (255, 255, 255)
        cv2.putText(tile, label, (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35, white, 1, cv2.LINE_AA)
        scale = tile_width / tile.shape[1]
        tiles.append(
            cv2.resize(
                tile, (tile_width, int(round(tile.shape[0] * scale))), interpolation=cv2.INTER_AREA
            )
        )
    h = max(t.shape[0] for t in tiles)
    tiles = [np.pad(t, ((0, h - t.shape[0]), (0, 0), (0, 0))) for t in tiles]
    while len(tiles) % cols:
        tiles.append(np.zeros_like(tiles[0]))
    grid = np.concatenate(
        [np.concatenate(tiles[i : i + cols], axis=1) for i in range(0, len(tiles), cols)], axis=0
    )
    atomic_write_bytes(path, encode_png(grid))
    return Path(path)
