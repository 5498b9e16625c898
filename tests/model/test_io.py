"""Checkpoints: save/load round trip and clear errors for missing or corrupt files."""

from __future__ import annotations

import json

import pytest
import torch

from sanet.model import SANet, load_checkpoint, save_checkpoint
from sanet.tasks import PATROL

from .helpers import TINY, make_inputs, tiny


def test_round_trip_gives_identical_outputs(model, tmp_path):
    model.eval()
    frame, crops = make_inputs(TINY, batch=2)
    before = model(frame, crops)
    extra = {"seed": 7, "epoch": 3, "metrics": {"X": 0.5}}
    save_checkpoint(tmp_path / "ckpt", model, extra=extra)
    assert sorted(p.name for p in (tmp_path / "ckpt").iterdir()) == [
        "config.json",
        "model.safetensors",
    ]

    loaded, task, config, extra_back = load_checkpoint(tmp_path / "ckpt")
    assert task == model.task and config == TINY and extra_back == extra
    assert not loaded.training
    after = loaded(frame, crops)
    for head in before:
        torch.testing.assert_close(after[head], before[head], rtol=0, atol=0)


def test_ablation_config_is_restored(tmp_path):
    cfg = tiny(use_relative=False, use_temporal=False)
    save_checkpoint(tmp_path, SANet(PATROL, cfg))
    model, task, config, extra = load_checkpoint(tmp_path)
    assert config == cfg and task == PATROL and extra == {}
    assert "dX" not in model.heads


def test_missing_files_are_named(model, tmp_path):
    with pytest.raises(FileNotFoundError, match="config.json"):
        load_checkpoint(tmp_path)
    save_checkpoint(tmp_path, model)
    (tmp_path / "model.safetensors").unlink()
    with pytest.raises(FileNotFoundError, match="model.safetensors"):
        load_checkpoint(tmp_path)


def test_corrupt_files_are_named(model, tmp_path):
    save_checkpoint(tmp_path, model)
    (tmp_path / "model.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(ValueError, match="model.safetensors"):
        load_checkpoint(tmp_path)
    save_checkpoint(tmp_path, model)
    (tmp_path / "config.json").write_text("{ truncated")
    with pytest.raises(ValueError, match="config.json"):
        load_checkpoint(tmp_path)


def test_weights_that_do_not_match_the_config(model, tmp_path):
    save_checkpoint(tmp_path, model)
    meta = json.loads((tmp_path / "config.json").read_text())
    meta["model"]["fc_dim"] = 16
    (tmp_path / "config.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="do not match"):
        load_checkpoint(tmp_path)


def test_unserialisable_extra_writes_nothing(model, tmp_path):
    with pytest.raises(ValueError, match="JSON"):
        save_checkpoint(tmp_path / "c", model, extra={"tensor": torch.zeros(1)})
    assert not (tmp_path / "c").exists()
