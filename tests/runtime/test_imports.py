"""The runtime's layering: no Lightning or training code, and no torch on the ONNX path."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("lightning", "pytorch_lightning", "sanet.training", "torch")


def loaded_after(code: str) -> list[str]:
    script = code + "\nimport sys, json\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    mods = json.loads(out.stdout.strip().splitlines()[-1])
    return [m for m in mods if m.split(".")[0] in HEAVY or m.startswith("sanet.training")]


def test_importing_the_runtime_loads_neither_lightning_nor_training_nor_torch():
    code = "import sanet.runtime, sanet.runtime.pipeline, sanet.runtime.ros2.node, sanet.cli.stream"
    assert loaded_after(code) == []


def test_an_onnx_stream_runs_without_torch(tiny_model, frames):
    code = (
        "from sanet.runtime.pipeline import predict_folder\n"
        f"rows = predict_folder({str(tiny_model)!r}, {str(frames)!r})\n"
        "assert sum(r['found'] for r in rows) == 24, rows\n"
    )
    assert loaded_after(code) == []


def test_a_trained_detector_on_onnx_runs_without_torch(tiny_model, tiny_detector, episode):
    code = (
        "from sanet.data.format import Episode\n"
        "from sanet.runtime import RuntimeConfig, StreamRuntime\n"
        f"cfg = RuntimeConfig({str(tiny_model)!r}, {str(tiny_detector)!r}, max_experts=2)\n"
        "rt = StreamRuntime(cfg)\n"
        f"ep = Episode({str(episode)!r})\n"
        "rt.start(ep.name, ep.camera, ep.background())\n"
        "rs = [rt.process(ep.rgb(t), ep.depth_mm(t), float(t)) for t in range(4)]\n"
        "assert rs[-1].found, rs[-1]\n"
    )
    assert loaded_after(code) == []
