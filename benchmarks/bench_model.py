"""Benchmark SA-Net on the CPU: size, eager latency/throughput, training speed, ONNX Runtime.

Run: ``python benchmarks/bench_model.py`` (about a minute on 2 cores). Every number of a
config comes from the same run, so the ONNX/eager ratio compares like with like.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import torch
from timing import median_seconds

from sanet.model import ModelConfig, SANet, multitask_loss
from sanet.model.export import OnnxSANet, export_onnx
from sanet.tasks import PATROL

CONFIGS = {
    "default": ModelConfig(),
    "quick": ModelConfig(frame_size=(120, 160), crop_size=(50, 75)),
}


def inputs(cfg: ModelConfig, batch: int) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    frame = torch.rand(batch, cfg.in_chans, *cfg.frame_size, generator=g)
    crops = torch.rand(batch, cfg.seq_len, cfg.in_chans, *cfg.crop_size, generator=g)
    return frame, crops


def bench(name: str, cfg: ModelConfig, repeats: int) -> None:
    torch.manual_seed(0)
    model = SANet(PATROL, cfg)
    print(f"== {name}: frame {cfg.frame_size}, crop {cfg.crop_size}, T={cfg.seq_len}")
    print(f"parameters               {model.num_params():>12,}")

    model.eval()
    one, many = inputs(cfg, 1), inputs(cfg, 32)
    with torch.inference_mode():
        eager_1 = median_seconds(lambda: model(*one), repeats)
        eager_32 = median_seconds(lambda: model(*many), max(2, repeats // 5), warmup=1)
    print(f"eager batch 1 latency    {eager_1 * 1e3:>9.2f} ms")
    print(f"eager batch 32 throughput{32 / eager_32:>9.1f} samples/s")

    model.train()
    batch = inputs(cfg, 16)
    sizes = PATROL.head_sizes()
    targets = {h: torch.randint(0, sizes[h], (16,)) for h in model.heads}
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)

    def step() -> None:
        loss, _ = multitask_loss(model(*batch), targets)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    train = median_seconds(step, max(2, repeats // 5), warmup=1)
    print(f"training batch 16        {16 / train:>9.1f} samples/s")

    model.eval()
    with tempfile.TemporaryDirectory() as tmp:
        path = export_onnx(model, Path(tmp) / "sanet.onnx", one)
        runner = OnnxSANet(path, num_threads=torch.get_num_threads())
        onnx_1 = median_seconds(lambda: runner(*one), repeats)
    print(f"onnxruntime batch 1      {onnx_1 * 1e3:>9.2f} ms  ({eager_1 / onnx_1:.2f}x eager)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    parser.add_argument("--repeats", type=int, default=20, help="timed runs for batch-1 numbers")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, task {PATROL.name}")
    for name in args.configs:
        bench(name, CONFIGS[name], args.repeats)


if __name__ == "__main__":
    main()
