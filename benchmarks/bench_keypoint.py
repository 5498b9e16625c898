"""What the keypoint head costs: sanet+ on the manipulation task with and without it.

Run: ``python benchmarks/bench_keypoint.py`` (about a minute on 2 cores). Both variants are
built, timed and exported in the same run, so the ratios compare like with like: parameters,
eager and ONNX Runtime batch-1 latency, training samples/s (batch 64, bf16 autocast where
the CPU computes bf16 natively, as ``precision="auto"`` trains).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import tempfile
from pathlib import Path

import torch
from timing import median_seconds

from sanet.layout import NUM_GEOMETRY
from sanet.model import ModelConfig, PlusConfig, build_model
from sanet.model.export import OnnxSANet, export_onnx
from sanet.tasks import MANIPULATION
from sanet.training.config import cpu_has_bf16

QUICK = ModelConfig(frame_size=(120, 160), crop_size=(50, 75), plus=PlusConfig())


def inputs(cfg: ModelConfig, batch: int) -> dict[str, torch.Tensor]:
    """Calibrated inputs of the right shapes: a camera 1 m up looking along +x, an expert
    covering half of each crop."""
    g = torch.Generator().manual_seed(0)
    frame = torch.rand(batch, 5, *cfg.frame_size, generator=g)
    crops = torch.rand(batch, cfg.seq_len, 5, *cfg.crop_size, generator=g)
    frame[:, 4], crops[:, :, 4] = (frame[:, 4] > 0.5).float(), (crops[:, :, 4] > 0.5).float()
    h, w = cfg.frame_size
    K = torch.tensor([[150.0, 150.0, (w - 1) / 2, (h - 1) / 2]]).repeat(batch, 1)
    pose = torch.tensor([[[0.0, 0.0, 1.0, -1.0], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 1.2]]])
    geo = torch.rand(batch, cfg.seq_len, NUM_GEOMETRY, generator=g) * 0.2
    return {
        "frame": frame,
        "crops": crops,
        "geometry": geo,
        "frame_K": K,
        "crop_K": K * 0.5,
        "pose": pose.repeat(batch, 1, 1),
    }


def bench(keypoint: bool, repeats: int) -> dict[str, float]:
    torch.manual_seed(0)
    cfg = dataclasses.replace(QUICK, plus=dataclasses.replace(QUICK.plus, keypoint_head=keypoint))
    model = build_model(MANIPULATION, cfg).eval()
    out = {"params": float(sum(p.numel() for p in model.parameters()))}
    one = inputs(cfg, 1)
    with torch.inference_mode():
        out["eager_ms"] = 1e3 * median_seconds(lambda: model(**one), repeats)
    with tempfile.TemporaryDirectory() as tmp:
        runner = OnnxSANet(export_onnx(model, Path(tmp) / "m.onnx", one), num_threads=2)
        out["onnx_ms"] = 1e3 * median_seconds(lambda: runner(**one), repeats)

    model.train()
    batch = inputs(cfg, 64)
    sizes = MANIPULATION.head_sizes()
    targets = {h: torch.randint(0, sizes[h], (64,)) for h in model.heads}
    targets["position"] = torch.rand(64, 3) * 0.3
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    bf16 = cpu_has_bf16()

    def step() -> None:
        ctx = torch.autocast("cpu", dtype=torch.bfloat16) if bf16 else contextlib.nullcontext()
        with ctx:
            outputs = model(**batch)
        loss, _ = model.loss(outputs, targets)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    out["train_sps"] = 64 / median_seconds(step, max(3, repeats // 4), warmup=1)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20, help="timed runs per figure")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    without, with_ = bench(False, args.repeats), bench(True, args.repeats)
    print(f"sanet+ on manipulation, quick sizes, {args.threads} threads, bf16={cpu_has_bf16()}")
    print(f"{'':28}{'without':>12}{'with keypoint':>16}{'ratio':>9}")
    rows = [
        ("parameters", "params", "{:,.0f}"),
        ("eager batch 1 (ms)", "eager_ms", "{:.2f}"),
        ("onnxruntime batch 1 (ms)", "onnx_ms", "{:.2f}"),
        ("training batch 64 (samples/s)", "train_sps", "{:.1f}"),
    ]
    for label, key, fmt in rows:
        a, b = without[key], with_[key]
        print(f"{label:28}{fmt.format(a):>12}{fmt.format(b):>16}{b / a:>8.2f}x")


if __name__ == "__main__":
    main()
