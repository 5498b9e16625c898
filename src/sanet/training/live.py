"""Live evaluation: held-out episodes streamed through the runtime users run, scored end to end.

Each episode goes through one :class:`~sanet.runtime.stream.StreamRuntime` frame by frame,
exactly as ``sanet stream`` runs it: the default detector (or the one named), the tracker,
crops and masks, SA-Net on ONNX Runtime and the online (fixed-lag) decoder, flushed when
a track or the stream ends. The results are scored against ``labels.csv``:

* **Which robot a result is**: per frame, results and the labelled robots' boxes are
  matched by the Hungarian method on IoU (a pair needs ``match_iou``).
* **Scored robot-frames** are the (frame, robot) pairs that make an offline sample
  (:func:`~sanet.data.dataset.sample_index` with ground-truth boxes), so the live row and
  the ground-truth-box rows of a report score the same robot-frames. A scored pair that no
  result matched is a **miss** and counts wrong on every head.
* A result that matches no labelled robot is a **false expert** (counted per 100 frames).
* Heads are scored raw (each result's most probable class) and decoded (the online
  decoder's labels of that frame of the result's track), with per-class recall.
* A sanet+ result's continuous pose (the frame's regression, the track's causal filter,
  the whole track smoothed) and velocity are compared with the labelled pose of the robot
  it matched, over the found scored robot-frames (:mod:`sanet.training.pose_metrics`).
"""

from __future__ import annotations

import os
import statistics
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from sanet.data.dataset import gt_boxes, sample_index
from sanet.data.format import Episode, RecordingSet
from sanet.detection.base import box_iou
from sanet.detection.source import match_pairs
from sanet.runtime.pipeline import run_recordings
from sanet.runtime.schema import FrameResult
from sanet.runtime.sources import episode_recording
from sanet.runtime.stream import RuntimeConfig, StreamRuntime
from sanet.training.metrics import score
from sanet.training.pose_metrics import episode_pose_records, pose_summary


@dataclass(frozen=True)
class LiveConfig:
    """How the live evaluation runs the runtime and matches its results.

    Attributes:
        detector: the runtime's detector (``"mog2"`` or a trained detector's folder).
        backend: ``"onnx"`` (what ``sanet stream`` runs) or ``"eager"``.
        threads: inference threads.
        lag: the online decoder's lag in frames.
        max_experts: the observed-robot count given to the runtime (0: any).
        match_iou: the IoU at which a result is a labelled robot.
    """

    detector: str = "mog2"
    backend: str = "onnx"
    threads: int = 1
    lag: int = 2
    max_experts: int = 0
    match_iou: float = 0.3

    def __post_init__(self) -> None:
        if not 0 < self.match_iou <= 1:
            raise ValueError(f"match_iou must be in (0, 1], got {self.match_iou}")


#: a reference method for the pose scores: its name and ``episode -> (F, K, 3)`` positions
Reference = tuple[str, Callable[[Episode], np.ndarray]]


def _label_index(task, head: str, label: Any) -> int:
    names = {"theta": task.orientations, "action": task.actions}
    return names[head].index(label) if head in names else int(label)


def score_episode(
    ep: Episode,
    results: list[FrameResult],
    sample_cfg,
    task,
    match_iou: float = 0.3,
    reference: Reference | None = None,
) -> dict[str, Any]:
    """Targets and live predictions (raw, decoded; -1 for a miss) of an episode's scored
    robot-frames, with counts of found robots and false experts, and the continuous pose
    records of the found ones (with ``reference``'s, see :func:`evaluate_live`)."""
    heads = (*(a.upper() for a in task.axes), "theta", "action")
    gtb = gt_boxes(ep)
    decoded: dict[tuple[int | None, int], dict[str, Any]] = {}
    matched: dict[tuple[int, int], Any] = {}  # (frame, robot) -> its expert result
    false = frames = 0
    for r in results:
        for e in r.experts:
            if e.decoded is not None:
                decoded[e.track_id, e.decoded.frame] = e.decoded.labels
        for x in r.released:
            decoded[x.track_id, x.decoded.frame] = x.decoded.labels
        if r.reason == "end_of_stream":
            continue
        frames += 1
        robots = [k for k in sorted(gtb) if gtb[k][r.frame][0] >= 0]
        gt = np.array([gtb[k][r.frame] for k in robots], float).reshape(-1, 4)
        boxes = np.array([e.box for e in r.experts], float).reshape(-1, 4)
        pairs = match_pairs(box_iou(boxes, gt), match_iou)
        false += len(r.experts) - len(pairs)
        for i, j in pairs:
            matched[r.frame, robots[j]] = r.experts[i]
    scored = sample_index(ep, task, sample_cfg, gtb)
    rows = {k: ep.rows(k) for k in range(ep.num_experts)}
    y = {h: np.zeros(len(scored), np.int64) for h in heads}
    raw = {h: np.full(len(scored), -1, np.int64) for h in heads}
    dec = {h: np.full(len(scored), -1, np.int64) for h in heads}
    for n, (t, k) in enumerate(scored):
        i = int(np.searchsorted(rows[k]["frame"], t))
        for h in heads:
            y[h][n] = rows[k][h][i]
        e = matched.get((t, k))
        if e is None:
            continue
        labels = decoded.get((e.track_id, t))
        for h in heads:
            raw[h][n] = int(np.argmax(e.probs[h]))
            if labels is not None:
                dec[h][n] = _label_index(task, h, labels[h])
    found = sum((t, k) in matched for t, k in scored)
    return {
        "y": y,
        "raw": raw,
        "decoded": dec,
        "found": found,
        "false": false,
        "frames": frames,
        "pose": episode_pose_records(
            ep,
            task,
            {p: matched[p] for p in scored if p in matched},
            results,
            None if reference is None else (reference[0], reference[1](ep)),
        ),
    }


def evaluate_live(
    model_dir: str | os.PathLike,
    root: str | os.PathLike,
    episodes: list[str] | None = None,
    cfg: LiveConfig | None = None,
    log=print,
    reference: Reference | None = None,
) -> dict[str, Any]:
    """Stream ``episodes`` of the data set ``root`` (default: all) through the runtime and
    score the results end to end (see module docstring): robots found, false experts per
    100 frames, per-head accuracy, balanced accuracy and per-class recall (raw and decoded,
    misses counted wrong), the runtime's latency per frame and the continuous pose.
    ``reference``: ``(name, positions)``, another method whose ``positions(episode)`` (its
    ``(F, K, 3)`` world positions of the episode's experts, NaN where none) are scored on
    the same found robot-frames."""
    cfg = cfg or LiveConfig()
    rs = RecordingSet(root)
    names = episodes if episodes is not None else [e.name for e in rs.episodes()]
    by_name = {e.name: e for e in rs.episodes()}
    missing = sorted(set(names) - set(by_name))
    if missing:
        raise ValueError(f"{root}: no episodes {missing}")
    runtime = StreamRuntime(
        RuntimeConfig(
            str(model_dir),
            cfg.detector,
            cfg.backend,
            cfg.threads,
            cfg.max_experts,
            decode="online",
            lag=cfg.lag,
        ),
        log=lambda *_: None,
    )
    task = runtime.task
    if task.to_dict() != rs.task.to_dict():
        raise ValueError(f"{root}: a {rs.task.name!r} data set, model {model_dir} is {task.name!r}")
    results: dict[str, list[FrameResult]] = {n: [] for n in names}
    summary = run_recordings(
        runtime,
        [episode_recording(by_name[n].path) for n in names],
        lambda rec, f, r: results[rec.name].append(r),
    )
    parts = [
        score_episode(by_name[n], results[n], runtime.info.sample, task, cfg.match_iou, reference)
        for n in names
    ]
    heads = list(parts[0]["y"]) if parts else []
    y = {h: np.concatenate([p["y"][h] for p in parts]) for h in heads}
    out: dict[str, Any] = {"model": str(model_dir), "data": str(root), "config": asdict(cfg)}
    robot_frames = len(y[heads[0]]) if heads else 0
    found = sum(p["found"] for p in parts)
    false = sum(p["false"] for p in parts)
    frames = sum(p["frames"] for p in parts)
    lat = summary.latencies_ms
    out.update(
        episodes=names,
        frames=frames,
        robot_frames=robot_frames,
        found=found,
        recall=found / robot_frames if robot_frames else float("nan"),
        false_experts=false,
        false_per_100_frames=100 * false / frames if frames else float("nan"),
        latency_ms={
            "median": statistics.median(lat) if lat else float("nan"),
            "p99": float(np.percentile(lat, 99)) if lat else float("nan"),
        },
    )
    for kind in ("raw", "decoded"):
        pred = {h: np.concatenate([p[kind][h] for p in parts]) for h in heads}
        out[kind] = {h: asdict(s) for h, s in score(task, y, pred, heads).items()}
    records = [r for p in parts for r in p["pose"]]
    if records:
        out["pose"] = pose_summary(records)
    return out


def live_line(res: dict[str, Any]) -> str:
    """One line of a live evaluation's headline figures."""
    acc = " / ".join(f"{100 * res['decoded'][h]['accuracy']:.1f}" for h in res["decoded"])
    bal = " / ".join(f"{100 * res['decoded'][h]['balanced']:.1f}" for h in res["decoded"])
    line = (
        f"live: {res['robot_frames']} robot-frames, found {100 * res['recall']:.2f} %, "
        f"{res['false_per_100_frames']:.2f} false experts per 100 frames; decoded "
        f"{acc} (balanced {bal}); latency median {res['latency_ms']['median']:.1f} ms, "
        f"p99 {res['latency_ms']['p99']:.1f} ms"
    )
    pe = res.get("pose", {}).get("filtered")
    if pe and "position_cm" in pe:
        line += (
            f"; filtered pose: position median {pe['position_cm']['median']:.1f} cm, p90 "
            f"{pe['position_cm']['p90']:.1f} cm"
        )
        if "yaw_deg" in pe:
            y = pe["yaw_deg"]
            line += f", yaw median {y['median']:.1f} deg, p90 {y['p90']:.1f} deg"
    return line
