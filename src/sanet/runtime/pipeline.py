"""Offline paths over the streaming runtime: ``sanet stream`` and ``sanet predict FRAMES``.

:func:`run_recordings` feeds recordings (see :mod:`sanet.runtime.sources`) frame by
frame through one :class:`~sanet.runtime.stream.StreamRuntime`, optionally paced at
their recorded rate, and hands each result to a callback. :func:`stream_to_files`
writes the JSONL results (and an annotated video); :func:`predict_folder` gives the
rows of ``sanet predict`` for a folder of raw frames.

A frame the runtime cannot use stops an offline run with its error (the CLI exits 2);
files already written stay as they were (see :mod:`sanet.runtime.output`).
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from sanet.runtime.output import JsonlWriter, VideoWriter, annotate
from sanet.runtime.schema import FrameResult, jsonl_records
from sanet.runtime.sources import Recording, SourceFrame, open_source
from sanet.runtime.stream import RuntimeConfig, StreamRuntime

#: called with each frame's result, and with ``None`` for the frame of a recording's closing
#: ``end_of_stream`` result (the decoded labels its tracks still held)
OnResult = Callable[[Recording, SourceFrame | None, FrameResult], None]


@dataclass
class RunSummary:
    """What an offline run did: frame and expert counts, latency percentiles, lag."""

    frames: int = 0
    found: int = 0
    experts: int = 0
    latencies_ms: list[float] = field(default_factory=list)
    max_lag_s: float = 0.0  # with realtime pacing: how far processing fell behind

    def percentile(self, q: float) -> float:
        if not self.latencies_ms:
            return float("nan")
        s = sorted(self.latencies_ms)
        return s[min(len(s) - 1, round(q / 100 * (len(s) - 1)))]

    def line(self) -> str:
        med = statistics.median(self.latencies_ms) if self.latencies_ms else float("nan")
        return (
            f"{self.frames} frames, {self.found} with experts ({self.experts} expert results); "
            f"latency median {med:.1f} ms, p95 {self.percentile(95):.1f} ms"
        )


def run_recordings(
    runtime: StreamRuntime,
    recordings: list[Recording],
    on_result: OnResult,
    every: int = 1,
    realtime: bool = False,
) -> RunSummary:
    """Run every recording through ``runtime`` (a fresh stream each), results to ``on_result``.

    ``every``: use every n-th frame (the model's training rate; 10 for a 30 Hz recording of
    a 3 Hz model). ``realtime``: wait until each frame's recorded time, as a live camera
    would deliver it (``max_lag_s`` reports how far processing fell behind).
    """
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    summary = RunSummary()
    for rec in recordings:
        runtime.start(rec.name, rec.camera, rec.background)
        t_wall = t_rec = None
        for f in rec.frames(every):
            if realtime:
                now = time.perf_counter()
                if t_wall is None:
                    t_wall, t_rec = now, f.stamp
                wait = (f.stamp - t_rec) - (now - t_wall)
                if wait > 0:
                    time.sleep(wait)
                summary.max_lag_s = max(summary.max_lag_s, -wait)
            result = runtime.process(f.rgb, f.depth, f.stamp, f.index)
            summary.frames += 1
            summary.found += result.found
            summary.experts += len(result.experts)
            summary.latencies_ms.append(result.latency_ms)
            on_result(rec, f, result)
        on_result(rec, None, runtime.finish())
    return summary


def stream_to_files(
    config: RuntimeConfig,
    source: str | os.PathLike,
    out: str | os.PathLike,
    video: str | os.PathLike | None = None,
    every: int = 1,
    realtime: bool = False,
    calibration: str | os.PathLike | None = None,
    fps: float = 30.0,
    episodes: list[str] | None = None,
    overwrite: bool = False,
    log=print,
) -> RunSummary:
    """``sanet stream``: results of a source as JSONL at ``out`` (and an annotated ``video``)."""
    recordings = open_source(source, calibration, fps, episodes)
    runtime = StreamRuntime(config, log=log)
    writer = JsonlWriter(out, overwrite)
    vid = None
    try:
        if video is not None:
            rates = [
                len(r) / max(r.stamps[-1] - r.stamps[0], 1e-6) for r in recordings if len(r) > 1
            ]
            vid = VideoWriter(video, (rates[0] if rates else fps) / every, overwrite)

        def on_result(rec: Recording, f: SourceFrame | None, r: FrameResult) -> None:
            writer.write(jsonl_records(runtime.task, r))
            if vid is not None and f is not None:
                vid.write(annotate(f.rgb, r, runtime.task))

        summary = run_recordings(runtime, recordings, on_result, every, realtime)
    except BaseException as e:
        kept = writer.abort()
        if vid is not None:
            vid.abort()
        if isinstance(e, ValueError):
            raise type(e)(f"{e} ({writer.lines} result lines so far kept in {kept})") from e
        raise
    writer.commit()
    if vid is not None:
        vid.commit()
    return summary


def predict_folder(
    model_dir: str | os.PathLike,
    folder: str | os.PathLike,
    detector: str = "mog2",
    every: int = 1,
    backend: str = "onnx",
    threads: int = 1,
) -> list[dict]:
    """Predictions for every frame of a folder: one row per (frame, tracked expert), and one
    ``found: False`` row for a frame where no expert was recognised. A sanet+ model's rows
    also carry the track's filtered pose and velocity as ``pose_*`` and ``velocity_*``
    columns (the result schema's ``pose`` and ``velocity``).

    ``every``: use every n-th frame only (``frame`` keeps its index in the folder). SA-Net's
    t-2, t-1, t are consecutive frames *at the rate it was trained on* (3 Hz for the
    simulated sets), so a 30 Hz recording is read with ``every=10``.
    """
    recordings = open_source(folder)
    runtime = StreamRuntime(
        RuntimeConfig(str(model_dir), detector, backend, threads), log=lambda *_: None
    )
    names = {"theta": runtime.task.orientations, "action": runtime.task.actions}
    task = runtime.task.name
    rows: list[dict] = []

    def on_result(rec: Recording, f: SourceFrame | None, r: FrameResult) -> None:
        if f is None:  # the closing record: decoded labels only, which predict's rows omit
            return
        if not r.found:
            rows.append({"task": task, "frame": f.index, "file": f.name, "found": False})
        for e in r.experts:
            row = {
                "task": task,
                "frame": f.index,
                "file": f.name,
                "found": True,
                "track_id": e.track_id,
                "box": list(e.box),
            }
            for h, c in e.labels.items():
                row[h] = names[h][c] if h in names else c
                row[f"p_{h}"] = round(float(e.probs[h][c]), 6)
            for key, d in (("pose", e.pose), ("velocity", e.velocity)):
                row.update({f"{key}_{k}": round(float(v), 6) for k, v in (d or {}).items()})
            rows.append(row)

    run_recordings(runtime, recordings, on_result, every)
    return rows
