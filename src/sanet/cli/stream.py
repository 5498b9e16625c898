"""``sanet stream MODEL SOURCE --out results.jsonl``: the streaming runtime on a recorded source.

SOURCE is a frame folder (``rgb/``, ``depth/``, optional ``background/`` and
``camera.json``), a data set episode or a whole data set. Results are JSON lines in the
versioned ``sanet.result/1`` schema (see ``sanet.runtime.schema``), one per frame and
expert; ``--video`` adds an annotated video. Nothing already on disk is overwritten
without ``--overwrite``, and a failed run leaves earlier files intact.
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="SA-Net model folder (RUN/model from sanet train)")
    p.add_argument("source", help="frame folder, data set episode or data set")
    p.add_argument("--out", required=True, help="results file (.jsonl)")
    p.add_argument("--video", help="annotated video file (.mp4 or .avi)")
    p.add_argument("--detector", default="mog2", help="mog2 or a trained detector folder")
    p.add_argument("--eager", action="store_true", help="eager PyTorch instead of ONNX Runtime")
    p.add_argument("--threads", type=int, default=1, help="inference threads (0: library default)")
    p.add_argument("--every", type=int, default=1, help="use every N-th frame (the model's rate)")
    p.add_argument("--realtime", action="store_true", help="pace frames at their recorded times")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate of a frame folder")
    p.add_argument("--calibration", help="camera.json (intrinsics + T_world_camera) to use")
    p.add_argument("--episode", action="append", help="only this episode of a data set (repeat)")
    p.add_argument("--max-experts", type=int, default=0, help="observed robots per frame (0: any)")
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")


def run(a: argparse.Namespace) -> int:
    from sanet.runtime.pipeline import stream_to_files
    from sanet.runtime.stream import RuntimeConfig

    cfg = RuntimeConfig(
        a.model, a.detector, "eager" if a.eager else "onnx", a.threads, a.max_experts
    )
    summary = stream_to_files(
        cfg,
        a.source,
        a.out,
        a.video,
        a.every,
        a.realtime,
        a.calibration,
        a.fps,
        a.episode,
        a.overwrite,
    )
    print(f"wrote {a.out}: {summary.line()}")
    if a.realtime:
        print(
            f"paced at the recorded rate; processing fell behind by at most {summary.max_lag_s:.2f} s"
        )
    return 0
