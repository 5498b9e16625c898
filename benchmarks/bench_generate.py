"""Benchmark ``sanet generate patrol``: frames per second at 320x240 and 640x480, 1 and 2 workers.

Run: ``python benchmarks/bench_generate.py`` (about three minutes on 2 cores). Each row
is one generation into a temporary folder (two 100-frame episodes per worker), timed end
to end: worker start-up (a few seconds per spawned worker), scene compilation,
rendering, sensor noise and PNG writing. The machine's load average is printed first: on shared cores the
numbers drop with other people's jobs.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

from sanet.sim.generator import GeneratorConfig, RunOptions, generate
from sanet.sim.sensor import SensorConfig


def timed(size: tuple[int, int], workers: int, episodes: int, frames: int) -> float:
    """Seconds for one generation of ``episodes`` x ``frames`` frames."""
    cfg = GeneratorConfig(
        episodes=episodes, frames=frames, seed=0, sensor=SensorConfig(width=size[0], height=size[1])
    )
    with tempfile.TemporaryDirectory() as tmp:
        summary = generate(Path(tmp) / "ds", cfg, RunOptions(workers=workers, progress=False))
    return summary["seconds"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100, help="frames per episode (default 100)")
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"{'size':>9} {'workers':>7} {'frames':>6} {'seconds':>8} {'frames/s':>8}")
    for size in ((320, 240), (640, 480)):
        for workers in (1, 2):
            episodes = 2 * workers
            seconds = timed(size, workers, episodes, args.frames)
            n = episodes * args.frames
            print(
                f"{size[0]:>4}x{size[1]:<4} {workers:>7} {n:>6} {seconds:>8.1f} {n / seconds:>8.1f}"
            )


if __name__ == "__main__":
    main()
