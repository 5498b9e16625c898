"""ONNX export: the exported graph matches eager on a batch size it was not traced with."""

from __future__ import annotations

import pytest
import torch

from sanet.model import SANet
from sanet.model.export import OnnxSANet, export_onnx
from sanet.tasks import PATROL

from .helpers import ARM, TINY, make_inputs, tiny


@pytest.mark.parametrize(
    ("task", "cfg"),
    [(PATROL, TINY), (ARM, tiny(use_relative=False, use_temporal=False))],
    ids=["patrol2d", "arm3d-ablated"],
)
def test_onnx_matches_eager_on_another_batch_size(task, cfg, tmp_path):
    torch.manual_seed(0)
    model = SANet(task, cfg).train()  # export must switch to eval and restore train mode
    path = export_onnx(model, tmp_path / "sanet.onnx", make_inputs(cfg, batch=2))
    assert model.training
    assert [p.name for p in tmp_path.iterdir()] == ["sanet.onnx"]  # one self-contained file

    runner = OnnxSANet(path, num_threads=1)
    assert runner.heads == model.heads
    frame, crops = make_inputs(cfg, batch=3, seed=1)
    got = runner(frame, crops)
    with torch.no_grad():
        want = model.eval()(frame, crops)
    for head in model.heads:
        assert got[head].shape == want[head].shape
        assert (got[head] - want[head]).abs().max().item() < 1e-4, head
    assert runner(frame.numpy(), crops.numpy())["action"].shape == (3, len(task.actions))


def test_runner_names_a_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.onnx"):
        OnnxSANet(tmp_path / "nope.onnx")
