"""One table of what a detector is worth: accuracy by robot size, people, speed.

Per detector (a checkpoint folder, ``mog2``, ``mog2+DIR`` or ``gt``) on a test data set:
AP50 overall and per size bucket (:data:`~sanet.detection.metrics.SIZE_BUCKETS`),
precision and recall at the operating threshold, mean IoU; on each *distractor* data
set (the ``human`` and ``boxes`` scenarios) the false positives per frame, in all and on
the person or the boxes (:func:`~sanet.detection.metrics.distractor_boxes`,
:func:`~sanet.detection.metrics.static_distractor_boxes`); and the milliseconds per
320 x 240 frame of ``detect`` eager (PyTorch) and in ONNX Runtime, timed on the same
decoded frames with the same number of threads (median over the frames: the machine is
shared, and the median is what a frame usually costs).

Accuracy is measured with the eager network; the ONNX export is checked against it when
it is written (:func:`~sanet.detection.export.export_onnx`), so it finds the same boxes.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from sanet.data.format import RecordingSet
from sanet.detection.base import Detector, DetectorSpec, GroundTruthDetector
from sanet.detection.metrics import SIZE_BUCKETS, evaluate_detector

AP_RANK_SCORE = 0.05  # detections reported for AP ranking; the operating point is separate


def pick_episodes(episodes: list, extra: dict, data: str | Path, which: str = "auto") -> list:
    """The episodes of ``data`` to score a detector trained with ``extra`` on.

    ``which``: ``all``; ``heldout`` (its held-out episodes, which must be in ``data``);
    ``auto``: held out if the detector was trained on ``data``, else all.
    """
    if which == "all":
        return episodes
    trained_on = extra.get("data", [])
    trained_on = [trained_on] if isinstance(trained_on, str) else trained_on
    same = any(Path(p).resolve() == Path(data).resolve() for p in trained_on)
    if which == "auto" and not same:
        return episodes
    paths = set(extra.get("heldout_paths", []))
    names = set(extra.get("heldout_episodes", []))
    if paths:
        picked = [ep for ep in episodes if str(ep.path.resolve()) in paths]
    else:  # checkpoints written before heldout_paths: names within their one data set
        picked = [ep for ep in episodes if ep.name in names] if same else []
    if not picked:
        raise ValueError(f"none of the detector's held-out episodes are in {data}")
    return picked


def operating_threshold(detector: Detector) -> float:
    """The score at or above which a detector's boxes are used (0 for MOG2 and the replay)."""
    config = getattr(detector, "config", None)
    return float(getattr(config, "score_threshold", 0.0))


def rank_all(detector: Detector) -> None:
    """Let a trained detector report low-scoring boxes too, for the precision-recall curve."""
    if hasattr(detector, "min_score"):
        detector.min_score = min(AP_RANK_SCORE, operating_threshold(detector))


def median_ms(detector: Detector, episodes: list, n: int = 60) -> float:
    """Median milliseconds of one ``detect`` call over ``n`` frames spread over ``episodes``.

    Each episode's frames run after a ``reset`` with its stored background (MOG2 needs
    it) and one untimed warm-up call; the frames are decoded before timing.
    """
    per = max(1, -(-n // max(len(episodes), 1)))
    times: list[float] = []
    for ep in episodes:
        if len(times) >= n:
            break
        step = max(1, ep.num_frames // per)
        frames = [(ep.rgb(t), ep.depth_mm(t)) for t in range(0, ep.num_frames, step)][:per]
        detector.reset(ep.background())
        detector.detect(*frames[0])
        for rgb, depth in frames:
            t0 = time.perf_counter()
            detector.detect(rgb, depth)
            times.append(time.perf_counter() - t0)
    return 1000.0 * float(np.median(times)) if times else float("nan")


def detector_row(
    spec: str,
    data: str | Path,
    distractor_data: list[str | Path] | tuple = (),
    threads: int = 2,
    min_visible: float = 0.25,
    episodes: str = "auto",
    timing_frames: int = 60,
) -> dict[str, Any]:
    """Every figure of the table for one detector ``spec`` (see the module docstring)."""
    import torch

    from sanet.detection.models import read_detector_config
    from sanet.detection.source import make_detector

    torch.set_num_threads(threads)
    eps = RecordingSet(data).episodes()
    if not eps:
        raise ValueError(f"{data}: the data set has no complete episodes")
    row: dict[str, Any] = {"detector": spec, "data": str(data)}
    parsed = DetectorSpec.parse(spec)
    if parsed.kind == "gt":
        det: Any = lambda ep: GroundTruthDetector.for_episode(ep)  # noqa: E731
        threshold = 0.0
    else:
        det, _ = make_detector(spec, threads=threads)
        threshold = operating_threshold(det)
        if (
            parsed.path is not None
        ):  # a trained checkpoint: its held-out episodes if trained on data
            eps = pick_episodes(eps, read_detector_config(parsed.path)[1], data, episodes)
        rank_all(det)
    row.update(evaluate_detector(det, eps, threshold, min_visible))
    row["episodes"] = len(eps)
    for extra_data in distractor_data:
        d_rs = RecordingSet(extra_data)
        d_eps = d_rs.episodes()
        m = evaluate_detector(det, d_eps, threshold, min_visible, True, True, d_rs.task)
        name = _scenario(d_eps, extra_data)
        row[f"fp_per_frame_{name}"] = m["fp_per_frame"]
        row[f"fp_distractor_per_frame_{name}"] = m["fp_distractor_per_frame"]
        row[f"recall_{name}"] = m["recall"]
    if parsed.kind != "gt":
        row["ms_eager"] = median_ms(det, eps, timing_frames)
        if parsed.path is not None and (parsed.path / "model.onnx").is_file():
            ort, _ = make_detector(spec, onnx=True, threads=threads)
            row["ms_onnx"] = median_ms(ort, eps, timing_frames)
    row["threads"] = threads
    return row


def _scenario(episodes: list, path: str | Path) -> str:
    names = {str(ep.info.get("scenario", "")) for ep in episodes}
    return names.pop() if len(names) == 1 and "" not in names else Path(path).name


def _cell(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:.{digits}f}" if isinstance(v, float) else str(v)


def short_name(spec: str) -> str:
    """A detector spec as a table shows it: a checkpoint by its folder's name."""
    return DetectorSpec.parse(spec, check=False).short


def format_table(rows: list[dict[str, Any]]) -> str:
    """The rows as one Markdown table (distractor columns for every scenario in any row)."""
    scen = sorted(
        {k[len("fp_per_frame_") :] for r in rows for k in r if k.startswith("fp_per_frame_")}
    )
    head = ["detector", "AP50"] + [f"AP50 {n}" for n, _, _ in SIZE_BUCKETS]
    head += ["recall@op", "precision@op"]
    for s in scen:
        head += [f"FP/frame {s} (all)", f"FP/frame on {s}"]
    head += ["ms eager", "ms ORT"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [short_name(r["detector"]), _cell(r.get("ap50"))]
        cells += [_cell(r.get(f"ap50_{n}")) for n, _, _ in SIZE_BUCKETS]
        cells += [_cell(r.get("recall")), _cell(r.get("precision"))]
        for s in scen:
            cells += [
                _cell(r.get(f"fp_per_frame_{s}")),
                _cell(r.get(f"fp_distractor_per_frame_{s}")),
            ]
        cells += [_cell(r.get("ms_eager"), 1), _cell(r.get("ms_onnx"), 1)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
