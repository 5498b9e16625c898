"""What a sanet+ configuration costs, measured the same way for every variant of a run.

Shared by ``bench_keypoint.py`` and ``bench_frame_pool.py`` (:func:`compare`): parameters,
eager and ONNX Runtime batch-1 latency and training samples/s (batch 64, bf16 autocast where
the CPU computes bf16 natively, as ``precision="auto"`` trains) of one network on calibrated
inputs of the right shapes. A training step's cost does not depend on the pixel values, so
the inputs are random; what each variant learns is measured by cross-validation (``sanet
cv``; the reasons for each variant are in ``docs/design/``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import tempfile
from pathlib import Path

import torch
from timing import median_seconds

from sanet.layout import NUM_GEOMETRY
from sanet.model import ModelConfig, PlusConfig, build_model
from sanet.model.export import OnnxSANet, export_onnx
from sanet.tasks.spec import TaskSpec
from sanet.training.config import cpu_has_bf16, preset_frame_pool

# sanet+ at the ``quick`` size preset, as ``sanet train/cv --size quick`` builds it
QUICK = ModelConfig(
    frame_size=(120, 160),
    crop_size=(50, 75),
    plus=PlusConfig(frame_pool=preset_frame_pool((120, 160))),
)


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


def costs(task: TaskSpec, cfg: ModelConfig, repeats: int) -> dict[str, float]:
    """Parameters, batch-1 latency (eager, ONNX Runtime) and training samples/s."""
    torch.manual_seed(0)
    model = build_model(task, cfg).eval()
    out = {"params": float(sum(p.numel() for p in model.parameters()))}
    one = inputs(cfg, 1)
    with torch.inference_mode():
        out["eager_ms"] = 1e3 * median_seconds(lambda: model(**one), repeats)
    with tempfile.TemporaryDirectory() as tmp:
        runner = OnnxSANet(export_onnx(model, Path(tmp) / "m.onnx", one), num_threads=2)
        out["onnx_ms"] = 1e3 * median_seconds(lambda: runner(**one), repeats)

    model.train()
    batch = inputs(cfg, 64)
    sizes = task.head_sizes()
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


ROWS = (
    ("parameters", "params", "{:,.0f}"),
    ("eager batch 1 (ms)", "eager_ms", "{:.2f}"),
    ("onnxruntime batch 1 (ms)", "onnx_ms", "{:.2f}"),
    ("training batch 64 (samples/s)", "train_sps", "{:.1f}"),
)


def print_table(names: list[str], results: list[dict[str, float]]) -> None:
    """One column per variant, and each variant's ratio to the first."""
    head = "".join(f"{n:>16}" for n in names) + "".join(f"{'ratio':>9}" for _ in names[1:])
    print(f"{'':30}{head}")
    for label, key, fmt in ROWS:
        vals = "".join(f"{fmt.format(r[key]):>16}" for r in results)
        ratios = "".join(f"{r[key] / results[0][key]:>8.2f}x" for r in results[1:])
        print(f"{label:30}{vals}{ratios}")


def compare(task: TaskSpec, variants: list[dict], labels: list[str], repeats: int) -> None:
    """Cost every variant (``PlusConfig`` fields changed from the ``quick`` preset's) on
    ``task`` and print the table (the first variant is the baseline of the ratios)."""
    results = [
        costs(task, dataclasses.replace(QUICK, plus=dataclasses.replace(QUICK.plus, **v)), repeats)
        for v in variants
    ]
    threads = torch.get_num_threads()
    print(f"sanet+ on {task.name}, quick sizes, {threads} threads, bf16={cpu_has_bf16()}")
    print_table(labels, results)
