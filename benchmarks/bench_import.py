"""Benchmark ``sanet import``: a 1-minute 30 Hz 640 x 480 RGB-D bag against the time it lasted.

Run: ``python benchmarks/bench_import.py [--seconds 60] [--storage rosbag1|sqlite3|mcap]``.
The bag is written by the test helpers (``tests/data/recording_helpers.py``): synthetic
frames (a textured corridor with sensor-like noise, so PNG encoding costs what it costs on a
camera image, and two moving robots), rgb8 colour, 16UC1 depth, camera_info at 30 Hz and two
Odometry topics at 50 Hz. It is then imported twice, keeping every frame and keeping 3 Hz
(a simulated-set model's rate), each timed once; the ratio is import time / recording time
(below 1: faster than real time). Needs ~3 GB of temporary disk; everything is deleted after.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "data"))

from recording_helpers import write_moving_recording  # noqa: E402

from sanet.data.recordings.bagwriter import BagLayout  # noqa: E402
from sanet.data.recordings.importer import ImportConfig, import_recording  # noqa: E402


def size_of(path: Path) -> int:
    return path.stat().st_size if path.is_file() else sum(p.stat().st_size for p in path.rglob("*"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--storage", default="rosbag1", choices=["rosbag1", "sqlite3", "mcap"])
    ap.add_argument("--tmp", help="temporary folder (default: the system's)")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_import_", dir=a.tmp))
    try:
        lay = BagLayout(storage=a.storage, pose_kinds=("odometry",))
        bag = tmp / ("rec.bag" if a.storage == "rosbag1" else "rec")
        t0 = time.perf_counter()
        cam = write_moving_recording(
            bag, lay, seconds=a.seconds, fps=30.0, size=(640, 480), robots=2, noise=True
        )
        t_write = time.perf_counter() - t0
        (tmp / "cal.json").write_text(json.dumps(cam.to_dict()))
        print(
            f"== sanet import: {a.seconds:g} s at 30 Hz, 640x480 rgb8 + 16UC1, 2 odometry topics at 50 Hz"
        )
        print(f"bag ({a.storage}): {size_of(bag) / 2**30:.2f} GiB, written in {t_write:.1f} s")
        for fps in (None, 3.0):
            cfg = ImportConfig(
                rgb=lay.rgb_topic,
                depth=lay.depth_topic,
                poses=("/robot0/odom", "/robot1/odom"),
                calibration=str(tmp / "cal.json"),
                fps=fps,
            )
            out = tmp / f"out_{fps}"
            s = import_recording(bag, out, cfg, progress=False)
            rec, sec = s["recording_seconds"], s["seconds"]
            label = "every frame (30 Hz)" if fps is None else f"--fps {fps:g}"
            print(
                f"import, {label:<20} {s['frames']:>5} frames in {sec:6.1f} s "
                f"({s['frames'] / sec:6.1f} frames/s): {sec / rec:.2f} x the recording's {rec:.1f} s"
            )
            shutil.rmtree(out)
        load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
        print(f"load average at the end (1, 5, 15 min; 2 cores): {load}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
