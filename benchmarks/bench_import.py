"""Benchmark ``sanet import``: a 1-minute 30 Hz 640 x 480 RGB-D bag against the time it lasted.

Run: ``python benchmarks/bench_import.py [--seconds 60] [--storage rosbag1|sqlite3|mcap]``.
The bag is written by the test helpers (``tests/data/recording_helpers.py``): synthetic
frames (a textured corridor with sensor-like noise, so PNG encoding costs what it costs on a
camera image, and two moving robots), rgb8 colour, 16UC1 depth, camera_info at 30 Hz and two
Odometry topics at 50 Hz. It is then imported twice, keeping every frame and keeping 3 Hz
(a simulated-set model's rate), each timed once; the ratio is import time / recording time
(below 1: faster than real time), and the process's CPU time (both threads; on an idle
2-core machine the wall time approaches half of it, on a shared one it is longer). Needs
~3 GB of temporary disk; everything is deleted after. First (``--boxes N``, needs
``MUJOCO_GL=egl``), N rendered patrol episodes go through a bag and back, and the imported
boxes are compared with the renderer's.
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


def box_agreement(tmp: Path, episodes: int) -> None:
    """Simulated patrol episodes (320x240) written as bags and imported: the imported boxes
    and visible fractions against the renderer's, on robots with visible >= 0.25."""
    import numpy as np
    from recording_helpers import iou

    from sanet.data.format import RecordingSet
    from sanet.data.recordings.bagwriter import write_episode_bag
    from sanet.sim.generator import GeneratorConfig, RunOptions, generate
    from sanet.sim.sensor import SensorConfig

    cfg = GeneratorConfig(
        episodes=episodes, frames=6, fps=3.0, seed=1, sensor=SensorConfig(width=320, height=240)
    )
    generate(tmp / "sim", cfg, RunOptions(progress=False))
    lay = BagLayout(pose_kinds=("odometry",))
    ious, vis = [], []
    for ep in RecordingSet(tmp / "sim").episodes():
        bag = tmp / f"{ep.name}.bag"
        write_episode_bag(ep, bag, lay)
        poses = tuple(f"/robot{k}/odom" for k in range(ep.num_experts))
        icfg = ImportConfig(
            rgb=lay.rgb_topic,
            depth=lay.depth_topic,
            poses=poses,
            calibration=str(ep.path / "camera.json"),
        )
        import_recording(bag, tmp / f"imp_{ep.name}", icfg, progress=False)
        got = RecordingSet(tmp / f"imp_{ep.name}").episodes()[0].labels
        for i in np.flatnonzero(ep.labels["visible"] >= 0.25):
            box = ("x1", "y1", "x2", "y2")
            ious.append(iou([ep.labels[c][i] for c in box], [got[c][i] for c in box]))
            vis.append(abs(ep.labels["visible"][i] - got["visible"][i]))
    ious = np.array(ious)
    print(
        f"== boxes: {episodes} simulated episodes x 6 frames (320x240, seed 1), {len(ious)} visible robots"
    )
    print(
        f"IoU with the renderer's boxes: mean {ious.mean():.3f}, 10th percentile "
        f"{np.percentile(ious, 10):.3f}, min {ious.min():.3f}; visible fraction off by {np.mean(vis):.3f} on average"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--storage", default="rosbag1", choices=["rosbag1", "sqlite3", "mcap"])
    ap.add_argument(
        "--boxes", type=int, default=8, help="simulated episodes for the box check (0: skip)"
    )
    ap.add_argument("--tmp", help="temporary folder (default: the system's)")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_import_", dir=a.tmp))
    try:
        if a.boxes:
            box_agreement(tmp, a.boxes)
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
            cpu0 = time.process_time()
            s = import_recording(bag, out, cfg, progress=False)
            cpu = time.process_time() - cpu0  # all threads of this process
            rec, sec = s["recording_seconds"], s["seconds"]
            label = "every frame (30 Hz)" if fps is None else f"--fps {fps:g}"
            print(
                f"import, {label:<20} {s['frames']:>5} frames in {sec:6.1f} s wall, {cpu:6.1f} s CPU "
                f"({s['frames'] / sec:5.1f} frames/s): {sec / rec:.2f} x the recording's {rec:.1f} s"
            )
            shutil.rmtree(out)
        load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
        print(f"load average at the end (1, 5, 15 min; 2 cores): {load}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
