"""Benchmark the live path end to end: decode, detect, track, crop/mask, SA-Net, publish.

Run: ``python benchmarks/bench_runtime.py [--quick]``. Frames come from patrol episodes
generated here (``sanet generate``, 3 Hz, two patrollers). Each frame takes the ROS 2
node's path: the colour (bgr8) and depth (16UC1) buffers a camera driver publishes are
decoded by the node's conversion, then the real :class:`~sanet.runtime.stream.StreamRuntime`
detects (MOG2 or a trained CenterNet/SSDlite), tracks, cuts crops and masks, runs SA-Net on all
experts of the frame in one call, and the node's JSON message is made and written
("publish"). Per case it reports the per-frame latency (median, p95, p99) over the frames
where an expert was recognised, ONNX Runtime and eager PyTorch measured in the same run
on the same frames, taking turns frame by frame (their ratio, end to end and SA-Net alone), the PNG decoding a
recorded folder adds instead, and the peak RSS of a ``sanet stream`` process.

SA-Net is randomly initialised (seeded) at each size: its cost does not depend on its
weights. The trained detector *is* trained (``--detector-epochs`` on the generated frames,
operating point lowered), since its box decoding and NMS depend on what it outputs. "1 expert" is the runtime with
``max_experts=1`` (the observed-robot count) on the same two-patroller frames.

``--quick`` (under 3 minutes) measures the headline case (1 expert, 320x240, MOG2, the
first ``--arch`` (sanet+, the default recogniser) at the first ``--sizes`` (``paper``)) and prints ``runtime: median_ms=N p99_ms=N rss_mb=N
onnx_speedup=N`` as its last line (``onnx_speedup``: end to end).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from sanet.runtime.ros2.convert import encode_color, encode_depth, image_to_depth, image_to_rgb
from sanet.runtime.schema import frame_message
from sanet.runtime.sources import open_source
from sanet.runtime.stream import RuntimeConfig, StreamRuntime

SIZES = {"paper": ((240, 320), (100, 150)), "quick": ((120, 160), (50, 75))}
RESOLUTIONS = {"320x240": (320, 240), "640x480": (640, 480)}
# a briefly trained net scores lower than a converged one: its operating point is lowered
# so that it reports boxes as the converged detector would
THRESHOLDS = {"centernet": 0.2, "ssdlite": 0.1}


def sanet(*args: str) -> None:
    subprocess.run(
        [sys.executable, "-m", "sanet.cli.main", *args], check=True, stdout=subprocess.DEVNULL
    )


def make_data(work: Path, res: str, frames: int) -> Path:
    out = work / f"patrol-{res}"
    if not (out / "meta.json").exists():
        w, h = RESOLUTIONS[res]
        sanet(
            "generate",
            "patrol",
            "--out",
            str(out),
            "--episodes",
            "2",
            "--frames",
            str(frames),
            "--fps",
            "3",
            "--width",
            str(w),
            "--height",
            str(h),
            "--seed",
            "0",
            "--workers",
            "2",
            "--set",
            "appearance_seed=0",
            "--no-progress",
        )
    return out


def make_model(work: Path, size: str, arch: str) -> Path:
    import torch

    from sanet.model.build import build_model
    from sanet.model.io import save_checkpoint
    from sanet.tasks import PATROL
    from sanet.training.config import RunConfig

    out = work / f"{arch.replace('+', '_plus')}-{size}"
    if not (out / "config.json").exists():
        frame, crop = SIZES[size]
        run = RunConfig.make(frame_size=frame, crop_size=crop, seed=0, arch=arch)
        torch.manual_seed(0)
        model = build_model(PATROL, run.model).eval()
        save_checkpoint(out, model, extra={"run": run.to_dict()})
    return out


def make_detector(work: Path, data: Path, res: str, epochs: int, arch: str) -> Path:
    from sanet.detection.fit import DetectorTrainConfig, train_detector
    from sanet.detection.models import TrainedDetectorConfig

    out = work / f"{arch}-{res}"
    if not (out / "config.json").exists():
        cfg = DetectorTrainConfig(epochs=epochs, max_images=80, val_fraction=0.0, seed=0)
        det_cfg = TrainedDetectorConfig(arch=arch, score_threshold=THRESHOLDS[arch])
        _, m = train_detector(data, det_cfg, cfg, out, log=lambda *_: None)
        print(f"  trained {arch} {res}: {epochs} epochs in {m['train_seconds']:.0f} s")
    return out


def measure(cfgs: dict[str, RuntimeConfig], data: Path, loops: int, out: Path) -> dict:
    """Per-frame latencies (ms) of the live path, for each config, over ``loops`` passes.

    Frames arrive as a camera driver publishes them (bgr8 colour, 16UC1 depth buffers) and
    are decoded with the node's own conversion; the result is published as the node's
    JSON message, written to a file. The configs' runtimes take turns frame by frame (in
    alternating order), so on a shared machine both see the same load.
    """
    rec = open_source(data, episodes=["ep_00000"])[0]
    frames, png_ms = [], []
    for f in rec.frames():
        c, d = encode_color(f.rgb, "bgr8"), encode_depth(f.depth, "16UC1")
        frames.append((SimpleNamespace(**c), SimpleNamespace(**d), f.stamp, f.index))
        png_ms.append(f.decode_ms)
    rts = {k: StreamRuntime(c, log=lambda *_: None) for k, c in cfgs.items()}
    stats = {k: {"total": [], "model": [], "experts": []} for k in cfgs}
    seen = 0
    with open(out, "w") as sink:
        for _ in range(loops):
            for rt in rts.values():
                rt.start(rec.name, rec.camera, rec.background)
            for color, depth, stamp, index in frames:
                seen += 1
                order = list(rts) if seen % 2 else list(rts)[::-1]
                for k in order:
                    rt, st = rts[k], stats[k]
                    t0 = time.perf_counter()
                    rgb, dep = image_to_rgb(color), image_to_depth(depth)
                    decode_ms = (time.perf_counter() - t0) * 1e3
                    r = rt.process(rgb, dep, stamp, index)
                    t0 = time.perf_counter()
                    sink.write(json.dumps(frame_message(rt.task, r)) + "\n")
                    publish_ms = (time.perf_counter() - t0) * 1e3
                    if r.found and seen > 3:  # past the first frames' one-off allocations
                        st["total"].append(decode_ms + r.latency_ms + publish_ms)
                        st["model"].append(r.timings_ms["model"])
                        st["experts"].append(len(r.experts))
    out_stats = {}
    for k, st in stats.items():
        if not st["total"]:
            raise NoExpertFound(f"{cfgs[k]}: no frame with a recognised expert")
        t = st["total"]
        out_stats[k] = {
            "median": statistics.median(t),
            "p95": float(np.percentile(t, 95)),
            "p99": float(np.percentile(t, 99)),
            "model": statistics.median(st["model"]),
            "n": len(t),
            "experts": float(np.mean(st["experts"])),
            "png_ms": statistics.median(png_ms),
        }
    return out_stats


class NoExpertFound(RuntimeError):
    """A case whose detector found no expert in any frame: nothing of the path to time."""


# A small launcher measures the child: the benchmark process holds torch, and a child forked
# from it would report the parent's pages in its ru_maxrss (Linux keeps the pre-exec peak).
_LAUNCH = (
    "import resource, subprocess, sys; "
    "rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode; "
    "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(rc)"
)


def peak_rss_mb(args: list[str]) -> float:
    """Peak RSS of a ``sanet stream`` process, in MB."""
    cmd = [sys.executable, "-c", _LAUNCH, sys.executable, "-m", "sanet.cli.main", "stream", *args]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"sanet stream failed: {p.stderr[-500:]}")
    return int(p.stdout.strip().splitlines()[-1]) / 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the headline case only (< 3 min)")
    ap.add_argument(
        "--sizes",
        nargs="+",
        choices=sorted(SIZES),
        default=["paper", "quick"],
        help="SA-Net input sizes (--quick: the first)",
    )
    ap.add_argument(
        "--arch",
        nargs="+",
        choices=["sanet+", "paper"],
        default=["sanet+", "paper"],
        help="networks (sanet+: the default recogniser, calibrated; --quick: the first)",
    )
    ap.add_argument("--threads", type=int, default=1, help="inference threads of both backends")
    ap.add_argument("--loops", type=int, default=3, help="passes over the episode per case")
    ap.add_argument("--frames", type=int, default=60, help="frames per generated episode")
    ap.add_argument("--detector-epochs", type=int, default=6)
    ap.add_argument(
        "--detector", choices=sorted(THRESHOLDS), default="centernet", help="trained detector"
    )
    ap.add_argument("--work", help="keep generated data and models here (reused next time)")
    a = ap.parse_args()
    import torch

    # detector training and eager inference at the same thread count as ONNX Runtime (two
    # torch threads on a loaded 2-core machine spin-wait on each other: 10x slower)
    torch.set_num_threads(max(1, a.threads))
    load0 = os.getloadavg()
    work = Path(a.work) if a.work else Path(tempfile.mkdtemp(prefix="bench-runtime-"))
    work.mkdir(parents=True, exist_ok=True)
    sizes = a.sizes[:1] if a.quick else a.sizes
    print(
        f"load average before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} ({os.cpu_count()} "
        f"cores); {a.threads} inference thread(s); work dir {work}"
    )
    resolutions = ["320x240"] if a.quick else list(RESOLUTIONS)
    frames = min(a.frames, 40) if a.quick else a.frames
    rows = []
    for res in resolutions:
        data = make_data(work, res, frames)
        detectors = {"mog2": "mog2"}
        if not a.quick:
            path = make_detector(work, data, res, a.detector_epochs, a.detector)
            detectors[a.detector] = str(path)
        archs = a.arch[:1] if a.quick else a.arch
        for arch, size, (det_name, det), n in itertools.product(
            archs, sizes, detectors.items(), [1] if a.quick else [1, 2]
        ):
            model = make_model(work, size, arch)
            cfg = dict(model=str(model), detector=det, threads=a.threads, max_experts=n)
            sink = work / "r.jsonl"
            both = {b: RuntimeConfig(**cfg, backend=b) for b in ("onnx", "eager")}
            try:
                m = measure(both, data, a.loops, sink)
            except NoExpertFound as e:  # e.g. a briefly trained detector at a new resolution
                print(f"  {arch} {size} {res} {det_name} {n} expert(s): skipped, {e}", flush=True)
                continue
            onnx, eager = m["onnx"], m["eager"]
            rows.append((f"{arch} {size}", res, det_name, n, onnx, eager))
            print(
                f"  {arch} {size} {res} {det_name} {n} expert(s): onnx {onnx['median']:.1f} ms, "
                f"eager {eager['median']:.1f} ms",
                flush=True,
            )
    ep = str(work / "patrol-320x240" / "episodes" / "ep_00000")
    stream = [
        str(make_model(work, sizes[0], a.arch[0])),
        ep,
        "--out",
        str(work / "s.jsonl"),
        "--overwrite",
        "--threads",
        str(a.threads),
        "--max-experts",
        "1",
    ]
    rss = {"MOG2, ONNX Runtime": peak_rss_mb(stream)}
    if not a.quick:
        rss["MOG2, eager"] = peak_rss_mb([*stream, "--eager"])
        det = ["--detector", str(work / f"{a.detector}-320x240")]
        rss[f"{a.detector}, ONNX Runtime"] = peak_rss_mb([*stream, *det])
    print()
    print(
        "| SA-Net | frames | detector | experts | ONNX median / p95 / p99 ms | eager median / "
        "p95 / p99 ms | ONNX speedup (end to end / SA-Net) | experts per frame | frames |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for size, res, det, n, o, e in rows:
        print(
            f"| {size} | {res} | {det} | {n} | {o['median']:.1f} / {o['p95']:.1f} / "
            f"{o['p99']:.1f} | {e['median']:.1f} / {e['p95']:.1f} / {e['p99']:.1f} | "
            f"{e['median'] / o['median']:.2f}x / {e['model'] / o['model']:.2f}x | "
            f"{o['experts']:.2f} | {o['n']} |"
        )
    png = {res: o["png_ms"] for _, res, _, _, o, _ in rows}
    print(
        "\nPNG decoding of a recorded frame (rgb + depth), not in the live path above: "
        + ", ".join(f"{r} {v:.1f} ms" for r, v in png.items())
    )
    print(
        f"peak RSS of `sanet stream` ({a.arch[0]} {sizes[0]}, 320x240): "
        + "; ".join(f"{k} {v:.0f} MB" for k, v in rss.items())
    )
    load1 = os.getloadavg()
    print(f"load average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    _, _, _, _, o, e = rows[0]
    print(
        f"runtime: median_ms={o['median']:.1f} p99_ms={o['p99']:.1f} "
        f"rss_mb={rss['MOG2, ONNX Runtime']:.0f} onnx_speedup={e['median'] / o['median']:.2f}"
    )


if __name__ == "__main__":
    main()
