"""A new auxiliary head is one registration: trained, saved, exported, served and named
with no edit outside this file."""

import numpy as np
import pytest

from sanet import heads
from sanet.data.dataset import SampleCache, build_cache
from sanet.heads import AuxHead, register, small_mlp
from sanet.training.config import RunConfig
from sanet.training.fit import fit, predict

SPEEDS = ("still", "slow", "fast")


def speed_class(cache) -> np.ndarray:
    """The expert's speed class between t-1 and t, in metres per frame (-1 without a sample
    at t-1)."""
    out = np.full(len(cache), -1, np.int64)
    for i, j in enumerate(cache.previous):
        if j >= 0:
            step = np.linalg.norm(cache.positions[i, :2] - cache.positions[j, :2])
            out[i] = int(np.searchsorted([0.01, 0.05], step))
    return out


SPEED = AuxHead(
    name="speed_class", classes=lambda task: SPEEDS, target=speed_class, build=small_mlp
)


@pytest.fixture(autouse=True)
def speed_head():
    """The head registered for this module's tests only (the registry is global)."""
    register(SPEED)
    yield SPEED
    heads.unregister(SPEED.name)


def test_a_registered_head_is_trained_saved_exported_and_named(synthetic_dataset, tmp_path):
    from sanet.runtime.checkpoint import read_model_info
    from sanet.runtime.engines import make_engine
    from sanet.runtime.onnx_cache import example_inputs
    from sanet.runtime.schema import class_label

    run = RunConfig.make(
        frame_size=(48, 64),
        crop_size=(30, 45),
        arch="sanet+",
        plus={"geo_dim": 8, "aux_heads": ("speed_class",)},
        epochs=1,
        batch_size=16,
        patience=0,
        seed=0,
    )
    run.model.fc_dim, run.model.filters = 32, 8
    cache = SampleCache(build_cache(synthetic_dataset, run.sample, progress=False))
    target = cache.aux_target("speed_class")
    assert set(np.unique(target)) <= {-1, 0, 1, 2} and (target >= 0).any()
    idx = np.arange(len(cache))
    res = fit(cache, idx, None, run, tmp_path / "run", progress=False)
    assert "speed_class" in res.model.aux_heads
    p = predict(res.model, cache, idx[:5])
    assert p["speed_class"].shape == (5, 3) and np.allclose(p["speed_class"].sum(1), 1, atol=1e-5)
    # saved and read back, exported to ONNX, served beside the heads with the same values
    info = read_model_info(res.model_dir)
    onnx, eager = make_engine(info, "onnx"), make_engine(info, "eager")
    assert "speed_class" in onnx.heads and "speed_class" in eager.heads
    x = example_inputs(res.model_dir, 2)
    np.testing.assert_allclose(onnx(x)["speed_class"], eager(x)["speed_class"], atol=1e-4)
    assert class_label(cache.task, "speed_class", 2) == "fast"


def test_registration_is_checked():
    assert heads.get("speed_class") is SPEED and "speed_class" in heads.names()
    with pytest.raises(ValueError, match="registered already"):
        register(AuxHead(name="speed_class", classes=lambda t: (), target=speed_class))
    with pytest.raises(ValueError, match="unknown auxiliary head"):
        heads.get("wings")
    with pytest.raises(ValueError, match="its own switch"):
        RunConfig.make(arch="sanet+", plus={"aux_heads": ("moving",)})
