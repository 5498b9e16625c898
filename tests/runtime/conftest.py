"""Fixtures of the runtime tests: one random tiny SA-Net checkpoint, exported to ONNX once."""

from __future__ import annotations

import pytest

from .helpers import frame_folder, make_model


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory):
    from sanet.runtime.onnx_cache import sanet_onnx

    path = make_model(tmp_path_factory.mktemp("runtime") / "model")
    sanet_onnx(path, log=lambda *_: None)
    return path


@pytest.fixture(scope="session")
def episode(synthetic_dataset):
    return synthetic_dataset / "episodes" / "ep_00000"


@pytest.fixture
def frames(episode, tmp_path):
    """A raw frame folder (rgb/, depth/, background/) of the first synthetic episode."""
    return frame_folder(episode, tmp_path / "frames")


@pytest.fixture(scope="session")
def tiny_detector(tmp_path_factory):
    """A seeded random SSDlite at the synthetic frames' size, with its export in the cache.

    Written with ``check=False``: an untrained network scores many boxes alike, and the
    exporter's check compares detections by rank, which ties reorder. The runtime's
    export-on-first-use is tested on SA-Net; here the cache is read, not written.
    """
    import torch

    from sanet.detection.export import export_onnx
    from sanet.detection.models import (
        TrainedDetectorConfig,
        build_model,
        load_detector,
        save_detector,
    )
    from sanet.runtime.checkpoint import detector_digest
    from sanet.runtime.onnx_cache import cache_path

    torch.manual_seed(0)
    cfg = TrainedDetectorConfig(image_size=(48, 64), score_threshold=0.0)
    path = save_detector(tmp_path_factory.mktemp("det") / "det", build_model(cfg), cfg)
    export_onnx(
        load_detector(path), cache_path(path, "detector", detector_digest(path)), check=False
    )
    return path
