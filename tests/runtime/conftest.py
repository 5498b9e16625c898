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
