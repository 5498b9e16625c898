"""Benchmark the live path users run: a trained sanet+ with its decoder, frame by frame.

Run: ``python benchmarks/bench_runtime.py [--quick] [--model RUN/model --data DATA]``.
By default it takes the main job's fold-0 model (``runs/main/cv/fold0/model``, trained by
``bash scripts/main.sh``, with its ``decoder.json``) and that fold's held-out episodes of
``runs/main/data`` (two patrollers, 320x240, 3 Hz). Each frame takes the ROS 2 node's
path: the colour (bgr8) and depth (16UC1) buffers a camera driver publishes are decoded by
the node's conversion, then the real :class:`~sanet.runtime.stream.StreamRuntime` detects
(MOG2, the default), tracks, cuts crops and masks, runs SA-Net on all experts of the
frame in one call, decodes each track online (fixed lag 2) and the node's JSON message is
made and written ("publish"). Per case (1 expert: ``max_experts=1``; 2 experts: every
patroller) it reports the per-frame latency (median, p95, p99) over the frames where an
expert was recognised and its parts (detect, track + crops, SA-Net, decoder), ONNX Runtime
(what ``sanet stream`` runs) and eager PyTorch measured in the same run on the same
frames, taking turns frame by frame (their ratio, the baseline), and the peak RSS of a
``sanet stream`` process on one episode.

``--quick`` (about a minute) runs one pass over 2 episodes and prints ``runtime:
median_ms=N p99_ms=N rss_mb=N onnx_speedup=N`` as its last line, for the 2-expert case.
"""

from __future__ import annotations

import argparse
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
from sanet.runtime.sources import episode_recording
from sanet.runtime.stream import RuntimeConfig, StreamRuntime

PARTS = ("detect", "track_crop", "model", "decode")


def measure(cfgs: dict[str, RuntimeConfig], episodes: list[Path], loops: int, out: Path) -> dict:
    """Per-frame latencies (ms) of the live path, for each config, over ``loops`` passes.

    Frames arrive as a camera driver publishes them (bgr8 colour, 16UC1 depth buffers) and
    are decoded with the node's own conversion; the result is published as the node's
    JSON message, written to a file. The configs' runtimes take turns frame by frame (in
    alternating order), so on a shared machine both see the same load.
    """
    rts = {k: StreamRuntime(c, log=lambda *_: None) for k, c in cfgs.items()}
    stats = {k: {"total": [], "experts": [], **{p: [] for p in PARTS}} for k in cfgs}
    seen = 0
    with open(out, "w") as sink:
        for _ in range(loops):
            for path in episodes:
                rec = episode_recording(path)
                frames = [
                    (
                        SimpleNamespace(**encode_color(f.rgb, "bgr8")),
                        SimpleNamespace(**encode_depth(f.depth, "16UC1")),
                        f.stamp,
                        f.index,
                    )
                    for f in rec.frames()
                ]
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
                            st["experts"].append(len(r.experts))
                            t = r.timings_ms
                            for p in PARTS[:3]:
                                st[p].append(t[p])
                            st["decode"].append(r.latency_ms - sum(t.values()))
                for rt in rts.values():
                    rt.finish()
    out_stats = {}
    for k, st in stats.items():
        if not st["total"]:
            raise NoExpertFound(f"{cfgs[k]}: no frame with a recognised expert")
        t = st["total"]
        out_stats[k] = {
            "median": statistics.median(t),
            "p95": float(np.percentile(t, 95)),
            "p99": float(np.percentile(t, 99)),
            "n": len(t),
            "experts": float(np.mean(st["experts"])),
            **{p: statistics.median(st[p]) for p in PARTS},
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


def held_out(model: Path, data: Path) -> list[Path]:
    """The model's held-out episodes (a CV fold's ``test_episodes``), else every episode."""
    extra = json.loads((model / "config.json").read_text()).get("extra", {})
    names = extra.get("test_episodes") or sorted(p.name for p in (data / "episodes").iterdir())
    return [data / "episodes" / n for n in names]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one pass over 2 episodes")
    ap.add_argument("--model", default="runs/main/cv/fold0/model", help="a trained model")
    ap.add_argument("--data", default="runs/main/data", help="the data set of its episodes")
    ap.add_argument("--episodes", type=int, default=6, help="held-out episodes to stream")
    ap.add_argument("--threads", type=int, default=1, help="inference threads of both backends")
    ap.add_argument("--loops", type=int, default=2, help="passes over the episodes per case")
    ap.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    a = ap.parse_args()
    model, data = Path(a.model), Path(a.data)
    if not (model / "decoder.json").exists():
        sys.exit(
            f"{model}: no trained model with a decoder.json; run `bash scripts/main.sh` first "
            "(it trains runs/main/cv/fold0/model) or pass --model RUN/model --data DATA"
        )
    import torch

    torch.set_num_threads(max(1, a.threads))  # eager at ONNX Runtime's thread count
    load0 = os.getloadavg()
    episodes = held_out(model, data)[: 2 if a.quick else a.episodes]
    loops = 1 if a.quick else a.loops
    print(
        f"load average before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} ({os.cpu_count()} "
        f"cores); {a.threads} inference thread(s); {model}, {len(episodes)} held-out "
        f"episode(s) of {data}, {loops} pass(es)"
    )
    work = Path(tempfile.mkdtemp(prefix="bench-runtime-"))
    rows = []
    for n in (1, 2):
        cfg = dict(model=str(model), threads=a.threads, max_experts=n if n == 1 else 0)
        both = {b: RuntimeConfig(**cfg, backend=b) for b in ("onnx", "eager")}
        m = measure(both, episodes, loops, work / "r.jsonl")
        rows.append((n, m["onnx"], m["eager"]))
        print(
            f"  {n} expert(s): onnx {m['onnx']['median']:.1f} ms, eager {m['eager']['median']:.1f} ms"
        )
    stream = [str(model), str(episodes[0]), "--out", str(work / "s.jsonl"), "--overwrite"]
    rss = {"ONNX Runtime": peak_rss_mb([*stream, "--threads", str(a.threads)])}
    if not a.quick:
        rss["eager"] = peak_rss_mb([*stream, "--threads", str(a.threads), "--eager"])
    print()
    print(
        "| experts | ONNX median / p95 / p99 ms | detect / track+crops / SA-Net / decoder ms "
        "(medians) | eager median / p95 / p99 ms | eager / ONNX | experts per frame | frames |"
    )
    print("|---|---|---|---|---|---|---|")
    for n, o, e in rows:
        print(
            f"| {n} | {o['median']:.1f} / {o['p95']:.1f} / {o['p99']:.1f} | "
            + " / ".join(f"{o[p]:.1f}" for p in PARTS)
            + f" | {e['median']:.1f} / {e['p95']:.1f} / {e['p99']:.1f} | "
            f"{e['median'] / o['median']:.2f}x | {o['experts']:.2f} | {o['n']} |"
        )
    print(
        f"peak RSS of `sanet stream` on {episodes[0].name}: "
        + "; ".join(f"{k} {v:.0f} MB" for k, v in rss.items())
    )
    load1 = os.getloadavg()
    print(f"load average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    _, o, e = rows[-1]
    print(
        f"runtime: median_ms={o['median']:.1f} p99_ms={o['p99']:.1f} "
        f"rss_mb={rss['ONNX Runtime']:.0f} onnx_speedup={e['median'] / o['median']:.2f}"
    )
    if a.json is not None:
        doc = {
            "model": str(model),
            "episodes": [ep.name for ep in episodes],
            "threads": a.threads,
            "load_before": load0[0],
            "load_after": load1[0],
            # one entry per case: [0] one expert, [1] two
            "experts": [{"n": n, "onnx": o, "eager": e} for n, o, e in rows],
            "eager_over_onnx": [e["median"] / o["median"] for _, o, e in rows],
            "peak_rss_mb": rss,
        }
        a.json.write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
