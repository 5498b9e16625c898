"""Benchmark the two baselines on the CPU: per-frame centroid cost, flow cost, two-stream speed.

Run: ``python benchmarks/bench_baselines.py [DATA]`` (well under a minute). With a data
set folder, the centroid stages are timed on its first episode's frames; without one,
on a synthetic 320 x 240 frame with two marker blobs. Every number comes from one run.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from timing import median_seconds

from sanet.experiments.baselines.centroid import CentroidConfig, detect_blobs, rgb_to_lab
from sanet.experiments.baselines.flow import sequence_flow
from sanet.experiments.baselines.two_stream import TwoStreamConfig, TwoStreamNet


def frames(data: str | None) -> list[tuple[np.ndarray, np.ndarray]]:
    if data:
        from sanet.data.format import RecordingSet

        ep = RecordingSet(data).episodes()[0]
        return [(ep.rgb(i), ep.depth_mm(i)) for i in range(0, min(ep.num_frames, 60), 3)]
    rng = np.random.default_rng(0)
    rgb = rng.integers(60, 120, (240, 320, 3), dtype=np.uint8)
    rgb[100:112, 50:62] = (200, 90, 20)
    rgb[80:90, 250:260] = (200, 90, 20)
    return [(rgb, np.full((240, 320), 3000, np.uint16))]


def bench_centroid(data: str | None, repeats: int) -> None:
    cfg = CentroidConfig(
        lab_centers=((52.0, 147.0, 154.0), (86.0, 156.0, 166.0), (132.0, 168.0, 183.0)),
        tol_l=35,
        tol_ab=8,
        min_area=3,
    )
    fr = frames(data)
    lab = [rgb_to_lab(rgb) for rgb, _ in fr]
    t_lab = median_seconds(lambda: rgb_to_lab(fr[0][0]), repeats)
    t_det = median_seconds(
        lambda: [detect_blobs(x, d, cfg) for x, (_, d) in zip(lab, fr, strict=True)], 3
    )
    h, w = fr[0][0].shape[:2]
    print(f"== centroid ({w}x{h}, {len(cfg.lab_centers)} Lab centres, {len(fr)} frames)")
    print(f"RGB -> Lab               {t_lab * 1e3:>9.2f} ms/frame")
    print(f"threshold+morph+CC+depth {t_det / len(fr) * 1e3:>9.2f} ms/frame")


def bench_two_stream(repeats: int) -> None:
    cfg = TwoStreamConfig()
    g = np.random.default_rng(0)
    crops = g.integers(0, 255, (3, 100, 150, 3), dtype=np.uint8)
    t_flow = median_seconds(lambda: sequence_flow(crops, cfg.flow), repeats)
    torch.manual_seed(0)
    net = TwoStreamNet(4, cfg)
    n_par = sum(p.numel() for p in net.parameters())
    x, f = torch.randn(64, 3, *cfg.input_size), torch.randn(64, 4, *cfg.input_size)
    y = torch.randint(0, 4, (64,))
    opt = torch.optim.AdamW(net.parameters(), lr=1e-3)

    def step() -> None:
        loss, _ = net.loss(net(x, f), y)
        opt.zero_grad()
        loss.backward()
        opt.step()

    net.train()
    t_train = median_seconds(step, max(2, repeats // 4), warmup=1)
    net.eval()
    with torch.inference_mode():
        t_inf = median_seconds(lambda: net(x[:1], f[:1]), repeats)
    print(
        f"== two-stream (input {cfg.input_size}, VGG-11 / {cfg.width_div}, {torch.get_num_threads()} threads)"
    )
    print(f"parameters               {n_par:>12,}")
    print(f"Farneback, 2 fields      {t_flow * 1e3:>9.2f} ms/sample (100x150 crops)")
    print(f"train batch 64           {64 / t_train:>9.1f} samples/s")
    print(f"eager batch 1 latency    {t_inf * 1e3:>9.2f} ms")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data", nargs="?", help="optional data set folder (its first episode is used)")
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    bench_centroid(a.data, a.repeats)
    bench_two_stream(a.repeats)


if __name__ == "__main__":
    main()
