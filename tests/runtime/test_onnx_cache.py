"""Checkpoints read without torch, and the ONNX export cache: first use, reuse, re-export."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from sanet.model import SANet
from sanet.runtime.checkpoint import read_model_info
from sanet.runtime.onnx_cache import cache_path, sanet_onnx

from .helpers import make_model


def test_model_info_agrees_with_the_model_package(tiny_model):
    import sanet.model.io as io
    import sanet.runtime.checkpoint as ck
    from sanet.model.io import load_checkpoint

    names = (ck.WEIGHTS_NAME, ck.CONFIG_NAME, ck.FORMAT_VERSION)
    assert names == (io.WEIGHTS_NAME, io.CONFIG_NAME, io.FORMAT_VERSION)
    info = read_model_info(tiny_model)
    model, task, cfg, _ = load_checkpoint(tiny_model)
    assert info.heads == model.heads and info.task == task
    assert tuple(info.sample.frame_size) == tuple(cfg.frame_size)
    ablated = SANet(task, type(cfg)(**{**cfg.to_dict(), "use_relative": False}))
    meta = json.loads((tiny_model / "config.json").read_text())
    meta["model"]["use_relative"] = False
    d = tiny_model.parent / "ablated"
    d.mkdir()
    (d / "config.json").write_text(json.dumps(meta))
    (d / "model.safetensors").write_bytes((tiny_model / "model.safetensors").read_bytes())
    assert read_model_info(d).heads == ablated.heads


def test_bad_checkpoints_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such checkpoint folder"):
        read_model_info(tmp_path / "nope")
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "config.json").write_text("{not json")
    with pytest.raises(ValueError, match="invalid JSON"):
        read_model_info(tmp_path / "a")
    m = make_model(tmp_path / "b")
    text = (m / "config.json").read_text()
    meta = json.loads(text)
    del meta["extra"]["run"]
    (m / "config.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"no run config \(extra.run.sample\)"):
        read_model_info(m)
    (m / "config.json").write_text(text)
    (m / "model.safetensors").unlink()
    with pytest.raises(FileNotFoundError, match="model.safetensors"):
        read_model_info(m)


def test_export_on_first_use_is_reused_and_redone_when_the_checkpoint_changes(tmp_path):
    m = make_model(tmp_path / "m", seed=0)
    logs = []
    first = sanet_onnx(m, log=logs.append)
    assert first.parent == m and read_model_info(m).digest in first.name and len(logs) == 1
    side = json.loads(first.with_name(first.name + ".json").read_text())
    assert side["max_abs_diff_vs_eager"] < 1e-4 and side["digest"] == read_model_info(m).digest
    stamp = first.stat().st_mtime_ns
    assert sanet_onnx(m, log=logs.append) == first and first.stat().st_mtime_ns == stamp
    assert len(logs) == 1  # reused, not exported again
    make_model(m, seed=1)  # retrained into the same folder
    second = sanet_onnx(m, log=logs.append)
    assert second != first and second.is_file() and not first.exists() and len(logs) == 2
    assert sorted(p.name for p in m.glob("*.onnx*")) == [second.name, second.name + ".json"]


def test_a_read_only_checkpoint_caches_in_the_user_cache(tmp_path, monkeypatch):
    if os.geteuid() == 0:
        monkeypatch.setattr(os, "access", lambda p, mode: False)  # root may write anywhere
    m = make_model(tmp_path / "ro")
    monkeypatch.setenv("SANET_CACHE", str(tmp_path / "cache"))
    m.chmod(0o555)
    try:
        path = cache_path(m, "sanet", read_model_info(m).digest)
        assert path.parent == tmp_path / "cache" / "onnx"
        assert sanet_onnx(m, log=lambda *_: None) == path and path.is_file()
    finally:
        m.chmod(0o755)


@pytest.mark.slow
def test_a_trained_detector_runs_from_its_cached_export(tiny_detector, tiny_model, episode):
    from sanet.data.format import Episode
    from sanet.detection.models import load_detector
    from sanet.runtime import RuntimeConfig, StreamRuntime
    from sanet.runtime.checkpoint import detector_digest
    from sanet.runtime.onnx_cache import detector_onnx

    logs = []
    path = detector_onnx(tiny_detector, log=logs.append)
    assert logs == [] and detector_digest(tiny_detector) in path.name  # cached, not redone
    ep = Episode(episode)
    rgb, depth = ep.rgb(0), ep.depth_mm(0)
    eager = load_detector(tiny_detector)
    eager.min_score = 0.0
    onnx = StreamRuntime(RuntimeConfig(str(tiny_model), str(tiny_detector)))._det.detector
    onnx.min_score = 0.0
    want, got = eager.detect(rgb, depth), onnx.detect(rgb, depth)
    assert len(got) == len(want) == 20  # max_detections of an untrained net at threshold 0
    # the same scores (ties among an untrained net's boxes may come in another order)
    np.testing.assert_allclose(
        sorted(d.score for d in got), sorted(d.score for d in want), atol=1e-4
    )
